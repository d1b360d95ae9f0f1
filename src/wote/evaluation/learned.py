"""A trained agent at test time: ``LearnedAgent(module).plan(observation) -> Trajectory``.

Its inputs are built from the observation exactly as the training cache built them
(:func:`wote.features.inputs.encode_inputs`: the same sensor seed and quantisation), so the model
sees at test time what it saw in training. Models that score trajectories on their simulated ego
boxes (``wote_analytic``, or ``world_model.ego_pose = simulated``) get the evaluation's simulator
for their refined trajectories (:func:`wote.features.analytic.simulated_ego_corners`).

``precision="bf16"`` runs the model under ``torch.autocast`` in bfloat16 (CPU or GPU); the plan
comes back in float64 either way. It changes no weights and is a test-time choice, measured
against fp32 in ``benchmarks/RESULTS.md`` before anyone relies on it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from wote.core.observation import Observation
from wote.core.types import PLAN_DT_S, Trajectory, ValidationError
from wote.features.analytic import simulated_ego_corners
from wote.features.inputs import decode_inputs, encode_inputs
from wote.training.checkpoints import load_module
from wote.training.config import (
    future_times,
    input_margin_px,
    model_inputs,
    needs_ego_boxes,
    uses_anchors,
)
from wote.training.dataset import make_spec
from wote.training.module import AgentModule

PRECISIONS = ("fp32", "bf16")


class LearnedAgent:
    """A trained agent: ``plan(observation) -> Trajectory (1, 8, 3)`` (WoTE: the refined
    proposal with the highest final reward); ``plan_batch`` runs B observations in one pass."""

    def __init__(
        self, module: AgentModule, device: str | torch.device = "cpu", precision: str = "fp32"
    ):
        if precision not in PRECISIONS:
            raise ValidationError(f"precision {precision!r}: use one of {', '.join(PRECISIONS)}")
        self.precision = precision
        self.module = module.to(device).eval()
        self.config = module.config
        self.device = torch.device(device)
        inputs, margin = model_inputs(self.config), input_margin_px(self.config)
        spec = make_spec(self.config.data, inputs, (), margin_px=margin).input_spec()
        self.spec = replace(spec, future_times_s=future_times(self.config))

    def simulator(self, observations: Sequence[Observation]) -> Callable[[Tensor], Tensor] | None:
        """The model's ``simulate_ego``: trajectories (B, M, T, 3) -> simulated ego boxes
        (B, M, K, 4, 2) at the world model's times, or None for models that need none."""
        if not needs_ego_boxes(self.config):
            return None
        times, bev = future_times(self.config), self.config.data.targets.bev
        sim = self.config.data.scoring.sim

        def simulate(trajectories: Tensor) -> Tensor:
            plans = trajectories.detach().double().cpu().numpy()
            corners = [
                simulated_ego_corners(o, p, times, bev, sim) for o, p in zip(observations, plans)
            ]
            return torch.from_numpy(np.stack(corners)).float().to(trajectories.device)

        return simulate

    def run(self, observations: Sequence[Observation], targets: dict | None = None, **kwargs):
        """The model's output on a batch of observations (simulator wired in where needed)."""
        features = self.features(observations)
        return self.module.model(
            features, targets, simulate_ego=self.simulator(observations), **kwargs
        )

    def features(self, observations: Sequence[Observation]) -> dict[str, Tensor]:
        """Batched model inputs ``(B, ...)`` of the observations."""
        items = [decode_inputs(encode_inputs(o, self.spec), self.spec) for o in observations]
        return {k: torch.stack([x[k] for x in items]).to(self.device) for k in items[0]}

    def autocast(self) -> AbstractContextManager:
        """The precision's context: bfloat16 autocast, or nothing for fp32."""
        enabled = self.precision == "bf16"
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=enabled)

    @torch.no_grad()
    def forward(self, observations: Sequence[Observation]):
        """The model's full output on a batch, at the agent's precision (WoTEOutput: proposals,
        rewards; PlannerOutput for baselines)."""
        with self.autocast():
            if uses_anchors(self.config):
                return self.run(observations)
            return self.module.model(self.features(observations))

    def output(self, observation: Observation):
        """:meth:`forward` on one observation."""
        return self.forward([observation])

    def plan_batch(self, observations: Sequence[Observation]) -> list[Trajectory]:
        poses = self.forward(observations).trajectory.double().cpu().numpy()
        return [Trajectory(p[None], PLAN_DT_S) for p in poses]

    def plan(self, observation: Observation) -> Trajectory:
        return self.plan_batch([observation])[0]


def load_agent(
    checkpoint: str | Path,
    device: str = "cpu",
    expected_agent: str | None = None,
    overrides: tuple[str, ...] = (),
    anchors: np.ndarray | None = None,
    precision: str = "fp32",
) -> LearnedAgent:
    """The agent of a checkpoint, optionally with test-time config ``overrides`` (fields that
    change no weights), other ``anchors`` ``(N, 8, 3)`` (Table 7's unseen anchors) and another
    ``precision`` (see the module docstring)."""
    module = load_module(checkpoint, overrides, expected_agent)
    if anchors is not None:
        module.model.set_anchors(np.array(anchors, np.float32))
    return LearnedAgent(module, device, precision)
