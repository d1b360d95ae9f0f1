"""Reactive futures for the world-model targets and the anchor labels (issue 13, item 5).

``data.sim.agents`` (:class:`FutureAgentsConfig`): ``log_replay`` (default, NAVSIM's: the other
agents follow the log whatever the ego does) or ``idm``: each anchor is rolled out with the other
vehicles driven by :func:`wote.sim.idm_agents.idm_rollout`, which follows the anchor's simulated
ego as one more leader; pedestrians, static objects and vehicles that cannot be snapped to a lane
replay the log. With ``idm``, an anchor's label (:func:`score_with_agents`) is scored against its
own agents, its future BEV target draws them (:func:`future_bases`), and its forward flow target
moves the t0 objects as they move (:func:`future_flows`, stored sparse: the pixels the t0 objects
cover are the same for every anchor; a backward flow lives on each future's own objects and is not
built).

The evaluation itself stays NAVSIM's (log replay): this changes what the models are trained on,
and is measured open loop by training on it and scoring as always.

:func:`score_with_agents` scores each rollout against its own :class:`ScoringContext` with the
scorer's own row metrics (:func:`wote.metrics.pdms.score_rows`) and puts the rows together as
:func:`wote.metrics.pdms.score_rollouts` does for one proposal set (EP over the set); with every
rollout on the logged agents it gives exactly ``score_rollouts`` (tested). NAVSIM v1's batch DDC
(``v1_compat``) is not supported here.

Cost: one IDM rollout is ~0.6 s of Python on the loaded 2-core CPU (50 steps, every vehicle
projected on every path), so ``idm`` labels cost that times the anchors of every scene.

Shape letters: N rollouts, K future times, H/W grid.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from wote.core.geometry import points_to_local, wrap_atan2
from wote.core.types import Agents, Scene, ValidationError
from wote.features.bev import (
    BevConfig,
    bev_static_map,
    paint_objects,
    rigid_flow,
    rollout_time_indices,
)
from wote.labels.future_flow import covered
from wote.metrics.context import ScoringContext
from wote.metrics.pdms import score_rows
from wote.metrics.progress import normalise
from wote.scoring.score import EvalConfig
from wote.sensors.common import ObjectBoxes, ego_pose, object_boxes
from wote.sim.idm_agents import IDMAgentConfig, idm_rollout

AGENT_POLICIES = ("log_replay", "idm")
REWARDS = ("nc", "dac", "ep", "ttc", "comfort", "pdms")


@dataclass(frozen=True)
class FutureAgentsConfig:
    """How the other agents move in the anchors' simulated futures (targets and labels)."""

    agents: str = "log_replay"  # "log_replay" | "idm"
    # wote's IDM defaults (IDMAgentConfig: harder braking than NAVSIM v2's stage one, whose
    # b = 2 m/s^2 lets a follower run into an anchor that stops; the scorer's sim.agents=idm
    # keeps NAVSIM v2's settings, sim.rollout.navsim_v2_idm_agents, to match its benchmark)
    idm: IDMAgentConfig = field(default_factory=IDMAgentConfig)
    num_steps: int = 50  # frames 0..50 at 0.1 s, as the scorer's observation

    def __post_init__(self) -> None:
        if self.agents not in AGENT_POLICIES:
            raise ValueError(f"sim.agents: {self.agents!r} is not one of {AGENT_POLICIES}")


def anchor_agents(scene: Scene, states: np.ndarray, config: FutureAgentsConfig) -> list[Agents]:
    """The other agents of each rollout ``states (N, 41, 11)`` on frames 0..num_steps from t0:
    the log for every rollout, or each rollout's own reactive IDM traffic."""
    t0 = scene.t0_index
    if config.agents == "log_replay":
        return [scene.agents.frames(t0, t0 + config.num_steps + 1)] * len(states)
    return [idm_rollout(scene, s, config.idm, config.num_steps) for s in states]


def score_with_agents(
    scene: Scene, states: np.ndarray, agents: Sequence[Agents], config: EvalConfig
) -> dict[str, np.ndarray]:
    """NC, DAC, EP (over the set), TTC, comfort and PDMS ``(N,)`` of rollouts ``(N, 41, 11)``,
    each against its own agents (see the module docstring)."""
    scorer = replace(config.scorer, vehicle=scene.vehicle)
    if scorer.v1_compat:
        raise ValidationError("score_with_agents: v1_compat (batch DDC) is not supported")
    rows = []
    cache: dict[int, ScoringContext] = {}
    for i, a in enumerate(agents):  # rollouts sharing one Agents object share its context
        if id(a) not in cache:
            cache[id(a)] = ScoringContext.from_scene(scene, scorer, a)
        rows.append(score_rows(states[i : i + 1], cache[id(a)], scorer))
    cat = {k: np.concatenate([getattr(r, k) for r in rows]) for k in ("nc", "dac", "ttc")}
    comfort = np.concatenate([r.comfort for r in rows])
    progress = np.concatenate([r.progress_m for r in rows])
    multi = cat["nc"] * cat["dac"]
    masked = progress * multi
    best = np.max(masked) if len(masked) else 0.0
    ep = normalise(masked, best, multi, scorer.progress_distance_threshold_m)
    weighted = (
        scorer.progress_weight * ep
        + scorer.ttc_weight * cat["ttc"]
        + scorer.comfort_weight * comfort
    ) / scorer.weight_sum
    return {**cat, "ep": ep, "comfort": comfort, "pdms": multi * weighted}


def future_bases(
    scene: Scene,
    agents: Sequence[Agents],
    times_s: Sequence[float],
    bev: BevConfig,
    dt_s: float = 0.1,
) -> np.ndarray:
    """``(N, K, H, W)`` uint8: the map and each rollout's own agents at the K times (t0 frame,
    no ego), the per-rollout counterpart of :func:`wote.labels.future_bev.future_bev_parts`."""
    origin = ego_pose(scene, scene.t0_index)
    static = bev_static_map(scene, origin, bev)
    idx = rollout_time_indices(times_s, agents[0].valid.shape[0], dt_s)

    def draw(a: Agents) -> np.ndarray:  # (K, H, W)
        maps = np.broadcast_to(static, (len(idx), *static.shape)).copy()
        for k, f in enumerate(idx):
            paint_objects(maps[k], _boxes(a, int(f), origin), bev)
        return maps

    return _per_rollout(agents, draw)


def future_flows(
    scene: Scene,
    agents: Sequence[Agents],
    times_s: Sequence[float],
    bev: BevConfig,
    dt_s: float = 0.1,
) -> tuple[np.ndarray, np.ndarray]:
    """Each rollout's forward flow target, sparse: ``index (P,)`` int32, the flat grid indices of
    the pixels the t0 objects cover (the only pixels a forward flow is not 0 on, the same for
    every rollout), and ``values (N, K, 2, P)`` float32 pixels (d_row, d_col; NaN where the object
    has left), each rollout's own agents moving the t0 objects; :func:`dense_flows` gives the
    maps. With the logged agents every rollout's maps are exactly
    ``future_flow(scene, times_s, bev, "forward")`` (tested)."""
    origin = ego_pose(scene, scene.t0_index)
    now = object_boxes(scene, scene.t0_index, origin)
    index = np.flatnonzero(covered(now, bev)).astype(np.int32)
    idx = rollout_time_indices(times_s, agents[0].valid.shape[0], dt_s)

    def move(a: Agents) -> np.ndarray:  # (K, 2, P)
        flows = [rigid_flow(now, _boxes(a, int(f), origin), bev) for f in idx]
        return np.stack([f.reshape(2, -1)[:, index] for f in flows])

    return index, _per_rollout(agents, move)


def dense_flows(index: np.ndarray, values: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """:func:`future_flows`' ``index (P,)`` and ``values (S, K, 2, P)`` -> ``(S, K, 2, H, W)``
    float32 (0 off the listed pixels)."""
    out = np.zeros((*values.shape[:3], shape[0] * shape[1]), np.float32)
    out[..., index] = values
    return out.reshape(*values.shape[:3], *shape)


def _per_rollout(agents: Sequence[Agents], make: Callable[[Agents], np.ndarray]) -> np.ndarray:
    """``make(a)`` stacked over the rollouts' agents ``(N, ...)``, made once per distinct
    :class:`Agents` object (log replay's rollouts share one)."""
    made: dict[int, np.ndarray] = {}
    for a in agents:
        if id(a) not in made:
            made[id(a)] = make(a)
    return np.stack([made[id(a)] for a in agents])


def _boxes(agents: Agents, frame: int, origin: np.ndarray) -> ObjectBoxes:
    idx = np.flatnonzero(agents.valid[frame])
    return ObjectBoxes(
        index=idx,
        category=agents.category[idx].astype(np.int64),
        center_m=points_to_local(origin, agents.xy_m[frame, idx]),
        heading_rad=wrap_atan2(agents.heading_rad[frame, idx] - origin[2]),
        size_m=agents.size_m[idx],
    )
