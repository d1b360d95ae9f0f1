"""Pictures of imagined futures (issue 13, items 1 and 7).

:func:`plot_imagination`: a test scene with the given plans drawn over it, and for WoTE's chosen
proposal, at each world-model time, three BEV maps side by side: what the learned world model
imagines (its decoded future BEV, :func:`wote.model.losses.decode_bev`), what the analytic world
model is fed (the map, a constant-velocity forecast of the observed objects, the simulated ego
box), and the BEV of the proposal's simulated rollout (the target: ego by LQR + bicycle, objects
from the log). With a fine-path flow, arrows show it on the imagined panel and the logged motion
on the simulated one (:mod:`wote.labels.future_flow`): from each future vehicle pixel to where it
was at t0 (a backward flow), or from each current vehicle pixel to where it goes (a forward one).
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from wote.core.io import write_bytes_atomic
from wote.core.types import Scene, Trajectory
from wote.evaluation.learned import LearnedAgent
from wote.experiments.figures.viz import plot_bev, plot_scene
from wote.experiments.imagination import (
    analytic_futures,
    flow_pixels_of,
    proposals_and_predictions,
    simulated_futures,
)
from wote.features.bev import BevClass, BevConfig
from wote.labels.future_flow import future_flow
from wote.training.config import future_times

PLAN_COLOURS = {"wote": "red", "model_free": "tab:blue", "wote_analytic": "tab:purple"}


def plot_imagination(
    scene: Scene, wote: LearnedAgent, plans: dict[str, Trajectory], path: Path
) -> None:
    """The scene with ``plans`` (name -> plan) and WoTE's imagined vs analytic vs simulated
    future BEV of its chosen proposal at each time (see the module docstring)."""
    evaluated, predicted, _, flow = proposals_and_predictions(wote, scene, None)
    simulated = simulated_futures(scene, evaluated[:1], wote)[0]  # (K, H, W)
    analytic = analytic_futures(scene, evaluated[:1], wote)[0]
    times, bev = future_times(wote.config), wote.config.data.targets.bev
    arrows = {}  # column -> (K, 2, H, W) flow, (K, H, W) labels of the pixels it lives on
    if flow is not None:
        motion = wote.config.model.bev_decoder.fine.motion
        target = future_flow(scene, times, bev, motion)
        arrows = {
            0: (flow[0], flow_pixels_of(scene, predicted[:1], motion, bev)[0]),
            2: (target, flow_pixels_of(scene, simulated[None], motion, bev)[0]),
        }
    fig = Figure(figsize=(11.0, 3.0 + 2.4 * len(times)))
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(1 + len(times), 3, height_ratios=[1.6] + [1.0] * len(times))
    ax = fig.add_subplot(grid[0, :])
    plot_scene(scene, ax=ax, extent_m=35.0)
    for name, plan in plans.items():
        p = plan.poses[0]
        ax.plot(p[:, 1], p[:, 0], color=PLAN_COLOURS.get(name, "k"), lw=2.0, zorder=8, label=name)
    ax.legend(loc="lower left", fontsize=7)
    columns = (("WoTE imagines", predicted), ("analytic", analytic[None]), ("simulated", None))
    for k, t in enumerate(times):
        for j, (what, maps) in enumerate(columns):
            img = simulated[k] if maps is None else maps[0][k]
            a = fig.add_subplot(grid[1 + k, j])
            plot_bev(img, ax=a, config=bev, legend=(k == 0 and j == 0))
            if j in arrows:
                plot_flow(arrows[j][0][k], arrows[j][1][k] == BevClass.VEHICLE, bev, a)
            agree = "" if maps is None else f", {float((img == simulated[k]).mean()):.0%} agree"
            a.set_title(f"t = {t:g} s, {what}{agree}", fontsize=8)
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=80)
    write_bytes_atomic(path, buf.getvalue())


def iou_table_lines(table: dict) -> list[str]:
    """Markdown of ``world_model.json``: one row a model, one column a class and time."""
    models = [k for k in table if k not in ("meta", "run", "flow")]
    if not models:
        return []
    classes = list(table[models[0]])
    times = list(table[models[0]][classes[0]])
    head = [f"{c} {t}" for c in classes for t in times]
    lines = ["| model | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
    for m in models:
        cells = [table[m][c][t] for c in classes for t in times]
        lines.append(
            f"| {m} | " + " | ".join("-" if v is None else f"{v:.2f}" for v in cells) + " |"
        )
    return lines


def plot_flow(
    flow: np.ndarray, mask: np.ndarray, bev: BevConfig, ax: Axes, spacing_m: float = 1.5
) -> None:
    """Arrows from the pixels ``mask (H, W)`` (about every ``spacing_m``) along a flow ``(2, H,
    W)`` (pixels d_row, d_col; NaN skipped)."""
    step = max(round(spacing_m / bev.pixel_size_m), 1)
    keep = np.zeros_like(mask)
    keep[step // 2 :: step, step // 2 :: step] = True
    rows, cols = np.nonzero(keep & mask & np.isfinite(flow).all(0))
    if not len(rows):
        return
    xy = bev.grid.pixel_centres()[rows, cols]  # (P, 2) x forward, y left
    d = flow[:, rows, cols] * bev.pixel_size_m  # (2, P) metres along x, y
    ax.quiver(
        xy[:, 1],
        xy[:, 0],
        d[1],
        d[0],
        angles="xy",
        scale_units="xy",
        scale=1.0,
        color="k",
        width=0.004,
        zorder=5,
    )
