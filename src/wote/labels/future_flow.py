"""World-model targets (ground truth): how each BEV pixel's content moves from t0 to the futures.

The fine path of the BEV decoder (:mod:`wote.model.fine_bev`) draws a future by moving the
current scene along a flow. Learned only through that sampling, the flow stays near zero
(issue 13): the gradient reaches a few pixels, a vehicle moves up to 40 in 2 s. This target
supervises the flow directly from the log, in pixels (rows, columns of the target grid).

``motion = "backward"`` (the flow lives on the future's pixels):

* a pixel covered at time t by a logged object that is also in the log at t0 gets the
  displacement to the same point of that object at t0: the object's rigid motion, inverted;
* a pixel no object covers at t or at t0 gets 0 (the scene there stays where it is);
* NaN (unknown) where nothing in the current scene is the source: a pixel covered by an object
  that is not in the log at t0 (it entered the scene), and a pixel an object covered at t0 but
  none covers at t (the object moved away; sampling the current scene in place would draw it
  again, and what lay under it is not in the current scene).

``motion = "forward"`` (the flow lives on the current pixels): a pixel covered at t0 by an object
gets the displacement to the same point of that object at t (NaN when it has left the log by
then); every other pixel 0.

Objects overlap as :func:`wote.features.bev.paint_objects` paints them (the last layer wins), so
the flow belongs to the class the map shows. The other agents follow the log (the
``log_replay`` futures): the flow is the same for every anchor. With reactive agents each anchor
has its own forward flow (:func:`wote.labels.reactive.future_flows`). The ego is not in the map
(the decoder is given its box).

Shape letters: K future times, H/W grid.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wote.core.types import Scene, ValidationError
from wote.features.bev import BevConfig, paint_objects, rigid_flow
from wote.sensors.common import ObjectBoxes, ego_pose, object_boxes

MOTIONS = ("backward", "forward")


def future_flow(
    scene: Scene,
    times_s: Sequence[float],
    bev: BevConfig = BevConfig(),
    motion: str = "backward",
) -> np.ndarray:
    """``(K, 2, H, W)`` float32 flow in pixels (d_row, d_col), t0 ego frame: ``backward``, at
    each future time where each pixel's content was at t0; ``forward``, where each current
    pixel's content is at that time (see the module docstring; NaN: unknown)."""
    if motion not in MOTIONS:
        raise ValueError(f"future_flow: motion {motion!r} not in {MOTIONS}")
    step = np.asarray(times_s, np.float64) / scene.dt_s
    frames = scene.t0_index + np.round(step).astype(np.int64)
    if np.any(np.abs(step - np.round(step)) > 1e-6) or np.any(frames >= scene.num_frames):
        raise ValidationError(
            f"Scene[{scene.token}]: future times {list(times_s)} are not frames of the log "
            f"(dt {scene.dt_s} s, {scene.num_frames - scene.t0_index} frames from t0)"
        )
    origin = ego_pose(scene, scene.t0_index)
    now = object_boxes(scene, scene.t0_index, origin)
    flow = np.zeros((len(frames), 2, *bev.grid.shape), np.float32)
    covered_now = covered(now, bev) if motion == "backward" else None
    for k, f in enumerate(frames):  # a handful of times
        later = object_boxes(scene, int(f), origin)
        if covered_now is None:
            flow[k] = rigid_flow(now, later, bev)
        else:
            flow[k] = rigid_flow(later, now, bev)
            flow[k][:, covered_now & ~covered(later, bev)] = np.nan  # left: no source
    return flow


def covered(boxes: ObjectBoxes, bev: BevConfig) -> np.ndarray:
    """``(H, W)`` bool: the pixels :func:`~wote.features.bev.paint_objects` paints ``boxes`` on."""
    canvas = np.zeros(bev.grid.shape, np.uint8)  # 0 = background, which no object is
    paint_objects(canvas, boxes, bev)
    return canvas != 0
