"""What the fine path's forward splat could draw if its head read the exact current map (issue 13,
item 3): the vehicle IoU of the logged t0 vehicles, splatted along a flow, against the logged
vehicles at each future time, for three flows: zero (nothing moves), the constant-velocity prior
(``fine.flow_prior``, :func:`wote.features.analytic.analytic_flow`, from the past frames only)
and the logged motion itself (the oracle, :func:`wote.labels.future_flow.future_flow`).

The one-hot vehicle layer of the current BEV is splatted with :func:`wote.model.fine_bev.splat`
(the decoder's own operator) and a pixel counts as vehicle where at least ``--threshold`` of a
vehicle lands. IoU is pooled over the scenes, as ``world_model_iou.py``'s; the target here is the
logged objects only (no ego box painted over them), so the numbers are of the same kind as that
script's vehicle column, not the same pixels. ``--margin-m`` splats from a source grid that
much larger on every side (one value) or on the x_min, x_max, y_min, y_max sides (four; the
LiDAR's 64 m x 64 m around the ego is ``32 0 0 0`` around the target) and crops the result to the
target (the decoder's fine map is the target's extent: a car off it cannot be moved onto it).

    python benchmarks/splat_ceiling.py --config runs/x/config.yaml --data runs/benchmark/data/val
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from wote.core.config import load_config
from wote.core.observation import observe
from wote.core.types import Scene
from wote.data.dataset import iter_scenes
from wote.features.analytic import analytic_flow
from wote.features.bev import BevClass, BevConfig, paint_objects, widened
from wote.labels.future_flow import future_flow
from wote.model.bev_motion import normalised_flow, splat
from wote.sensors.common import ego_pose, object_boxes
from wote.training.config import TrainConfig, future_times

FLOWS = ("zero", "constant_velocity", "logged")


def vehicles(scene: Scene, frame: int, origin: np.ndarray, bev: BevConfig) -> np.ndarray:
    """``(H, W)`` bool: the logged vehicles of ``frame`` in the frame of ``origin``."""
    canvas = np.zeros(bev.grid.shape, np.uint8)
    paint_objects(canvas, object_boxes(scene, frame, origin), bev)
    return canvas == BevClass.VEHICLE


def splat_mask(mask: np.ndarray, flow_px: np.ndarray, threshold: float) -> np.ndarray:
    """``mask (H, W)`` bool moved along ``flow_px (K, 2, H, W)`` pixels -> ``(K, H, W)`` bool."""
    k = flow_px.shape[0]
    source = torch.from_numpy(mask.astype(np.float32))[None, None].expand(k, 1, *mask.shape)
    moved = splat(source, normalised_flow(torch.from_numpy(np.nan_to_num(flow_px))))
    return moved[:, 0].numpy() >= threshold


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--config", type=Path, required=True, help="a WoTE TrainConfig (times, bev)"
    )
    parser.add_argument("--data", type=Path, required=True, help="a split")
    parser.add_argument("--scenes", type=int, default=0, help="first N scenes (0 = all)")
    parser.add_argument("--threshold", type=float, default=0.5)
    parser.add_argument(
        "--margin-m", type=float, nargs="+", default=[0.0], help="source grid margin: 1 or 4"
    )
    args = parser.parse_args()
    config = load_config(TrainConfig, args.config)
    times, bev = future_times(config), config.data.targets.bev
    if len(args.margin_m) not in (1, 4):
        parser.error(f"--margin-m: 1 or 4 values, got {len(args.margin_m)}")
    x0, x1, y0, y1 = (
        round(m / bev.pixel_size_m) for m in args.margin_m * (4 // len(args.margin_m))
    )
    source_bev = widened(bev, (x0, x1, y0, y1))
    crop = np.s_[:, x0 : x0 + bev.height_px, y0 : y0 + bev.width_px]
    inter = np.zeros((len(FLOWS), len(times)))
    union = np.zeros((len(FLOWS), len(times)))
    n = 0
    for _, scene, _, _ in iter_scenes(args.data):
        if args.scenes and n >= args.scenes:
            break
        if isinstance(scene, Exception):  # a file that cannot be read: its own error
            raise scene
        n += 1
        origin = ego_pose(scene, scene.t0_index)
        now = vehicles(scene, scene.t0_index, origin, source_bev)
        flows = {  # future_flow first: it names the scene whose log ends before the times
            "logged": future_flow(scene, times, source_bev, "forward"),
            "zero": np.zeros((len(times), 2, *source_bev.grid.shape), np.float32),
            "constant_velocity": analytic_flow(observe(scene), times, source_bev),
        }
        frames = [scene.t0_index + round(t / scene.dt_s) for t in times]
        later = np.stack([vehicles(scene, f, origin, bev) for f in frames])  # (K, H, W)
        for i, name in enumerate(FLOWS):
            moved = splat_mask(now, flows[name], args.threshold)[crop]
            inter[i] += (moved & later).sum(axis=(1, 2))
            union[i] += (moved | later).sum(axis=(1, 2))
    print(
        f"vehicle IoU of the splatted logged t0 vehicles (source margins x_min, x_max, y_min, "
        f"y_max {[p * bev.pixel_size_m for p in (x0, x1, y0, y1)]} m), {n} scenes of {args.data}:"
    )
    for i, name in enumerate(FLOWS):
        cells = ", ".join(
            f"{t:g}s {inter[i, k] / max(union[i, k], 1):.2f}" for k, t in enumerate(times)
        )
        print(f"  {name:18s} {cells}")


if __name__ == "__main__":
    main()
