"""Per-agent recall of drawn futures, grouped by motion and by where the agent was at t0."""

from __future__ import annotations

import numpy as np
import pytest

from wote.core.types import Agents, LaneGraph, MapData, ObjectType, Polygons, Scene
from wote.experiments.agent_recall import (
    KINDS,
    ORIGINS,
    group_counts,
    motion_kinds,
    origins,
    recall,
    recall_difference,
    scene_counts,
)
from wote.features.bev import BevClass, BevConfig, bev_semantic_map

GRID = BevConfig().grid  # x in [0, 32) m, y in [-32, 32) m


def test_motion_kinds_in_the_t0_ego_frame():
    xy0 = np.array([[10.0, 5.0], [0.0, 3.0], [40.0, -3.0], [20.0, 20.0], [0.0, 0.0], [5.0, 0.0]])
    heading0 = np.array([0.0, 0.0, np.pi, -np.pi / 2, 0.0, 0.0])
    step = np.array([[0.5, 0.0], [20.0, 0.0], [-20.0, 0.0], [0.0, -20.0], [20.0, 3.0], [20.0, 0]])
    heading1 = heading0 + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5])  # the last one turns
    kinds = [KINDS[k] for k in motion_kinds(xy0, heading0, xy0 + step, heading1)]
    assert kinds == [
        "stationary",
        "same_direction",
        "oncoming",
        "crossing",
        "lane_change_or_turn",  # 3 m sideways
        "lane_change_or_turn",  # 29 degrees of turn
    ]


def test_origins_against_the_target_grid():
    xy0 = np.array([[10.0, 5.0], [40.0, 0.0], [-10.0, 50.0], [10.0, -40.0], [10.0, 0.0]])
    valid0 = np.array([True, True, True, True, False])
    names = [ORIGINS[o] for o in origins(xy0, valid0, GRID)]
    assert names == ["on_target", "ahead", "behind", "beside", "unseen"]


def _scene(
    objects: list[tuple[float, float, float, float, float]],
    t0: int = 15,
    category: ObjectType = ObjectType.VEHICLE,
    size_m: tuple[float, float, float] = (4.5, 2.0, 1.6),
) -> Scene:
    """Agents (x, y, heading, vx, vy) at t0 moving at constant velocity; the ego stands at the
    origin; an empty map."""
    n, a = 61, len(objects)
    t = (np.arange(n) - t0) * 0.1
    x, y, h, vx, vy = (np.array(c, float) for c in zip(*objects))
    xy = np.stack([x + t[:, None] * vx, y + t[:, None] * vy], -1)  # (T, A, 2)
    agents = Agents(
        np.array([f"car{i}" for i in range(a)]),
        np.full(a, int(category), np.int8),
        np.tile(size_m, (a, 1)),
        xy,
        np.tile(h, (n, 1)),
        np.tile(np.stack([vx, vy], -1), (n, 1, 1)),
        np.ones((n, a), bool),
    )
    return Scene(
        token="recall",
        t0_index=t0,
        ego_poses=np.zeros((n, 3)),
        ego_velocity_mps=np.zeros((n, 2)),
        ego_acceleration_mps2=np.zeros((n, 2)),
        ego_valid=np.ones(n, bool),
        agents=agents,
        map=MapData(Polygons.empty(), LaneGraph.empty()),
        route_roadblock_ids=(),
        centerline_m=np.array([[0.0, 0.0], [100.0, 0.0]]),
    )


def test_scene_counts_find_the_dropped_vehicle_and_the_false_pixels():
    parked = (10.0, 8.0, 0.0, 0.0, 0.0)
    oncoming = (40.0, -4.0, np.pi, -10.0, 0.0)  # at (20, -4) at 2 s
    from_behind = (-10.0, 4.0, 0.0, 10.0, 0.0)  # at (10, 4) at 2 s
    scene = _scene([parked, oncoming, from_behind])
    frames = np.array([35])  # 2 s
    target = bev_semantic_map(scene, 35, np.zeros(3))[None]  # (K, H, W) in the t0 frame
    dropped = target.copy()
    (r0, r1), (c0, c1) = GRID.to_pixel(np.array([[16.0, -7.0], [24.0, -1.0]]))
    window = dropped[0, r0:r1, c0:c1]
    window[window == BevClass.VEHICLE] = BevClass.BACKGROUND  # the oncoming car is left out
    dropped[0, :4, :4] = BevClass.VEHICLE  # 16 false pixels
    now = bev_semantic_map(scene, 15, np.zeros(3))
    counts = scene_counts(scene, frames, target, np.stack([target, dropped]), now, GRID)

    kinds = [KINDS[k] for k in counts["kind"][0]]
    assert kinds == ["stationary", "oncoming", "same_direction"]
    assert [ORIGINS[o] for o in counts["origin"][0]] == ["on_target", "ahead", "behind"]
    assert np.all(counts["target_px"][0] > 0)
    assert np.array_equal(counts["hit_px"][0], counts["target_px"])  # the target recalls all
    assert counts["hit_px"][1, 0].tolist() == [
        counts["target_px"][0, 0],
        0,
        counts["target_px"][0, 2],
    ]
    assert counts["false_px"].tolist() == [[0], [16]]
    assert counts["left_px"].tolist() == [[0], [0]]  # the corner held no vehicle at t0

    grouped = group_counts([counts, counts], "kind", len(KINDS))  # (N, K, G, 2 + M)
    assert grouped.shape == (2, 1, len(KINDS), 4)
    r = recall(grouped)
    oncoming_kind = KINDS.index("oncoming")
    assert r[0, oncoming_kind].tolist() == [1.0, 0.0]
    assert np.isnan(r[0, KINDS.index("crossing")]).all()  # no crossing vehicle
    diff, low, high = recall_difference(grouped, a=1, b=0, samples=50)
    assert diff[0, oncoming_kind] == low[0, oncoming_kind] == high[0, oncoming_kind] == -1.0
    assert diff[0, KINDS.index("stationary")] == 0.0


def test_a_vehicle_hidden_under_the_ego_has_no_target_pixel():
    scene = _scene([(1.0, 0.0, 0.0, 0.0, 0.0)])  # parked where the ego stands
    target = bev_semantic_map(scene, 35, np.zeros(3))[None]
    counts = scene_counts(scene, np.array([35]), target, target[None], target[0], GRID)
    assert counts["kind"].tolist() == [[-1]] and counts["target_px"].tolist() == [[0]]


def test_a_pedestrian_drawn_where_it_was_is_left_behind():
    walker = (10.0, 5.0, np.pi / 2, 0.0, 1.4)  # crosses to the left, 2.8 m in 2 s
    scene = _scene([walker], category=ObjectType.PEDESTRIAN, size_m=(0.6, 0.6, 1.75))
    target = bev_semantic_map(scene, 35, np.zeros(3))[None]
    now = bev_semantic_map(scene, 15, np.zeros(3))
    drawn = np.stack([target, now[None]])  # the future drawn right, and drawn as at t0
    counts = scene_counts(scene, np.array([35]), target, drawn, now, GRID, BevClass.PEDESTRIAN)
    pixels = int((now == BevClass.PEDESTRIAN).sum())
    assert pixels > 0 and counts["target_px"][0, 0] > 0
    assert [KINDS[k] for k in counts["kind"][0]] == ["crossing"]
    assert counts["hit_px"][:, 0, 0].tolist() == [counts["target_px"][0, 0], 0]
    assert counts["false_px"].tolist() == [[0], [pixels]] == counts["left_px"].tolist()
    vehicles = scene_counts(scene, np.array([35]), target, drawn, now, GRID)  # no vehicle here
    assert vehicles["target_px"].shape == (1, 0)


def test_the_script_pools_runs_and_keeps_the_families_asked_for(tmp_path, monkeypatch, capsys):
    import json
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import agent_recall

    def run(name: str, tokens: list[str], hits: float) -> Path:
        grouped = np.zeros((len(tokens), 1, len(KINDS), 4))
        grouped[..., KINDS.index("oncoming"), :] = [1, 10, hits, 10]  # learned, analytic hits
        path = tmp_path / f"{name}.npz"
        np.savez(
            path,
            kind=grouped,
            origin=np.zeros((len(tokens), 1, len(ORIGINS), 4)),
            false_px=np.zeros((len(tokens), 2, 1)),
            left_px=np.zeros((len(tokens), 2, 1)),
            label=np.asarray("vehicle"),
            times=np.array([2.0]),
            tokens=np.array(tokens),
        )
        return path

    index = tmp_path / "index.json"
    scenes = [
        {"token": t, "family": f} for t, f in [("a", "merge"), ("b", "curve"), ("c", "merge")]
    ]
    index.write_text(json.dumps({"scenes": scenes}))
    paths = [run("r1", ["a", "b"], 4.0), run("r2", ["c"], 6.0)]
    argv = ["agent_recall.py", "--pool", *map(str, paths), "--family", "merge"]
    outputs = ["--out", str(tmp_path / "o.json"), "--plot", str(tmp_path / "o.png")]
    monkeypatch.setattr(sys, "argv", [*argv, "--index", str(index), *outputs])
    agent_recall.main()
    out = capsys.readouterr().out
    assert out.startswith("2 scenes")  # a and c
    assert "| oncoming | 2 / 20 | 0.50 / 1.00 | -0.50 [-0.60, -0.40] |" in out
    summary = json.loads((tmp_path / "o.json").read_text())
    assert summary["recall"]["kind"]["oncoming"]["2s"] == {"learned": 0.5, "analytic": 1.0}
    assert (tmp_path / "o.png").stat().st_size > 0

    monkeypatch.setattr(sys, "argv", [*argv[:-1], "cut_in", "--index", str(index)])
    with pytest.raises(SystemExit, match="none of the 3 scenes"):
        agent_recall.main()
