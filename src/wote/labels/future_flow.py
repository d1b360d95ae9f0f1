"""World-model targets (ground truth): where each future BEV pixel's content was at t0.

The fine path of the BEV decoder (:mod:`wote.model.fine_bev`) draws a future by sampling the
current scene along a backward flow. Learned only through that sampling, the flow stays near zero
(issue 13): the gradient reaches a few pixels, a vehicle moves up to 40 in 2 s. This target
supervises the flow directly from the log:

* a pixel covered at time t by a logged object that is also in the log at t0 gets the
  displacement (rows, columns of the target grid) to the same point of that object at t0: the
  object's rigid motion, inverted;
* a pixel no object covers at t or at t0 gets 0 (the scene there stays where it is);
* NaN (unknown) where nothing in the current scene is the source: a pixel covered by an object
  that is not in the log at t0 (it entered the scene), and a pixel an object covered at t0 but
  none covers at t (the object moved away; sampling the current scene in place would draw it
  again, and what lay under it is not in the current scene).

Objects overlap as :func:`wote.features.bev.paint_objects` paints them (the last layer wins), so
the flow belongs to the class the target map shows. The other agents follow the log (the
``log_replay`` futures): the flow is the same for every anchor. The ego is not in the map (the
decoder is given its box).

Shape letters: K future times, H/W grid.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wote.core.raster import box_pixels
from wote.core.types import Scene, ValidationError
from wote.features.bev import BevConfig, object_layers
from wote.sensors.common import ObjectBoxes, ego_pose, object_boxes


def future_flow(scene: Scene, times_s: Sequence[float], bev: BevConfig = BevConfig()) -> np.ndarray:
    """``(K, 2, H, W)`` float32 backward flow in pixels (d_row, d_col), t0 ego frame: at each
    future time, where each pixel's content was at t0 (see the module docstring; NaN: unknown)."""
    step = np.asarray(times_s, np.float64) / scene.dt_s
    frames = scene.t0_index + np.round(step).astype(np.int64)
    if np.any(np.abs(step - np.round(step)) > 1e-6) or np.any(frames >= scene.num_frames):
        raise ValidationError(
            f"Scene[{scene.token}]: future times {list(times_s)} are not frames of the log "
            f"(dt {scene.dt_s} s, {scene.num_frames - scene.t0_index} frames from t0)"
        )
    origin = ego_pose(scene, scene.t0_index)
    grid = bev.grid
    now = object_boxes(scene, scene.t0_index, origin)
    slot = np.full(len(scene.agents.category), -1, np.int64)  # agent -> its row in ``now``
    slot[now.index] = np.arange(len(now))
    centres = grid.pixel_centres()  # (H, W, 2)
    covered_now = covered(now, bev)
    flow = np.zeros((len(frames), 2, *grid.shape), np.float32)
    for k, f in enumerate(frames):  # a handful of times
        later = object_boxes(scene, int(f), origin)
        flow[k][:, covered_now & ~covered(later, bev)] = np.nan  # left behind: no source
        corners = later.corners()
        for _, cats in object_layers(bev):
            sel = np.flatnonzero(np.isin(later.category, cats))
            if not len(sel):
                continue
            owner, rows, cols = box_pixels(corners[sel], grid)
            box = sel[owner]
            src = slot[later.index[box]]  # (P,) row in ``now``, -1: not in the log at t0
            seen = src >= 0
            d = np.full((len(box), 2), np.nan)  # (P, 2) rows, cols
            d[seen] = source_shift(
                centres[rows[seen], cols[seen]], later, box[seen], now, src[seen]
            )
            flow[k, :, rows, cols] = d / grid.pixel_size_m
    return flow


def source_shift(
    xy: np.ndarray, later: ObjectBoxes, i: np.ndarray, now: ObjectBoxes, j: np.ndarray
) -> np.ndarray:
    """``(P, 2)`` metres from points ``xy (P, 2)`` on boxes ``later[i]`` to the same points of the
    same objects' boxes ``now[j]`` (the rigid motion undone)."""
    p = xy - later.center_m[i]
    turn = now.heading_rad[j] - later.heading_rad[i]
    c, s = np.cos(turn), np.sin(turn)
    p0 = np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]], -1) + now.center_m[j]
    return p0 - xy


def covered(boxes: ObjectBoxes, bev: BevConfig) -> np.ndarray:
    """``(H, W)`` bool: the pixels any of the painted objects ``boxes`` cover."""
    mask = np.zeros(bev.grid.shape, bool)
    painted = np.isin(boxes.category, [c for _, cats in object_layers(bev) for c in cats])
    if painted.any():
        _, rows, cols = box_pixels(boxes.corners()[painted], bev.grid)
        mask[rows, cols] = True
    return mask
