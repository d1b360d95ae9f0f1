"""Dataset generation: self-describing index, determinism across worker counts, resumability."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from wote.core.config import load_config
from wote.core.types import ValidationError
from wote.data.dataset import iter_scenes
from wote.data.store import read_shard, scene_to_arrays
from wote.world.generate import FORMAT, DatasetConfig, content_hash, generate_dataset
from wote.world.sampling import SamplingConfig
from wote.world.scenarios import FAMILIES, ScenarioConfig, ScenarioMix, make_setup
from wote.world.simulate import WorldConfig, run

TINY = DatasetConfig(
    world=WorldConfig(duration_s=9.0, warmup_s=1.0),
    sampling=SamplingConfig(filter_challenging=False, scenes_per_log=2),
    scenes_per_shard=2,
)


def _bytes(path):
    return (path / "index.json").read_bytes()


def test_index_is_self_describing(tmp_path):
    idx = generate_dataset(tmp_path, "train", 3, seed=4, workers=1, config=TINY, progress=False)
    on_disk = json.loads((tmp_path / "index.json").read_text())
    assert on_disk == json.loads(json.dumps(idx))
    assert idx["format"] == FORMAT and idx["format_version"] == 1 and idx["split"] == "train"
    assert idx["config"]["scenes_per_shard"] == 2 and len(idx["shards"]) == 2
    assert [s["num_scenes"] for s in idx["shards"]] == [2, 1]
    assert len(idx["scenes"]) == 3 and idx["statistics"]["num_scenes"] == 3
    assert all(m["family"] in FAMILIES for m in idx["scenes"])
    scenes = [s for f in sorted(tmp_path.glob("shard_*.npz")) for s in read_shard(f)]
    assert [s.token for s in scenes] == [m["token"] for m in idx["scenes"]]
    assert (
        content_hash(read_shard(tmp_path / "shard_00000.npz")) == idx["shards"][0]["content_sha256"]
    )
    loaded = list(iter_scenes(tmp_path))  # the generic reader skips index.json and sidecars
    assert len([x for x in loaded if not isinstance(x[1], Exception)]) == 3


def test_same_seed_same_data_any_worker_count(tmp_path):
    a = generate_dataset(tmp_path / "a", "val", 4, seed=9, workers=1, config=TINY, progress=False)
    b = generate_dataset(tmp_path / "b", "val", 4, seed=9, workers=2, config=TINY, progress=False)
    assert _bytes(tmp_path / "a") == _bytes(tmp_path / "b")
    assert a["shards"] == b["shards"]
    for name in ("shard_00000.npz", "shard_00001.npz"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
        with np.load(tmp_path / "a" / name) as za, np.load(tmp_path / "b" / name) as zb:
            assert za.files == zb.files
            assert all(np.array_equal(za[k], zb[k]) for k in za.files)


def test_splits_and_seeds_differ(tmp_path):
    a = generate_dataset(tmp_path / "a", "train", 2, seed=1, workers=1, config=TINY, progress=False)
    b = generate_dataset(tmp_path / "b", "test", 2, seed=1, workers=1, config=TINY, progress=False)
    assert {m["token"] for m in a["scenes"]}.isdisjoint({m["token"] for m in b["scenes"]})
    assert a["shards"][0]["content_sha256"] != b["shards"][0]["content_sha256"]


def test_resume_skips_finished_shards(tmp_path):
    first = generate_dataset(tmp_path, "test", 6, seed=2, workers=1, config=TINY, progress=False)
    done = tmp_path / "shard_00000.npz"
    stamp = done.stat().st_mtime_ns
    # an interrupted run: one shard lost its sidecar (crash between the two writes), one is gone
    (tmp_path / "shard_00001.json").unlink()
    (tmp_path / "shard_00002.npz").unlink()
    (tmp_path / "index.json").unlink()
    again = generate_dataset(tmp_path, "test", 6, seed=2, workers=1, config=TINY, progress=False)
    assert done.stat().st_mtime_ns == stamp
    assert again == first


def test_refuses_to_mix_configs(tmp_path):
    generate_dataset(tmp_path, "test", 2, seed=0, workers=1, config=TINY, progress=False)
    other = DatasetConfig(
        world=TINY.world, sampling=TINY.sampling, scenes_per_shard=2, max_logs_per_scene=7
    )
    with pytest.raises(ValidationError, match="made with config_hash"):
        generate_dataset(tmp_path, "test", 2, seed=0, workers=1, config=other, progress=False)
    (tmp_path / "index.json").unlink()
    with pytest.raises(ValidationError, match="config"):
        generate_dataset(tmp_path, "test", 2, seed=0, workers=1, config=other, progress=False)
    generate_dataset(
        tmp_path, "test", 2, seed=0, workers=1, config=other, progress=False, overwrite=True
    )


def test_challenge_filter(tmp_path):
    mix = ScenarioMix(**{f: 0.0 for f in FAMILIES} | {"curve": 1.0})
    cfg = DatasetConfig(
        scenario=ScenarioConfig(mix=mix),
        world=TINY.world,
        sampling=SamplingConfig(scenes_per_log=1),
        scenes_per_shard=2,
    )
    idx = generate_dataset(tmp_path, "test", 2, seed=0, workers=1, config=cfg, progress=False)
    assert all(m["cv_pdms"] <= 0.8 for m in idx["scenes"])
    assert idx["statistics"]["failed_logs"] == 0


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="split"):
        generate_dataset(tmp_path, "holdout", 2, config=TINY, progress=False)
    with pytest.raises(ValueError, match="num_scenes"):
        generate_dataset(tmp_path, "test", 0, config=TINY, progress=False)


def test_ray_backend(tmp_path, ray_cluster):
    a = generate_dataset(tmp_path / "a", "test", 4, seed=3, workers=2, config=TINY, progress=False)
    b = generate_dataset(
        tmp_path / "b", "test", 4, seed=3, workers=2, config=TINY, backend="ray", progress=False
    )
    assert a["shards"] == b["shards"]
    for name in ("index.json", "shard_00000.npz", "shard_00001.npz"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


PRESETS = Path(__file__).resolve().parents[1] / "data" / "world_presets"  # see its README


def assert_close_arrays(arrays: dict[str, np.ndarray], reference: Path) -> None:
    """``arrays`` equal the recorded ``reference`` (npz): the same names, dtypes and shapes,
    integers, booleans and strings exactly, floats to 1e-9. Not a hash: the last bits of numpy's
    float math follow the CPU's SIMD level (README of ``tests/data/world_presets``)."""
    with np.load(reference) as ref:
        assert sorted(arrays) == sorted(ref.files), f"{reference.name}: other arrays"
        for name in ref.files:
            a, b = arrays[name], ref[name]
            assert (a.dtype, a.shape) == (b.dtype, b.shape), f"{reference.name}: {name}"
            if a.dtype.kind == "f":
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=name)
            else:
                np.testing.assert_array_equal(a, b, err_msg=name)


def scene_arrays(split: Path) -> dict[str, np.ndarray]:
    """Every array of a split's scenes, as ``{"<i>/<name>": array}`` in shard order."""
    out = {}
    for i, (_, scene, _, _) in enumerate(iter_scenes(split)):
        for name, value in scene_to_arrays(scene).items():
            out[f"{i}/{name}"] = np.asarray(value)
    return out


def test_the_world_v1_preset_makes_the_scenes_of_earlier_releases(tmp_path):
    """configs/world_v1.yaml turns off everything the closed-loop release added to the world
    (lights, stop signs, new families, traffic fixes): the scenes are those of the world before
    it (recorded from that code, main db8b7e9, 6 val scenes, seed 7)."""
    repo = Path(__file__).resolve().parents[2]
    config = load_config(DatasetConfig, repo / "configs" / "world_v1.yaml", [])
    generate_dataset(tmp_path / "v1", "val", 6, 7, 1, config, progress=False)
    assert_close_arrays(scene_arrays(tmp_path / "v1"), PRESETS / "v1_scenes.npz")


def test_the_world_v2_preset_makes_the_scenes_of_the_world_before_its_calibration(tmp_path):
    """configs/world_v2.yaml restores the event ranges of the world before their calibration
    against real logs (issue 17): the scenes are those of that world (recorded from that code,
    main ae8a45c, 6 val scenes, seed 7; the map's stop lines came after 921faf2, where the branch
    began), and so are the logs of every family whose events were recalibrated, in every variant
    (these logs hold no map: recorded from 921faf2)."""
    repo = Path(__file__).resolve().parents[2]
    config = load_config(DatasetConfig, repo / "configs" / "world_v2.yaml", [])
    generate_dataset(tmp_path / "v2", "val", 6, 7, 1, config, progress=False)
    assert_close_arrays(scene_arrays(tmp_path / "v2"), PRESETS / "v2_scenes.npz")
    assert_close_arrays(_event_family_logs(config), PRESETS / "v2_event_logs.npz")
    with pytest.raises(AssertionError):  # the calibrated world differs
        assert_close_arrays(_event_family_logs(DatasetConfig()), PRESETS / "v2_event_logs.npz")


def _event_family_logs(config: DatasetConfig) -> dict[str, np.ndarray]:
    """The poses (every 4th frame) of short logs of every variant of the recalibrated families."""
    world = replace(config.world, duration_s=8.0, warmup_s=1.0)
    out = {}
    for family, variant in [
        ("lead_brake", "stop"),
        ("lead_brake", "slow"),
        ("cut_in", "plain"),
        ("cut_in", "brake"),
        ("pedestrian", "crosswalk"),
        ("pedestrian", "parked_car"),
    ]:
        rng = np.random.default_rng(11)
        log = run(make_setup(family, rng, config.scenario, variant=variant), world, rng)
        for name in ("ego_pose", "veh_pose", "ped_pose"):
            out[f"{family}/{variant}/{name}"] = np.asarray(getattr(log, name))[::4]
    return out
