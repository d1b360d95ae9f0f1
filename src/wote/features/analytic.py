"""The analytic world model's future BEV (no ground truth): what a constant-velocity forecast of
the observed objects and the simulated ego give, drawn on the BEV grid of the targets.

:func:`forecast_boxes` moves every object seen in the past frames from its last sighting at its
last velocity (static objects stay), at each future time, in the t0 ego frame.
:func:`analytic_future_base` draws the map layers and those boxes, ``(K, H, W)`` uint8 in the
classes of :class:`wote.features.bev.BevClass` with no ego; :func:`simulated_ego_corners` gives the
ego's box at those times when each proposal is simulated from the current ego state (LQR +
bicycle, the evaluation's simulator: something a car can do at t0); :func:`analytic_future_maps`
stamps the ego into the base. Objects last seen more than ``max_age_s`` before t0 are dropped.
:func:`analytic_flow` is the same forecast as a forward flow on the current grid (where each
object pixel goes): the constant-velocity prior of the learned fine path's motion
(``bev_decoder.fine.flow_prior``, :mod:`wote.model.fine_bev`).

Shape letters: N proposals, K future times, A objects, H/W grid.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from wote.core.geometry import global_to_local, points_to_local, wrap_atan2
from wote.core.observation import Observation
from wote.core.raster import box_pixels
from wote.core.types import Trajectory
from wote.features.bev import (
    BevClass,
    BevConfig,
    bev_static_map,
    ego_box_corners,
    paint_objects,
    rigid_flow,
)
from wote.scoring.score import simulate_plans
from wote.sensors.common import ObjectBoxes, ego_pose
from wote.sim.rollout import SimConfig


@dataclass(frozen=True)
class AnalyticConfig:
    """Forecast options: objects last seen more than ``max_age_s`` before t0 are dropped."""

    max_age_s: float = 1.0


def forecast_boxes(
    observation: Observation, times_s: Sequence[float], config: AnalyticConfig = AnalyticConfig()
) -> list[ObjectBoxes]:
    """One :class:`ObjectBoxes` per time (t0 ego frame): every object at its last sighting moved
    by its last velocity for ``age + t`` seconds (static objects do not move)."""
    past = observation.history
    ag, t0, dt = past.agents, past.t0_index, past.dt_s
    origin = ego_pose(past, t0)
    seen = ag.valid[: t0 + 1]  # (H, A)
    last = t0 - np.argmax(seen[::-1], axis=0)  # (A,) last frame with a sighting
    age_s = (t0 - last) * dt
    keep = np.flatnonzero(seen.any(0) & (age_s <= config.max_age_s + 1e-9))
    xy = ag.xy_m[last[keep], keep]  # (A', 2) scene frame
    velocity = np.where(ag.is_agent[keep, None], ag.velocity_mps[last[keep], keep], 0.0)
    heading = wrap_atan2(ag.heading_rad[last[keep], keep] - origin[2])
    out = []
    for t in times_s:
        moved = xy + velocity * (age_s[keep] + float(t))[:, None]
        out.append(
            ObjectBoxes(
                index=keep,
                category=ag.category[keep].astype(np.int64),
                center_m=points_to_local(origin, moved),
                heading_rad=heading,
                size_m=ag.size_m[keep],
            )
        )
    return out


def analytic_future_base(
    observation: Observation,
    times_s: Sequence[float],
    bev: BevConfig,
    config: AnalyticConfig = AnalyticConfig(),
) -> np.ndarray:
    """``(K, H, W)`` uint8: the map layers and the forecast objects at each time, no ego."""
    past = observation.history
    static = bev_static_map(past, ego_pose(past, past.t0_index), bev)
    base = np.broadcast_to(static, (len(times_s), *static.shape)).copy()
    for k, boxes in enumerate(forecast_boxes(observation, times_s, config)):
        paint_objects(base[k], boxes, bev)
    return base


def analytic_flow(
    observation: Observation,
    times_s: Sequence[float],
    bev: BevConfig,
    config: AnalyticConfig = AnalyticConfig(),
) -> np.ndarray:
    """``(K, 2, H, W)`` float32 pixels (d_row, d_col): on the pixels of each forecast object at
    t0, its constant-velocity displacement to each time (the forward flow of
    :func:`wote.labels.future_flow.future_flow`, from the past frames only); 0 elsewhere."""
    now, *later = forecast_boxes(observation, (0.0, *times_s), config)
    flow = np.zeros((len(later), 2, *bev.grid.shape), np.float32)
    for k, boxes in enumerate(later):
        flow[k] = rigid_flow(now, boxes, bev)
    return flow


def simulated_ego_corners(
    observation: Observation,
    plans: np.ndarray,
    times_s: Sequence[float],
    bev: BevConfig,
    sim: SimConfig = SimConfig(),
) -> np.ndarray:
    """Plans ``(N, T, 3)`` (t0 ego frame) -> the simulated ego box ``(N, K, 4, 2)`` at each
    time (t0 ego frame), tracked from the current ego state by the evaluation's simulator."""
    past = observation.history
    states = simulate_plans(past, Trajectory(np.asarray(plans, np.float64)), sim)  # (N, 41, 11)
    idx = np.round(np.asarray(times_s) / sim.dt_s).astype(np.int64)
    poses = global_to_local(ego_pose(past, past.t0_index), states[:, idx, :3])  # (N, K, 3)
    return ego_box_corners(poses, past, bev)


def analytic_future_maps(base: np.ndarray, corners: np.ndarray, bev: BevConfig) -> np.ndarray:
    """``base (K, H, W)`` + ego ``corners (N, K, 4, 2)`` -> ``(N, K, H, W)`` uint8 (ego on top)."""
    n, k = corners.shape[:2]
    out = np.broadcast_to(base, (n, *base.shape)).copy()
    owner, rows, cols = box_pixels(corners.reshape(-1, 4, 2), bev.grid)
    out.reshape(n * k, *base.shape[1:])[owner, rows, cols] = BevClass.EGO
    return out
