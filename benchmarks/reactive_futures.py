"""Reactive futures, measured open loop (issue 13, item 5): how much the anchor labels and the
future BEV targets change when the other vehicles react to each anchor's ego (IDM,
``data.sim.agents=idm``) instead of replaying the log.

For the first ``--scenes`` scenes of a split and ``--anchors`` anchors each (evenly spread over
the anchor set), prints the share of anchors whose NC, TTC or PDMS label changes, the mean
absolute change of the PDMS label, the pixel agreement of the vehicle class between the two
futures at each time, how far the forward flow targets of the t0 objects' pixels differ (metres,
:func:`wote.labels.reactive.future_flows`; mean and share over 1 m), plus the seconds per IDM
rollout on this machine.

    python benchmarks/reactive_futures.py --data runs/benchmark/data/train \\
        --anchors-file runs/benchmark/anchors/anchors_256.npz --scenes 8 --anchors 16
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from wote.core.types import Trajectory
from wote.data.dataset import iter_scenes
from wote.features.bev import BevClass, BevConfig
from wote.labels.anchors import load_anchors
from wote.labels.reactive import (
    FutureAgentsConfig,
    anchor_agents,
    future_bases,
    future_flows,
    score_with_agents,
)
from wote.scoring.score import EvalConfig, simulate_plans


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--anchors-file", type=Path, required=True)
    parser.add_argument("--scenes", type=int, default=8)
    parser.add_argument("--anchors", type=int, default=16)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    poses = load_anchors(args.anchors_file).poses
    pick = np.linspace(0, len(poses) - 1, args.anchors).round().astype(int)
    config = EvalConfig(ep_reference="proposal_set")
    bev = BevConfig(pixel_size_m=0.5, height_px=64, width_px=128)
    scenes = [s for _, s, _, _ in iter_scenes(args.data)][: args.scenes]
    changed = {"nc": [], "ttc": [], "pdms": []}
    delta, agree, idm_s, flow_gap = [], [], [], []
    for scene in scenes:
        states = simulate_plans(scene, Trajectory(poses[pick].astype(np.float64)), config.sim)
        log = anchor_agents(scene, states, FutureAgentsConfig())
        start = time.perf_counter()
        idm = anchor_agents(scene, states, FutureAgentsConfig(agents="idm"))
        idm_s.append((time.perf_counter() - start) / len(states))
        a = score_with_agents(scene, states, log, config)
        b = score_with_agents(scene, states, idm, config)
        for k in changed:
            changed[k].append(np.abs(a[k] - b[k]) > 1e-9)
        delta.append(b["pdms"] - a["pdms"])
        va = future_bases(scene, log[:1], (2.0, 4.0), bev)[0] == BevClass.VEHICLE  # (K, H, W)
        vb = future_bases(scene, idm, (2.0, 4.0), bev) == BevClass.VEHICLE  # (N, K, H, W)
        inter, union = (va & vb).sum((0, 2, 3)), (va | vb).sum((0, 2, 3))
        agree.append(np.where(union > 0, inter / np.maximum(union, 1), np.nan))
        _, fa = future_flows(scene, log[:1], (2.0, 4.0), bev)  # (1, K, 2, P) pixels
        _, fb = future_flows(scene, idm, (2.0, 4.0), bev)  # (N, K, 2, P)
        gap = np.linalg.norm(fb - fa, axis=2) * bev.pixel_size_m  # (N, K, P) metres, NaN: left
        flow_gap.append(gap.transpose(1, 0, 2).reshape(2, -1))  # (K, N * P)
    d = np.concatenate(delta)
    gaps = np.concatenate(flow_gap, axis=1)  # (K, pixels of all scenes and anchors)
    known = np.isfinite(gaps)
    share_over = np.where(known, gaps > 1.0, False).sum(1) / np.maximum(known.sum(1), 1)
    gap_mean = [  # None: no t0 object pixel with a known target
        round(float(np.nanmean(g)), 3) if np.isfinite(g).any() else None for g in gaps
    ]
    result = {
        "scenes": len(scenes),
        "anchors_per_scene": len(pick),
        "share_changed": {k: float(np.concatenate(v).mean()) for k, v in changed.items()},
        "pdms_idm_minus_log": {"mean": float(d.mean()), "mean_abs": float(np.abs(d).mean())},
        "vehicle_iou_log_vs_idm": dict(zip(("2s", "4s"), np.nanmean(agree, 0).round(3).tolist())),
        "object_flow_gap_m": dict(zip(("2s", "4s"), gap_mean)),
        "object_flow_gap_over_1m": dict(zip(("2s", "4s"), share_over.round(3).tolist())),
        "seconds_per_idm_rollout": float(np.mean(idm_s)),
    }
    print(json.dumps(result, indent=1))
    if args.out:
        args.out.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
