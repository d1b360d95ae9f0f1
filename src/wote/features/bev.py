"""BEV semantic rasters, current and future (pdm_spec §10, wote_spec §7).

Grid (defaults): ``(H, W) = (128, 256)`` pixels of 0.25 m; **row = forward x in [0, 32) m** (row 0
at the rear axle, nothing behind the ego), **col = y in [-32, 32) m** (col 0 at y = -32 m, the
right side). A point (x, y) lands at ``(floor(x / 0.25), floor((y + 32) / 0.25))``: 10 m ahead,
5 m left is row 40, col 148. A pixel belongs to a shape when its centre is inside.

Classes (:class:`BevClass`), painted in this order so later ones overwrite earlier ones:
1 road (LANE + INTERSECTION polygons, filled), 2 walkways (filled), 3 centerlines (all lane and
lane-connector centerlines, 2 px thick), 4 static objects, 5 vehicles, 6 pedestrians, 7 ego.
Bicycles are not drawn (as the authors; ``BevConfig.bicycle_label`` changes that).

Deviations from the authors' targets (``WoTE_targets.py``), each with a switch:

* pedestrians keep label 6; the authors' code overwrites them with label 7, the ego's
  (wote_spec §12.1, 1). ``authors_pedestrian_label=True`` reproduces it;
* the ego box is the true footprint of ``scene.vehicle`` (Pacifica 5.176 x 2.297 m, centred
  1.461 m ahead of the rear axle); the authors draw a 4.0 x 2.0 m box centred *at* the rear axle.
  ``authors_ego_box=True`` reproduces it;
* pixel sampling is by pixel centre with floor, where cv2 on truncated coordinates is used by
  the authors (edges may differ by a pixel; x in (-0.25, 0) m is off the grid here, row 0 there);
* the future map of a proposal draws the ego at its **simulated** pose (the rollout of that
  proposal) rather than one random anchor's endpoint on the logged future (design.md).

Shape letters: N proposals, T times, H/W grid, A objects.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import IntEnum

import numpy as np

from wote.core.geometry import box_corners, ego_footprint, global_to_local
from wote.core.raster import (
    Grid,
    box_pixels,
    polygon_pixels,
    polyline_segments,
    segment_pixels,
)
from wote.core.types import SIM_DT_S, MapLayer, ObjectType, Rollout, Scene
from wote.sensors.common import (
    ObjectBoxes,
    ego_pose,
    local_centerlines,
    local_polygons,
    object_boxes,
)


class BevClass(IntEnum):
    """The 8 BEV semantic labels (``num_bev_classes = 8``)."""

    BACKGROUND = 0
    ROAD = 1
    WALKWAY = 2
    CENTERLINE = 3
    STATIC_OBJECT = 4
    VEHICLE = 5
    PEDESTRIAN = 6
    EGO = 7


NUM_BEV_CLASSES = len(BevClass)
ROAD_LAYERS = (MapLayer.LANE, MapLayer.INTERSECTION)
WALKWAY_LAYERS = (MapLayer.WALKWAY,)
STATIC_CATEGORIES = (
    ObjectType.TRAFFIC_CONE,
    ObjectType.BARRIER,
    ObjectType.CZONE_SIGN,
    ObjectType.GENERIC_OBJECT,
)


@dataclass(frozen=True)
class BevConfig:
    """The BEV semantic grid and drawing choices (defaults: WoTE ``configs/default.py``)."""

    pixel_size_m: float = 0.25
    height_px: int = 128  # rows, along x
    width_px: int = 256  # columns, along y
    x_min_m: float = 0.0
    y_min_m: float = -32.0
    centerline_thickness_px: float = 2.0
    authors_ego_box: bool = False  # True: 4.0 x 2.0 m box centred at the rear axle
    authors_ego_box_size_m: tuple[float, float] = (4.0, 2.0)
    authors_pedestrian_label: bool = False  # True: pedestrians get label 7 (the authors' bug)
    bicycle_label: int | None = None  # None: bicycles are not drawn (as the authors)

    @property
    def grid(self) -> Grid:
        return Grid(self.x_min_m, self.y_min_m, self.pixel_size_m, (self.height_px, self.width_px))

    @property
    def pedestrian_label(self) -> int:
        return int(BevClass.EGO if self.authors_pedestrian_label else BevClass.PEDESTRIAN)


def widened(bev: BevConfig, margin_px: tuple[int, int, int, int]) -> BevConfig:
    """``bev`` larger by ``margin_px`` pixels on its x_min, x_max, y_min and y_max sides (same
    pixel size; the original grid is rows ``m[0]:m[0] + H``, columns ``m[2]:m[2] + W``)."""
    x0, x1, y0, y1 = margin_px
    if min(margin_px) < 0:
        raise ValueError(f"margin_px {margin_px}: must be >= 0")
    return replace(
        bev,
        x_min_m=bev.x_min_m - x0 * bev.pixel_size_m,
        y_min_m=bev.y_min_m - y0 * bev.pixel_size_m,
        height_px=bev.height_px + x0 + x1,
        width_px=bev.width_px + y0 + y1,
    )


def _origin(scene: Scene, frame_index: int, pose: np.ndarray | None) -> np.ndarray:
    if pose is None:
        return ego_pose(scene, frame_index)
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"ego_pose_in_scene: expected a finite (3,) pose, got {pose!r}")
    return pose


def ego_box_corners(poses: np.ndarray, scene: Scene, config: BevConfig = BevConfig()) -> np.ndarray:
    """Ego box corners ``(..., 4, 2)`` (FL, RL, RR, FR) for rear-axle poses ``(..., >=3)``."""
    poses = np.asarray(poses, dtype=np.float64)
    if config.authors_ego_box:
        length, width = config.authors_ego_box_size_m
        return box_corners(poses[..., :2], poses[..., 2], length, width)
    return ego_footprint(poses, scene.vehicle)


def bev_static_map(
    scene: Scene, origin_pose: np.ndarray, config: BevConfig = BevConfig()
) -> np.ndarray:
    """Map layers only (classes 1-3) in the frame of ``origin_pose`` ``(3,)`` (scene frame).

    Returns:
        ``(H, W)`` uint8 labels.
    """
    grid = config.grid
    out = np.zeros(grid.shape, np.uint8)
    polys = scene.map.polygons
    for label, layers in ((BevClass.ROAD, ROAD_LAYERS), (BevClass.WALKWAY, WALKWAY_LAYERS)):
        coords, offsets = local_polygons(polys, origin_pose, layers)
        _, rows, cols = polygon_pixels(coords, offsets, grid)
        out[rows, cols] = label
    coords, offsets = local_centerlines(scene, origin_pose)
    half_width_m = config.centerline_thickness_px * config.pixel_size_m / 2.0
    _, rows, cols = segment_pixels(polyline_segments(coords, offsets), half_width_m, grid)
    out[rows, cols] = BevClass.CENTERLINE
    return out


def object_layers(config: BevConfig) -> list[tuple[int, tuple[int, ...]]]:
    """(label, categories) in painting order."""
    layers = [
        (int(BevClass.STATIC_OBJECT), tuple(int(c) for c in STATIC_CATEGORIES)),
        (int(BevClass.VEHICLE), (int(ObjectType.VEHICLE),)),
    ]
    if config.bicycle_label is not None:
        layers.append((int(config.bicycle_label), (int(ObjectType.BICYCLE),)))
    layers.append((config.pedestrian_label, (int(ObjectType.PEDESTRIAN),)))
    return layers


def paint_objects(canvas: np.ndarray, boxes: ObjectBoxes, config: BevConfig = BevConfig()) -> None:
    """Paint object boxes (local frame) into ``canvas`` ``(H, W)`` in place, in class order."""
    if len(boxes) == 0:
        return
    corners = boxes.corners()
    grid = config.grid
    for label, cats in object_layers(config):
        sel = np.isin(boxes.category, cats)
        if sel.any():
            _, rows, cols = box_pixels(corners[sel], grid)
            canvas[rows, cols] = label


def rigid_flow(start: ObjectBoxes, end: ObjectBoxes, bev: BevConfig) -> np.ndarray:
    """``(2, H, W)`` pixels from each pixel of the objects ``start`` to the same point of the
    same object in ``end`` (NaN: not in ``end``); 0 off the objects. Overlaps as painted."""
    grid = bev.grid
    centres = grid.pixel_centres()  # (H, W, 2)
    n = max(int(start.index.max(initial=-1)), int(end.index.max(initial=-1))) + 1
    slot = np.full(n, -1, np.int64)  # agent -> its row in ``end``
    slot[end.index] = np.arange(len(end))
    flow = np.zeros((2, *grid.shape), np.float32)
    corners = start.corners()
    for _, cats in object_layers(bev):
        sel = np.flatnonzero(np.isin(start.category, cats))
        if not len(sel):
            continue
        owner, rows, cols = box_pixels(corners[sel], grid)
        box = sel[owner]
        dst = slot[start.index[box]]  # (P,) row in ``end``, -1: not there
        seen = dst >= 0
        d = np.full((len(box), 2), np.nan)  # (P, 2) metres along rows, cols
        xy = centres[rows[seen], cols[seen]]
        d[seen] = rigid_shift(xy, start, box[seen], end, dst[seen])
        flow[:, rows, cols] = d.T / grid.pixel_size_m
    return flow


def rigid_shift(
    xy: np.ndarray, start: ObjectBoxes, i: np.ndarray, end: ObjectBoxes, j: np.ndarray
) -> np.ndarray:
    """``(P, 2)`` metres from points ``xy (P, 2)`` on boxes ``start[i]`` to the same points of
    the same objects' boxes ``end[j]`` (their rigid motion from one to the other)."""
    p = xy - start.center_m[i]
    turn = end.heading_rad[j] - start.heading_rad[i]
    c, s = np.cos(turn), np.sin(turn)
    p1 = np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]], -1) + end.center_m[j]
    return p1 - xy


def bev_semantic_map(
    scene: Scene,
    frame_index: int | None = None,
    ego_pose_in_scene: np.ndarray | None = None,
    config: BevConfig = BevConfig(),
) -> np.ndarray:
    """The BEV semantic map at a frame, centred on the ego.

    Args:
        scene: the scene.
        frame_index: which frame's objects to draw (default: ``scene.t0_index``).
        ego_pose_in_scene: ``(3,)`` rear-axle pose of the ego (scene frame) that defines the
            raster frame and where the ego box is drawn (at the raster origin); default the
            logged pose at ``frame_index``. Closed-loop callers pass the simulated pose.
        config: grid and drawing options.

    Returns:
        ``(H, W)`` uint8 labels (:class:`BevClass`).
    """
    f = scene.t0_index if frame_index is None else int(frame_index)
    origin = _origin(scene, f, ego_pose_in_scene)
    out = bev_static_map(scene, origin, config)
    paint_objects(out, object_boxes(scene, f, origin), config)
    _, rows, cols = box_pixels(ego_box_corners(np.zeros((1, 3)), scene, config), config.grid)
    out[rows, cols] = BevClass.EGO
    return out


def rollout_time_indices(
    times_s: Sequence[float], num_states: int, dt_s: float = SIM_DT_S
) -> np.ndarray:
    """Rollout state indices ``(T,)`` of the given times (must be multiples of ``dt_s``)."""
    times = np.asarray(times_s, dtype=np.float64).reshape(-1)
    idx = np.round(times / dt_s).astype(np.int64)
    if np.any(np.abs(idx * dt_s - times) > 1e-6) or np.any(idx < 0) or np.any(idx >= num_states):
        raise ValueError(
            f"times_s {times.tolist()}: need multiples of {dt_s} s within the rollout's "
            f"{(num_states - 1) * dt_s:.1f} s"
        )
    return idx


def future_bev_maps(
    scene: Scene,
    rollout_states: np.ndarray | Rollout,
    times_s: Sequence[float] = (2.0, 4.0),
    config: BevConfig = BevConfig(),
    rollout_dt_s: float = SIM_DT_S,
) -> np.ndarray:
    """Future BEV semantic maps of every proposal's simulated rollout, in the t0 ego frame.

    For each time, the map layers (identical to the current BEV) and the logged objects at that
    time are rendered once; each proposal's ego box is then stamped at its simulated pose. All
    proposals and times are stamped in one vectorised pass.

    Args:
        scene: the scene (the log supplies the objects at ``t0 + t``).
        rollout_states: ``(N, S, >=3)`` simulated rear-axle states in the scene frame, index 0 =
            now, spaced ``rollout_dt_s`` (``wote.sim`` gives ``(N, 41, 11)``), or a
            :class:`~wote.core.types.Rollout` (its ``dt_s`` is used).
        times_s: the future times (seconds after now), e.g. ``(2.0, 4.0)``.
        config: grid and drawing options.

    Returns:
        ``(N, T, H, W)`` uint8 labels.
    """
    if isinstance(rollout_states, Rollout):
        rollout_states, rollout_dt_s = rollout_states.states, rollout_states.dt_s
    states = np.asarray(rollout_states, dtype=np.float64)
    if states.ndim != 3 or states.shape[-1] < 3:
        raise ValueError(f"rollout_states: expected (N, S, >=3), got {states.shape}")
    n = states.shape[0]
    t_idx = rollout_time_indices(times_s, states.shape[1], rollout_dt_s)
    if not np.all(np.isfinite(states[:, t_idx, :3])):
        raise ValueError("rollout_states: non-finite pose at a requested time")
    step = rollout_dt_s / scene.dt_s
    if abs(step - round(step)) > 1e-6:
        raise ValueError(
            f"rollout_dt_s {rollout_dt_s} is not a multiple of scene.dt_s {scene.dt_s}"
        )
    frames = scene.t0_index + t_idx * round(step)
    if np.any(frames >= scene.num_frames):
        raise ValueError(
            f"Scene[{scene.token}]: times_s {list(times_s)} go past the log's last frame "
            f"({(scene.num_frames - 1 - scene.t0_index) * scene.dt_s:.1f} s after now)"
        )
    origin = ego_pose(scene, scene.t0_index)
    static = bev_static_map(scene, origin, config)
    grid = config.grid
    t = len(t_idx)
    out = np.empty((n, t, *grid.shape), np.uint8)
    for j, f in enumerate(frames):  # a handful of times, not proposals
        base = static.copy()
        paint_objects(base, object_boxes(scene, int(f), origin), config)
        out[:, j] = base
    poses = global_to_local(origin, states[:, t_idx, :3])  # (N, T, 3) in the t0 frame
    owner, rows, cols = box_pixels(ego_box_corners(poses, scene, config).reshape(-1, 4, 2), grid)
    out.reshape(n * t, *grid.shape)[owner, rows, cols] = BevClass.EGO
    return out
