"""Training dataset and its cache: item shapes, no future in the features, simulated future BEV
targets, anchor-score labels, reproducible sampling, resumable and self-invalidating cache."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from _scene import make_scene

from wote.core.observation import observe
from wote.core.types import Trajectory, ValidationError
from wote.data.store import write_shard
from wote.features.bev import BevConfig, future_bev_maps
from wote.features.inputs import decode_inputs, encode_inputs, sensor_rng
from wote.features.transfuser import TransfuserFeatureConfig, build_features
from wote.labels.anchor_scores import REWARD_INDEX, score_anchors
from wote.labels.anchors import Anchors
from wote.labels.reactive import FutureAgentsConfig, anchor_agents, dense_flows, future_flows
from wote.labels.targets import TargetConfig
from wote.scoring.score import simulate_plans
from wote.sensors.camera import CameraConfig
from wote.training.cache import cache_path
from wote.training.dataset import (
    DataConfig,
    EpochSampler,
    TrainingDataset,
    make_spec,
    prepare_cache,
)

SPEEDS = (3.0, 6.0, 9.0, 12.0, 15.0)
BEV = BevConfig(pixel_size_m=2.0, height_px=16, width_px=32)
FEATURES = TransfuserFeatureConfig(
    camera=CameraConfig(height_px=16), pixels_per_m=0.5, lidar_seq_len=2
)
INPUTS = ("camera", "lidar", "bev_raster")
pytestmark = pytest.mark.filterwarnings(r"ignore:.*scene\(s\) skipped:UserWarning")


def make_anchors(n: int = 12) -> Anchors:
    t = np.arange(1, 9) * 0.5
    speed = np.linspace(0.0, 15.0, n)[:, None]
    curv = np.resize([-0.2, 0.0, 0.2], n)[:, None]
    return Anchors(np.stack([speed * t, curv * t**2, 2 * curv * t], -1))


def make_scenes() -> list:
    scenes = [replace(make_scene(speed_mps=v), token=f"s{i}") for i, v in enumerate(SPEEDS)]
    return [*scenes, replace(make_scene(num_frames=40), token="short")]  # 2.4 s of future


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("scenes")
    scenes = make_scenes()
    write_shard(root / "a.npz", scenes[:3])
    write_shard(root / "b.npz", scenes[3:])
    return root


def config(**kw) -> DataConfig:
    return DataConfig(
        features=FEATURES, targets=TargetConfig(bev=BEV), num_sampled=2, bev_raster_frames=2, **kw
    )


@pytest.fixture(scope="module")
def built(dataset, tmp_path_factory):
    anchors = make_anchors()
    spec = make_spec(config(), INPUTS, (2.0, 4.0), anchors)
    root = tmp_path_factory.mktemp("cache")
    folder = prepare_cache(dataset, root, config(), spec, anchors, progress=False)
    return folder, spec, anchors


def test_item_shapes_dtypes_and_skipped_scene(built):
    folder, _, anchors = built
    ds = TrainingDataset(folder, num_sampled=2)
    assert len(ds) == len(SPEEDS)  # the short scene is skipped ...
    manifest = (folder / "manifest.json").read_text()
    assert '"short"' in manifest  # ... and recorded with its reason
    features, targets = ds[1]
    shapes = {k: (tuple(v.shape), v.dtype) for k, v in features.items()}
    assert shapes == {
        "ego_status": ((8,), torch.float32),
        "camera": ((3, 16, 64), torch.float32),
        "lidar": ((2, 32, 32), torch.float32),  # 2 sweeps
        "bev_raster": ((16, 16, 32), torch.float32),  # 8 classes x 2 frames, one-hot
    }
    assert torch.all(features["bev_raster"].view(2, 8, 16, 32).sum(1) == 1)
    n = len(anchors)
    shapes = {k: (tuple(v.shape), v.dtype) for k, v in targets.items()}
    assert shapes == {
        "trajectory": ((8, 3), torch.float32),
        "bev_semantic": ((16, 32), torch.uint8),
        "sim_rewards": ((n, 5), torch.float32),
        "sampled_index": ((2,), torch.int64),
        "future_bev_semantic": ((2, 2, 16, 32), torch.uint8),
    }
    assert torch.all((targets["sim_rewards"] >= 0) & (targets["sim_rewards"] <= 1))
    batch = torch.utils.data.default_collate([ds[0], ds[1]])
    assert batch[1]["future_bev_semantic"].shape == (2, 2, 2, 16, 32)


def test_features_are_the_direct_build_and_ignore_the_future(built):
    _, cache_spec, _ = built
    spec = cache_spec.input_spec()
    scene = make_scenes()[2]
    features = decode_inputs(encode_inputs(observe(scene), spec), spec)
    direct = build_features(observe(scene), sensor_rng(scene.token, spec.sensor_seed), FEATURES)
    assert torch.equal(features["camera"], torch.from_numpy(direct.camera))  # lossless uint8
    assert torch.equal(features["lidar"], torch.from_numpy(direct.lidar))
    t0 = scene.t0_index
    xy = scene.agents.xy_m.copy()
    xy[t0 + 1 :] += 7.0  # another future
    moved = replace(scene, agents=replace(scene.agents, xy_m=xy))
    again = decode_inputs(encode_inputs(observe(moved), spec), spec)
    for k in features:
        assert torch.equal(features[k], again[k]), k


def test_future_targets_are_the_simulated_rollouts_and_sampling_is_seeded(built):
    folder, _, anchors = built
    ds = TrainingDataset(folder, num_sampled=2, sampling_seed=5)
    scene = make_scenes()[ds.index[3][0] * 3 + ds.index[3][1]]
    assert ds.token(3) == scene.token
    states = simulate_plans(scene, Trajectory(anchors.poses.astype(np.float64)))
    for epoch in (0, 1, 7):
        _, targets = ds[epoch * len(ds) + 3]
        sampled = targets["sampled_index"].numpy()
        expected = future_bev_maps(scene, states[sampled], (2.0, 4.0), BEV)
        assert np.array_equal(targets["future_bev_semantic"].numpy(), expected)
        assert (expected == 7).any()  # the simulated ego is drawn
    again = TrainingDataset(folder, num_sampled=2, sampling_seed=5)
    draws = [tuple(again.sampled_anchors(e, 3)) for e in range(6)]
    assert draws == [tuple(ds[e * len(ds) + 3][1]["sampled_index"].tolist()) for e in range(6)]
    assert len(set(draws)) > 1  # a new draw each epoch


def test_precomputed_anchor_scores_are_the_labels(built, dataset, tmp_path):
    folder, _, anchors = built
    scores_dir = tmp_path / "scores"
    score_anchors(dataset, anchors, scores_dir, progress=False)
    data = config(anchor_scores=str(scores_dir))
    spec2 = make_spec(data, INPUTS, (2.0, 4.0), anchors)
    assert spec2.labels.startswith("precomputed")
    folder2 = prepare_cache(dataset, tmp_path / "cache", data, spec2, anchors, progress=False)
    computed, pre = TrainingDataset(folder), TrainingDataset(folder2)
    for i in range(len(computed)):
        a, b = computed[i][1]["sim_rewards"], pre[i][1]["sim_rewards"]
        torch.testing.assert_close(a, b, atol=5e-4, rtol=0)  # float16 storage of the scores
    assert len(REWARD_INDEX) == 5


def test_cache_resumes_and_rebuilds_only_stale_parts(dataset, tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("a.npz", "b.npz"):
        (src / name).write_bytes((dataset / name).read_bytes())
    data = replace(config(), num_sampled=1)
    spec = make_spec(data, ("lidar",), (4.0,), make_anchors())
    folder = prepare_cache(src, tmp_path / "c", data, spec, make_anchors(), progress=False)
    a, b = folder / "parts" / "a.npz", folder / "parts" / "b.npz"
    mtime_a = a.stat().st_mtime_ns
    b.unlink()  # an interrupted build lost this part
    (folder / "manifest.json").unlink()
    with pytest.raises(ValidationError, match="manifest"):
        TrainingDataset(folder)
    assert prepare_cache(src, tmp_path / "c", data, spec, make_anchors(), progress=False) == folder
    assert a.stat().st_mtime_ns == mtime_a and b.exists()
    os.utime(src / "a.npz", ns=(1, 1))  # the source changed: its part is stale
    prepare_cache(src, tmp_path / "c", data, spec, make_anchors(), progress=False)
    assert a.stat().st_mtime_ns != mtime_a
    assert len(TrainingDataset(folder, num_sampled=1)) == len(SPEEDS)
    other = make_spec(replace(data, sensor_seed=1), ("lidar",), (4.0,), make_anchors())
    assert cache_path(src, tmp_path / "c", other)[0] != folder  # another config, another key


def test_cache_without_anchors_has_no_anchor_targets(dataset, tmp_path):
    spec = make_spec(config(), (), (2.0, 4.0), None)  # e.g. the ego-status MLP
    with pytest.warns(UserWarning, match="1 scene"):
        folder = prepare_cache(dataset, tmp_path, config(), spec, None, progress=False)
    features, targets = TrainingDataset(folder)[0]
    assert set(features) == {"ego_status"} and set(targets) == {"trajectory", "bev_semantic"}


def test_epoch_sampler_shuffles_per_epoch_and_splits_ranks(monkeypatch):
    sampler = EpochSampler(10, shuffle=True, seed=3)
    sampler.set_epoch(2)
    first = list(sampler)
    assert sorted(i - 20 for i in first) == list(range(10)) and first == list(sampler)
    sampler.set_epoch(3)
    assert [i - 30 for i in sampler] != [i - 20 for i in first]
    seen = []
    for rank in range(3):
        monkeypatch.setattr(EpochSampler, "_world", staticmethod(lambda r=rank: (r, 3)))
        part = list(sampler)
        assert len(part) == len(sampler) == 4
        seen += part
    assert set(seen) == set(range(30, 40))


def test_reactive_flow_targets_are_each_sampled_anchors_own(tmp_path):
    scenes = [  # the lead car 10 m ahead at t0, on the grid
        replace(s, agents=replace(s.agents, xy_m=s.agents.xy_m - [20.0, -1.0]))
        for s in make_scenes()[:2]
    ]
    write_shard(tmp_path / "scenes" / "a.npz", scenes)
    anchors = make_anchors(4)  # IDM rollouts are slow: few anchors, one inputs key
    data = config(sim=FutureAgentsConfig(agents="idm"))
    spec = make_spec(data, ("lidar",), (2.0, 4.0), anchors, future_flow="forward")
    folder = prepare_cache(tmp_path / "scenes", tmp_path, data, spec, anchors, progress=False)
    ds = TrainingDataset(folder, num_sampled=2, sampling_seed=1)
    scene = scenes[ds.index[0][1]]
    states = simulate_plans(scene, Trajectory(anchors.poses.astype(np.float64)))
    agents = anchor_agents(scene, states, data.sim)
    index, values = future_flows(scene, agents, (2.0, 4.0), BEV)
    assert len(index) and np.abs(values).max() > 1  # the scene's car moves
    _, targets = ds[0]
    sampled = targets["sampled_index"].numpy()
    expected = dense_flows(index, values[sampled], BEV.grid.shape)  # (S, K, 2, H, W)
    np.testing.assert_allclose(targets["future_flow"].numpy(), expected, atol=0.02)  # float16
    backward = make_spec(data, ("lidar",), (2.0, 4.0), anchors, future_flow="backward")
    with pytest.raises(ValidationError, match="forward motion only"):
        prepare_cache(tmp_path / "scenes", tmp_path, data, backward, anchors, progress=False)
