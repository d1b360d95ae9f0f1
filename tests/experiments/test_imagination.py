"""Per-class IoU of imagined futures: pooled pixels, None where a class never appears."""

from __future__ import annotations

import json

import numpy as np

from wote.experiments.figures.imagination import iou_table_lines
from wote.experiments.imagination import CLASSES, FlowCounter, IoUCounter, iou_counts
from wote.features.bev import BevClass


def test_iou_pools_pixels_over_proposals_and_times():
    c = IoUCounter((2.0, 4.0))
    target = np.zeros((2, 2, 4, 4), np.uint8)
    pred = np.zeros_like(target)
    target[:, :, :2, :2] = BevClass.VEHICLE  # 4 px a map
    pred[:, 0, :2, :1] = BevClass.VEHICLE  # 2 of them at 2 s
    pred[:, 1, :2, :2] = BevClass.VEHICLE  # all at 4 s
    pred[0, 1, 3, 3] = BevClass.VEHICLE  # and a false pixel
    c.add(pred, target)
    result = c.result()
    assert result["vehicle"] == {"2s": 0.5, "4s": 8 / 9}
    assert result["pedestrian"] == {"2s": None, "4s": None}
    lines = iou_table_lines({"wote": result, "meta": {}})
    assert lines[2].startswith("| wote | 0.50 | 0.89 | - | - |")
    flow = {"wote": {"vehicle_epe_m": {"2s": 1.0}}}
    assert iou_table_lines({"wote": result, "flow": flow}) == lines  # not a model row


def test_flow_error_on_vehicle_pixels_beside_the_zero_flow():
    c = FlowCounter((2.0,), pixel_m=0.5)
    maps = np.zeros((1, 1, 2, 2), np.uint8)
    maps[0, 0, 0] = BevClass.VEHICLE  # two vehicle pixels, one of them unknown
    target = np.zeros((1, 2, 2, 2), np.float32)
    target[0, :, 0, 0] = [-6.0, 8.0]  # 10 px = 5 m
    target[0, :, 0, 1] = np.nan
    target[0, :, 1, 1] = [3.0, 0.0]  # not a vehicle pixel: not counted
    flow = np.zeros((1, 1, 2, 2, 2), np.float32)
    flow[0, 0, :, 0, 0] = [-6.0, 4.0]  # 4 px short: 2 m
    c.add(flow, target, maps)
    r = c.result()
    assert r["vehicle_epe_m"] == {"2s": 2.0} and r["vehicle_zero_flow_epe_m"] == {"2s": 5.0}
    assert r["moving_epe_m"] == {"2s": 2.0} and r["moving_zero_flow_epe_m"] == {"2s": 5.0}


def test_decode_tau_pools_scenes_and_bootstraps_the_paired_difference():
    """benchmarks/decode_tau.py: the IoU pools the scenes' pixels (not a mean of ratios), and a
    difference the same in every scene has a point interval; a noisy one brackets its mean."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from decode_tau import paired_interval, pooled_iou

    target = np.zeros((1, 1, 4, 4), np.uint8)
    target[..., :2, :2] = BevClass.VEHICLE  # 4 vehicle pixels
    drawn = np.zeros_like(target)
    drawn[..., :2, :1] = BevClass.VEHICLE  # 2 of them, no false pixel
    c = iou_counts(drawn, target)  # (2, C, K)
    v = list(CLASSES).index("vehicle")
    assert c[:, v, 0].tolist() == [2, 4]
    other = np.zeros_like(c)
    other[1, v, 0] = 96  # a scene whose 96 vehicle pixels are all missed
    assert pooled_iou(np.stack([c, other]))[v, 0] == 2 / 100  # (2 + 0) / (4 + 96), not 0.25

    rng = np.random.default_rng(0)
    union = np.full((50, 1, 1), 10.0)
    a = np.stack([union * 0.6, union], axis=1)  # (N, 2, C, K): IoU 0.6 in every scene
    b = np.stack([union * 0.4, union], axis=1)
    mean, low, high = paired_interval(a, b, resamples=500)
    assert np.allclose([mean, low, high], 0.2)
    noisy = np.stack([union * rng.uniform(0.3, 0.9, (50, 1, 1)), union], axis=1)
    mean, low, high = paired_interval(noisy, b, resamples=500)
    assert low < mean < high and high - low < 0.2


def test_decode_tau_versus_pairs_two_checkpoints_on_the_same_scenes(tmp_path):
    """benchmarks/decode_tau.py --pool A --versus B: the paired difference A - B per tau, and a
    refusal when B holds other scenes (tokens) or another count of them."""
    import sys
    from pathlib import Path

    import pytest

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from decode_tau import read_counts, read_same_scenes, versus

    union = np.full((2, 6, 2, 1, 4, 2), 10.0)  # (tau, N, set, 1, C, K)

    def run(name: str, share: float, tokens: list[str]) -> Path:
        learned = np.concatenate([union * share, union], axis=3)  # (tau, N, set, 2, C, K)
        path = tmp_path / f"{name}.npz"
        np.savez(
            path,
            learned=learned,
            analytic=learned[0],
            taus=np.array([0.0, 0.5]),
            times=np.array([2.0, 4.0]),
            tokens=np.array(tokens),
        )
        return path

    scenes = [f"s{i}" for i in range(6)]
    new, old = run("new", 0.7, scenes), run("old", 0.5, scenes)
    learned, _, taus, times = read_counts([new])
    base, _ = read_same_scenes([new], [old], learned, taus, "--versus")
    result, lines = versus(learned, base, taus, times)
    v = list(CLASSES).index("vehicle")
    assert np.allclose(result["0.5"]["mean"][v], 0.2) and len(lines) == 2
    with pytest.raises(SystemExit, match="field 'tokens'"):
        read_same_scenes([new], [run("shuffled", 0.5, scenes[::-1])], learned, taus, "--versus")
    with pytest.raises(SystemExit, match="--with .* scenes 12 differ"):
        read_same_scenes([new], [new, old], learned, taus, "--with")


def test_decode_tau_with_adds_another_seed_scene_by_scene(tmp_path, monkeypatch, capsys):
    """--pool A --with B: B's counts (another training seed, the same scenes) are added to A's
    scene by scene, so the pooled IoU is over both seeds' pixels."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import decode_tau

    v = list(CLASSES).index("vehicle")
    files = []
    for name, inter in (("a", 2.0), ("b", 6.0)):  # vehicle IoU 0.2 and 0.6, union 10
        learned = np.zeros((2, 3, 2, 2, len(CLASSES), 2))
        learned[:, :, :, 0, v], learned[:, :, :, 1, v] = inter, 10.0
        files.append(tmp_path / f"{name}.npz")
        np.savez(
            files[-1],
            learned=learned,
            analytic=learned[0],
            taus=np.array([0.0, 0.5]),
            times=np.array([2.0, 4.0]),
            tokens=np.array(["s0", "s1", "s2"]),
        )
    out = tmp_path / "both.json"
    argv = ["decode_tau.py", "--pool", str(files[0]), "--with", str(files[1]), "--out", str(out)]
    monkeypatch.setattr(sys, "argv", argv)
    decode_tau.main()
    assert "3 scenes pooled from 1 runs x 2" in capsys.readouterr().out
    result = json.loads(out.read_text())
    assert np.isclose(result["iou"]["0.5"]["selected"][v][0], 0.4)  # (2 + 6) / (10 + 10)
    assert result["pooled"] == [str(f) for f in files]


def test_decode_tau_family_lines_pool_each_family_beside_the_analytic(tmp_path):
    """The per-family table pools each family's pixels for every tau and for the analytic raster;
    the families come from a generated split's index.json by token."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from decode_tau import family_lines, scene_families

    v = list(CLASSES).index("vehicle")
    learned = np.zeros((1, 3, 2, 2, len(CLASSES), 1))  # (tau, N, set, 2, C, K)
    learned[0, :, 0, 0, v, 0] = [1.0, 3.0, 8.0]  # intersections; unions 10
    learned[..., 1, v, :] = 10.0
    bar = learned[0].copy()
    bar[:, 0, 0, v, 0] = [5.0, 5.0, 2.0]
    index = tmp_path / "index.json"
    scenes = [
        {"token": "a", "family": "merge"},
        {"token": "b", "family": "merge"},
        {"token": "c", "family": "curve"},
    ]
    index.write_text(json.dumps({"scenes": scenes}))
    names = scene_families(index, ["a", "b", "c"])
    assert names == ["merge", "merge", "curve"]
    lines = family_lines(learned, [0.0], names, [2.0], bar)
    assert lines[0] == "| vehicle, family (scenes) | tau 0 2s | analytic 2s |"
    assert lines[2:] == ["| curve (1) | 0.80 | 0.20 |", "| merge (2) | 0.20 | 0.50 |"]


def test_decode_tau_class_tau_keeps_one_class_at_its_own_tau():
    import argparse
    import sys
    from pathlib import Path

    import pytest

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from decode_tau import class_taus, decisions
    from wote.model.losses import WoTELossConfig

    parser = argparse.ArgumentParser()
    fixed = class_taus(["pedestrian=0"], parser)
    assert fixed == {int(BevClass.PEDESTRIAN): 0.0}
    loss = WoTELossConfig(bev_class_weights=(1.0,) * 5 + (10.0, 100.0, 20.0))
    drawn = decisions(loss, [0.25, 0.5], fixed)
    assert [d.bev_decode_tau for d in drawn] == [
        (0.25,) * 6 + (0.0, 0.25),
        (0.5,) * 6 + (0.0, 0.5),
    ]
    assert [d.bev_decode_tau for d in decisions(loss, [0.5], {})] == [0.5]
    with pytest.raises(SystemExit):
        class_taus(["cyclist=0"], parser)


def test_probability_on_target_averages_each_class_on_its_own_pixels():
    import torch

    from wote.experiments.imagination import probability_on_target

    target = np.full((1, 2, 2, 2), int(BevClass.ROAD))
    target[0, 0, 0, 0] = BevClass.VEHICLE  # one vehicle pixel at the first time, none later
    logits = torch.zeros((1, 2, len(BevClass), 2, 2))
    logits[0, 0, int(BevClass.VEHICLE), 0, 0] = np.log(3 * (len(BevClass) - 1))  # p = 0.75
    out = probability_on_target(logits, target)
    v, r = list(CLASSES).index("vehicle"), list(CLASSES).index("road")
    assert out[1, v].tolist() == [1, 0] and out[1, r].tolist() == [3, 4]
    np.testing.assert_allclose(out[0, v], [0.75, 0.0])
    np.testing.assert_allclose(out[0, r] / out[1, r], [1 / len(BevClass)] * 2)
