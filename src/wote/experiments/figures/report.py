"""The benchmark's report: ``DIR/report.md`` and its PNG plots under ``DIR/report``.

* ``pdms.png``: PDMS per agent (bar chart);
* ``proposals_<k>.png`` (paper Fig. 5): a test scene with WoTE's refined proposals coloured by
  their predicted final reward (Eq. 4), the chosen one in red and TransFuser's plan dashed;
* ``future_bev_<k>.png``: for the chosen trajectory, the world model's decoded future BEV maps
  (:func:`wote.model.losses.decode_bev` of the future BEV logits) beside the maps rendered from
  the *simulated* rollout of that trajectory (:func:`wote.features.bev.future_bev_maps`), and the
  current BEV (decoded vs target);
* ``imagination.png``: WoTE's chosen proposal on one scene, its imagined future BEV beside the
  analytic world model's input and the simulated future (with ``world_model.json``'s IoU table);
* the training curves of every run (``train/<agent>/curves.png``, linked, not copied).

The scenes shown are those where WoTE gains most over TransFuser in PDMS and the one where it
loses most (an honest failure case), from the per-scene CSVs of the evaluation.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from wote.core.io import write_bytes_atomic, write_text_atomic
from wote.core.observation import observe
from wote.core.types import PLAN_DT_S, Scene, Trajectory
from wote.evaluation.compare import PairedDifference
from wote.evaluation.learned import LearnedAgent, load_agent
from wote.experiments.figures.drive import closed_loop_section
from wote.experiments.figures.imagination import iou_table_lines, plot_imagination
from wote.experiments.figures.viz import plot_bev, plot_scene
from wote.features.bev import bev_semantic_map, future_bev_maps
from wote.model.losses import decode_bev
from wote.scoring.score import simulate_plans
from wote.training.config import future_times


def _figure(figsize: tuple[float, float]) -> Figure:
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> None:
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=90)
    write_bytes_atomic(path, buf.getvalue())


def pick_scenes(bench, k: int) -> list[Scene]:
    """``k`` test scenes: the largest WoTE - TransFuser PDMS gains, then the largest loss."""
    scenes = bench.test_scenes()
    names = ("wote", "transfuser")
    if k < 1 or not all((bench.layout.eval(n) / "scores.csv").exists() for n in names):
        return scenes[:k]
    w, t = (bench.scene_scores(n) for n in names)
    if not w or not t:
        return scenes[:k]
    gain = np.array([w.get(s.token, 0.0) - t.get(s.token, 0.0) for s in scenes])
    order = list(np.argsort(-gain, kind="stable"))
    picked = order[: max(k - 1, 1)]
    if k > 1 and order[-1] not in picked:
        picked.append(order[-1])
    return [scenes[i] for i in picked]


def plot_pdms_bars(rows: list[dict], path: Path) -> None:
    fig = _figure((7.0, 3.5))
    ax = fig.add_subplot(1, 1, 1)
    names = [r["agent"] for r in rows]
    values = [100 * r["pdms"] for r in rows]
    colours = ["C3" if n == "wote" else "C0" for n in names]
    ax.bar(names, values, color=colours)
    for i, v in enumerate(values):
        ax.text(i, v + 0.5, f"{v:.1f}", ha="center", fontsize=8)
    ax.set(ylabel="PDMS (%)", ylim=(0, 105), title="PDMS on the synthetic test split")
    ax.tick_params(axis="x", labelrotation=20)
    _save(fig, path)


@torch.no_grad()
def wote_outputs(agent: LearnedAgent, scene: Scene):
    """(test-time output, output with the chosen trajectory's future BEV logits decoded)."""
    model = agent.module.model
    features = agent.features([observe(scene)])
    out = model(features)
    targets = {"sampled_index": out.anchor_index.gather(1, out.chosen_index[:, None])}
    return out, model(features, targets, return_bev=True)


def plot_proposals(scene: Scene, out, baseline: Trajectory | None, path: Path) -> None:
    """Paper Fig. 5: refined proposals coloured by final reward over the scene."""
    fig = _figure((6.5, 6.5))
    ax = fig.add_subplot(1, 1, 1)
    plot_scene(scene, ax=ax, extent_m=35.0)
    poses = out.refined_trajectories[0].cpu().numpy()  # (N, T, 3)
    reward = out.final_reward[0].cpu().numpy()  # (N,)
    norm = Normalize(float(np.percentile(reward, 5)), float(reward.max()))
    cmap = ScalarMappable(norm, "viridis")
    for i in np.argsort(reward):  # best drawn last, on top
        ax.plot(
            poses[i, :, 1],
            poses[i, :, 0],
            color=cmap.to_rgba(reward[i]),
            lw=0.8,
            alpha=0.8,
            zorder=7,
        )
    best = poses[int(out.chosen_index[0])]
    ax.plot(best[:, 1], best[:, 0], color="red", lw=2.5, zorder=8, label="WoTE (chosen)")
    if baseline is not None:
        b = baseline.poses[0]
        ax.plot(b[:, 1], b[:, 0], "--", color="magenta", lw=2.0, zorder=8, label="TransFuser")
    ax.legend(loc="lower left", fontsize=7)
    fig.colorbar(cmap, ax=ax, shrink=0.7, label="predicted final reward (Eq. 4)")
    _save(fig, path)


def plot_future_bev(scene: Scene, out, config, path: Path) -> None:
    """Decoded (world model) vs simulated future BEV of the chosen trajectory, plus t = 0."""
    bev_cfg, times = config.data.targets.bev, future_times(config)
    chosen = out.trajectory[0].double().cpu().numpy()[None]
    states = simulate_plans(scene, Trajectory(chosen, PLAN_DT_S), config.data.scoring.sim)
    simulated = future_bev_maps(scene, states, times, bev_cfg)[0]  # (K, H, W)
    predicted = decode_bev(out.future_bev_logits[0, 0], config.loss).cpu().numpy()  # (K, H, W)
    rows = [
        (
            "t = 0 s",
            decode_bev(out.bev_logits[0], config.loss).cpu().numpy(),
            bev_semantic_map(scene, None, None, bev_cfg),
        )
    ]
    rows += [(f"t = {t:g} s", predicted[j], simulated[j]) for j, t in enumerate(times)]
    fig = _figure((8.0, 2.3 * len(rows)))
    for i, (label, pred, sim) in enumerate(rows):
        for j, (img, what) in enumerate(((pred, "predicted"), (sim, "simulated / target"))):
            ax = fig.add_subplot(len(rows), 2, 2 * i + j + 1)
            plot_bev(img, ax=ax, config=bev_cfg, legend=(i == 0 and j == 0))
            agree = float((pred == sim).mean())
            ax.set_title(
                f"{label} {what}" + (f" (pixel agreement {agree:.0%})" if j else ""), fontsize=8
            )
    _save(fig, path)


def world_model_section(bench, table: dict, ckpts: dict[str, Path], figs: Path) -> list[str]:
    """``world_model.json`` as a table, and for the report's first scene the learned and the
    analytic world model's futures beside the simulated one, for the same proposal."""
    md = [
        "## Imagination: per-class IoU of predicted vs simulated future BEV",
        "",
        "`world_model.json` (`wote.experiments.imagination`): `wote` / `wote_analytic` for the "
        "trajectory each selects, `/random_anchors` for the refined proposals of "
        f"{table['meta']['random_anchors_per_scene']} random anchors a scene; pixels pooled over "
        f"the {table['meta']['scenes']} test scenes.",
        "",
        *iou_table_lines(table),
        "",
    ]
    if "wote" in ckpts:
        scene = pick_scenes(bench, 1)[0]
        wote = load_agent(ckpts["wote"])
        plot_imagination(scene, wote, {"wote": wote.plan(observe(scene))}, figs / "imagination.png")
        md += [
            "WoTE's chosen proposal on one scene: what the learned world model imagines, what the "
            "analytic one is fed, and the simulated future, at each time.",
            "",
            "![imagined vs analytic vs simulated](report/imagination.png)",
            "",
        ]
    return md


def _md_table(rows: list[dict]) -> list[str]:
    lines = ["| agent | NC | DAC | EP | TTC | C | PDMS |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        vals = " | ".join(f"{100 * r[k]:.1f}" for k in ("nc", "dac", "ep", "ttc", "comfort"))
        lines.append(f"| {r['agent']} | {vals} | **{100 * r['pdms']:.1f}** |")
    return lines


def write_report(bench, results: dict, ckpts: dict[str, Path]) -> Path:
    """Write ``DIR/report.md`` and the plots; returns the report's path."""
    root = bench.layout.root
    figs = root / "report"
    rows = results["rows"]
    plot_pdms_bars(rows, figs / "pdms.png")
    md = [
        "# WoTE benchmark (synthetic world)",
        "",
        f"Seed {results['seed']}; test split of {rows[0]['num_scenes']} scenes; EP against "
        "PDM-Closed (NAVSIM evaluation). Percentages.",
        "",
        *_md_table(rows),
        "",
        "![PDMS per agent](report/pdms.png)",
        "",
    ]
    if results.get("comparisons"):
        md += [
            "Paired per-scene differences (bootstrap interval of the mean, "
            "`wote.evaluation.compare`):",
            "",
        ]
        md += [f"- {PairedDifference(**c).describe()}" for c in results["comparisons"]]
        md += [""]
    md += [
        "## Stage wall times",
        "",
        "| stage | seconds | skipped in the last run |",
        "|---|---|---|",
    ]
    md += [
        f"| {s['stage']} | {s['seconds']} | {s.get('skipped', False)} |" for s in results["stages"]
    ]
    if "wote" in ckpts:
        wote = load_agent(ckpts["wote"])
        base = load_agent(ckpts["transfuser"]) if "transfuser" in ckpts else None
        md += [
            "",
            "## Proposals coloured by predicted reward (paper Fig. 5)",
            "",
            "Refined proposals of WoTE, coloured by final reward (yellow = best); red: the "
            "chosen trajectory; dashed magenta: TransFuser; dashed green: the human log. "
            "Beside each: the world model's future BEV (decoded logits) of the chosen "
            "trajectory vs the BEV rendered from its simulated rollout.",
            "",
        ]
        for k, scene in enumerate(pick_scenes(bench, bench.config.report_scenes)):
            out, with_futures = wote_outputs(wote, scene)
            plot_proposals(
                scene, out, base.plan(observe(scene)) if base else None, figs / f"proposals_{k}.png"
            )
            plot_future_bev(scene, with_futures, wote.config, figs / f"future_bev_{k}.png")
            md += [
                f"### {scene.token}",
                "",
                f"![proposals](report/proposals_{k}.png)",
                f"![future BEV](report/future_bev_{k}.png)",
                "",
            ]
    if results.get("world_model"):
        md += world_model_section(bench, results["world_model"], ckpts, figs)
    if results.get("closed_loop"):
        quick = bench.config.closed_loop_routes == "quick"
        md += closed_loop_section(
            root / ("closed_loop" if quick else "closed_loop_full"),
            results["closed_loop"],
            results.get("closed_loop_comparisons", []),
            figs,
            root,
        )
    md += ["## Training curves", ""]
    for name in ckpts:
        curves = bench.layout.train(name) / "curves.png"
        if curves.exists():
            md += [f"### {name}", "", f"![{name}]({curves.relative_to(root)})", ""]
    path = root / "report.md"
    write_text_atomic(path, "\n".join(md) + "\n")
    return path
