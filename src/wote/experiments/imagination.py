"""How well the world models imagine the future: per-class IoU of predicted against simulated
future BEV (issue 13, item 1), written by ``wote benchmark`` to ``DIR/world_model.json``.

For every test scene and every world model, the futures of two sets of proposals are compared
with the BEV rendered from the *simulated* rollout of the same proposal
(:func:`wote.features.bev.future_bev_maps`: the ego tracked by LQR + bicycle, the other objects
from the log), at the world model's times (2 s and 4 s):

* ``<model>``: the trajectory the agent selects (its chosen refined proposal);
* ``<model>/random_anchors``: ``num_random`` anchors drawn per scene (seeded by the scene's
  position), i.e. the refined proposals of those anchors, the ones the agent scores.

Models: ``wote`` (the learned world model: its future BEV logits drawn by
:func:`wote.model.losses.decode_bev`, the argmax shifted by ``loss.bev_decode_tau``) and
``wote_analytic`` (the raster the analytic world model is fed: the map, a constant-velocity
forecast of the objects seen in the past frames and the simulated ego box,
:mod:`wote.features.analytic`). The IoU of a class pools its pixels over all scenes and proposals
(intersection sum / union sum), so scenes without pedestrians do not count as perfect.

``analytic@wote`` (and ``/random_anchors``): the analytic raster of exactly the proposals WoTE
selects (and of its random anchors), the bar the learned world model has to clear on the same
trajectories.

``world_model.json``: ``{model: {class: {"2s": iou, "4s": iou}}}`` for the classes
``CLASSES`` (road for reference), plus ``"meta"`` (scenes, proposals a scene, seed) and, for
models whose decoder has a fine-path flow, ``"flow"``: ``{model: {metric: {"2s": metres}}}``, the
flow's end-point error on the vehicles against the logged motion (:class:`FlowCounter`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from wote.core.io import write_json_atomic
from wote.core.observation import observe
from wote.core.types import Scene, Trajectory
from wote.evaluation.learned import LearnedAgent, load_agent
from wote.experiments.layout import newer_than
from wote.features.analytic import (
    analytic_future_base,
    analytic_future_maps,
    simulated_ego_corners,
)
from wote.features.bev import BevClass, BevConfig, bev_semantic_map, future_bev_maps
from wote.labels.future_flow import future_flow
from wote.model.losses import decode_bev
from wote.scoring.score import simulate_plans
from wote.training.config import future_times

CLASSES = {
    "vehicle": BevClass.VEHICLE,
    "pedestrian": BevClass.PEDESTRIAN,
    "ego": BevClass.EGO,
    "road": BevClass.ROAD,
}


def iou_counts(predicted: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Labels ``(S, K, H, W)`` of S proposals at K times -> pixel intersections and unions
    ``(2, C, K)`` of the ``CLASSES``, summed over the proposals."""
    out = np.zeros((2, len(CLASSES), predicted.shape[1]))
    for i, label in enumerate(CLASSES.values()):
        p, t = predicted == label, target == label
        out[0, i], out[1, i] = (p & t).sum(axis=(0, 2, 3)), (p | t).sum(axis=(0, 2, 3))
    return out


def probability_on_target(logits: torch.Tensor, target: np.ndarray) -> np.ndarray:
    """Future logits ``(S, K, L, H, W)`` and target labels ``(S, K, H, W)`` -> ``(2, C, K)``:
    each of the ``CLASSES``' summed predicted probability on its own target pixels, and the
    count of those pixels (their ratio near 0: the decoder has given the class up)."""
    prob = torch.softmax(logits.float(), dim=2).cpu().numpy()
    out = np.zeros((2, len(CLASSES), target.shape[1]))
    for i, label in enumerate(CLASSES.values()):
        on = target == label  # (S, K, H, W)
        out[0, i] = (prob[:, :, int(label)] * on).sum(axis=(0, 2, 3))
        out[1, i] = on.sum(axis=(0, 2, 3))
    return out


class IoUCounter:
    """Pixel intersections and unions per class and time, pooled over everything added."""

    def __init__(self, times_s: Sequence[float]):
        self.times = tuple(times_s)
        self.inter = np.zeros((len(CLASSES), len(self.times)))
        self.union = np.zeros((len(CLASSES), len(self.times)))

    def add(self, predicted: np.ndarray, target: np.ndarray) -> None:
        """``predicted``, ``target``: ``(S, K, H, W)`` labels of S proposals at the K times."""
        inter, union = iou_counts(predicted, target)
        self.inter += inter
        self.union += union

    def result(self) -> dict[str, dict[str, float | None]]:
        """``{class: {"2s": iou, ...}}``; None where a class never appears."""
        out = {}
        for i, name in enumerate(CLASSES):
            out[name] = {
                f"{t:g}s": (
                    float(self.inter[i, k] / self.union[i, k]) if self.union[i, k] else None
                )
                for k, t in enumerate(self.times)
            }
        return out


def simulated_futures(scene: Scene, trajectories: np.ndarray, agent: LearnedAgent) -> np.ndarray:
    """``(S, K, H, W)`` BEV of the simulated rollouts of trajectories ``(S, T, 3)`` (targets)."""
    config = agent.config
    states = simulate_plans(
        scene, Trajectory(trajectories.astype(np.float64)), config.data.scoring.sim
    )
    return future_bev_maps(scene, states, future_times(config), config.data.targets.bev)


def analytic_futures(scene: Scene, trajectories: np.ndarray, agent: LearnedAgent) -> np.ndarray:
    """``(S, K, H, W)`` rasters the analytic world model is fed for trajectories ``(S, T, 3)``."""
    config, obs = agent.config, observe(scene)
    times, bev = future_times(config), config.data.targets.bev
    base = analytic_future_base(obs, times, bev)
    corners = simulated_ego_corners(obs, trajectories, times, bev, config.data.scoring.sim)
    return analytic_future_maps(base, corners, bev)


class FlowCounter:
    """End-point error (metres) of the fine path's flow against the logged motion
    (:func:`wote.labels.future_flow.future_flow`) on the vehicles' pixels (of the futures for a
    backward flow, of the current map for a forward one, :func:`flow_pixels_of`), per time,
    beside the error of a zero flow (nothing moves); ``moving``: pixels whose target moves more
    than ``moving_m``."""

    def __init__(self, times_s: Sequence[float], pixel_m: float, moving_m: float = 0.5):
        self.times, self.pixel_m, self.moving_m = tuple(times_s), pixel_m, moving_m
        self.sums = np.zeros((4, len(self.times)))  # flow, zero, flow moving, zero moving
        self.counts = np.zeros((2, len(self.times)))  # all, moving

    def add(self, flow: np.ndarray, target: np.ndarray, maps: np.ndarray) -> None:
        """``flow (S, K, 2, H, W)`` pixels, ``target (K, 2, H, W)`` (NaN: unknown), the target
        maps ``(S, K, H, W)``."""
        known = (maps == BevClass.VEHICLE) & np.isfinite(target).all(1)[None]  # (S, K, H, W)
        goal = np.nan_to_num(target)[None]
        error = np.linalg.norm(flow - goal, axis=2) * self.pixel_m  # (S, K, H, W)
        still = np.linalg.norm(goal, axis=2) * self.pixel_m  # the zero flow's error
        moving = known & (still > self.moving_m)
        for row, mask in ((0, known), (2, moving)):
            self.sums[row] += np.where(mask, error, 0).sum(axis=(0, 2, 3))
            self.sums[row + 1] += np.where(mask, still, 0).sum(axis=(0, 2, 3))
            self.counts[row // 2] += mask.sum(axis=(0, 2, 3))

    def result(self) -> dict[str, dict[str, float | None]]:
        names = (
            "vehicle_epe_m",
            "vehicle_zero_flow_epe_m",
            "moving_epe_m",
            "moving_zero_flow_epe_m",
        )
        return {
            name: {
                f"{t:g}s": float(self.sums[i, k] / n) if (n := self.counts[i // 2, k]) else None
                for k, t in enumerate(self.times)
            }
            for i, name in enumerate(names)
        }


def flow_pixels_of(scene: Scene, future: np.ndarray, motion: str, bev: BevConfig) -> np.ndarray:
    """The maps ``(S, K, H, W)`` whose pixels a flow lives on: the futures ``future`` for a
    backward flow, the current BEV (broadcast) for a forward one."""
    if motion == "backward":
        return future
    return np.broadcast_to(bev_semantic_map(scene, None, None, bev), future.shape)


@torch.no_grad()
def proposals_and_logits(
    agent: LearnedAgent, scene: Scene, anchor_index: np.ndarray | None
) -> tuple[np.ndarray, torch.Tensor | None, int, np.ndarray | None]:
    """The evaluated trajectories ``(S, T, 3)`` of the chosen proposal (first) and of the
    anchors ``anchor_index`` ``(R,)``, the learned world model's future BEV logits
    ``(S, K, L, H, W)`` (None for the analytic agent), the chosen anchor's index and the fine
    path's flow ``(S, K, 2, H, W)`` in pixels (None without one)."""
    out = agent.run([observe(scene)])
    chosen = int(out.anchor_index[0, out.chosen_index[0]])
    picked = [chosen, *([] if anchor_index is None else anchor_index.tolist())]
    position = torch.tensor(picked, device=out.anchor_index.device)  # index = arange at test
    evaluated = out.evaluated_trajectories[0, position].double().cpu().numpy()
    if agent.config.agent != "wote":
        return evaluated, None, chosen, None
    out = agent.run([observe(scene)], {"sampled_index": position[None]}, return_bev=True)
    flow = None if out.future_flow is None else out.future_flow[0].float().cpu().numpy()
    return evaluated, out.future_bev_logits[0], chosen, flow


def proposals_and_predictions(
    agent: LearnedAgent, scene: Scene, anchor_index: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None, int, np.ndarray | None]:
    """:func:`proposals_and_logits` with the logits drawn as maps ``(S, K, H, W)`` uint8
    (:func:`wote.model.losses.decode_bev`, the agent's ``loss.bev_decode_tau``)."""
    evaluated, logits, chosen, flow = proposals_and_logits(agent, scene, anchor_index)
    if logits is None:
        return evaluated, None, chosen, flow
    decoded = decode_bev(logits, agent.config.loss).cpu().numpy().astype(np.uint8)
    return evaluated, decoded, chosen, flow


def world_model_iou(
    agent: LearnedAgent, scenes: Sequence[Scene], num_random: int = 4, seed: int = 0
) -> dict[str, dict]:
    """``{"selected": {class: {time: iou}}, "random_anchors": {...}}`` of one agent (``wote``:
    its decoded futures; ``wote_analytic``: its input rasters) over ``scenes``; with a fine-path
    flow also ``"flow"``: :class:`FlowCounter` over all the proposals."""
    times, bev = future_times(agent.config), agent.config.data.targets.bev
    motion = agent.config.model.bev_decoder.fine.motion
    counters = {k: IoUCounter(times) for k in ("selected", "random_anchors", "a_sel", "a_rand")}
    flows = FlowCounter(times, bev.pixel_size_m)
    n = agent.module.model.anchors.shape[0]
    for i, scene in enumerate(scenes):
        draw = np.random.default_rng([seed, i]).choice(n, min(num_random, n), replace=False)
        evaluated, predicted, _, flow = proposals_and_predictions(agent, scene, draw)
        analytic = analytic_futures(scene, evaluated, agent)
        target = simulated_futures(scene, evaluated, agent)
        if flow is not None:
            flows.add(
                flow,
                future_flow(scene, times, bev, motion),
                flow_pixels_of(scene, target, motion, bev),
            )
        if predicted is None:  # the analytic agent: its prediction is its input raster
            predicted = analytic
        counters["selected"].add(predicted[:1], target[:1])
        counters["random_anchors"].add(predicted[1:], target[1:])
        counters["a_sel"].add(analytic[:1], target[:1])
        counters["a_rand"].add(analytic[1:], target[1:])
    out = {k: counters[k].result() for k in ("selected", "random_anchors")}
    if agent.config.agent == "wote":  # the analytic bar on exactly these proposals
        out["analytic_selected"] = counters["a_sel"].result()
        out["analytic_random_anchors"] = counters["a_rand"].result()
    if flows.counts.any():
        out["flow"] = flows.result()
    return out


def world_model_table(
    agents: dict[str, LearnedAgent], scenes: Sequence[Scene], num_random: int = 4, seed: int = 0
) -> dict:
    """The content of ``world_model.json`` for the given agents (``wote``, ``wote_analytic``)."""
    table: dict = {}
    for name, agent in agents.items():
        result = world_model_iou(agent, scenes, num_random, seed)
        table[name] = result["selected"]
        table[f"{name}/random_anchors"] = result["random_anchors"]
        if "analytic_selected" in result:
            table[f"analytic@{name}"] = result["analytic_selected"]
            table[f"analytic@{name}/random_anchors"] = result["analytic_random_anchors"]
        if "flow" in result:
            table.setdefault("flow", {})[name] = result["flow"]
    table["meta"] = {
        "scenes": len(scenes),
        "random_anchors_per_scene": num_random,
        "seed": seed,
        "iou": "pixels pooled over scenes and proposals; predicted vs the BEV of the simulated "
        "rollout of the same proposal (ego by LQR + bicycle, objects from the log)",
    }
    return table


def world_model_stage(bench, ckpts: dict[str, Path]) -> dict | None:
    """The benchmark's stage (``bench``: a :class:`wote.experiments.benchmark.Benchmark`):
    ``DIR/world_model.json`` of the imagining agents trained there, on the test split; redone
    when a checkpoint or the test data is newer."""
    agents = {a: ckpts[a] for a in ("wote", "wote_analytic") if a in ckpts}
    if not agents:
        return None
    path = bench.layout.root / "world_model.json"

    def build() -> None:
        loaded = {a: load_agent(c) for a, c in agents.items()}
        table = world_model_table(loaded, bench.test_scenes(), seed=bench.config.seed)
        write_json_atomic(path, table)

    def done() -> bool:
        return newer_than(path, bench.layout.data_index("test"), *agents.values())

    bench.stages.run("world_model", done, build)
    return json.loads(path.read_text())
