"""Which agents a WoTE checkpoint's imagined future drops: each logged vehicle's (``--class
pedestrian``: pedestrian's) pixel recall in the decoded future of the selected proposal and in the
analytic raster of the same proposal, grouped by how it moves and where it was at t0 (issue 13,
item 3; :mod:`wote.experiments.agent_recall`).

    python benchmarks/agent_recall.py --checkpoint OUT/best.ckpt --data runs/benchmark/data/val \\
        --out recall.json [--class pedestrian] [--set loss.bev_decode_tau=0.5]
    python benchmarks/agent_recall.py --pool seed101.npz seed102.npz \\
        [--family pedestrian --index seed101/index.json seed102/index.json]

``--out J.json`` also writes ``J.npz`` (the per-scene group counts, ``kind`` and ``origin``
``(N, K, G, 4)``: agents, target pixels, learned hits, analytic hits; ``false_px`` and
``left_px`` ``(N, 2, K)``; ``label``; ``times``; ``tokens``), which ``--pool`` reads back to print
several runs' scenes together. The interval of each difference is a 95 % percentile bootstrap
over scenes. ``--family`` keeps the scenes of those families (read from the splits'
``index.json``: ``--index`` or ``DATA/index.json``).
"""

from __future__ import annotations

import argparse
import io
import json
from pathlib import Path

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from tqdm import tqdm

from wote.cli.common import add_checkpoint_set_arg
from wote.core.io import write_bytes_atomic, write_json_atomic
from wote.data.dataset import iter_scenes
from wote.evaluation.compare import scene_bootstrap
from wote.evaluation.learned import load_agent
from wote.experiments.agent_recall import (
    CATEGORIES,
    KINDS,
    ORIGINS,
    group_counts,
    recall,
    recall_difference,
    scene_counts,
)
from wote.experiments.imagination import analytic_futures, proposals_and_logits, simulated_futures
from wote.features.bev import BevClass, bev_semantic_map
from wote.model.losses import decode_bev
from wote.training.config import future_times

DRAWN = ("learned", "analytic")


PER_SCENE = ("kind", "origin", "false_px", "left_px", "tokens")


def measure(agent, scenes: list, label: BevClass) -> dict[str, np.ndarray]:
    """Group counts of the scenes for the agents of ``label`` (see the module docstring)."""
    times = future_times(agent.config)
    bev = agent.config.data.targets.bev
    counts, tokens = [], []
    for scene in tqdm(scenes, desc="scenes", unit="scene"):
        evaluated, logits, _, _ = proposals_and_logits(agent, scene, None)
        target = simulated_futures(scene, evaluated, agent)[0]  # (K, H, W)
        learned = decode_bev(logits, agent.config.loss).cpu().numpy()[0]
        drawn = np.stack([learned, analytic_futures(scene, evaluated, agent)[0]])
        frames = scene.t0_index + np.round(np.asarray(times) / scene.dt_s).astype(int)
        now = bev_semantic_map(scene, config=bev)
        counts.append(scene_counts(scene, frames, target, drawn, now, bev.grid, label))
        tokens.append(scene.token)
    return {
        "kind": group_counts(counts, "kind", len(KINDS)),
        "origin": group_counts(counts, "origin", len(ORIGINS)),
        "false_px": np.stack([c["false_px"] for c in counts]),
        "left_px": np.stack([c["left_px"] for c in counts]),
        "label": np.asarray(BevClass(label).name.lower()),
        "times": np.asarray(times, float),
        "tokens": np.asarray(tokens),
    }


def table(grouped: np.ndarray, names: tuple[str, ...], times: np.ndarray, title: str) -> list[str]:
    """Markdown rows: per group and time, agents, target pixels, both recalls and their
    difference with its interval."""
    r = recall(grouped)
    diff, low, high = recall_difference(grouped)
    sums = grouped.sum(axis=0)
    head = f"| {title} | " + " | ".join(
        f"agents / px {t:g}s | learned / analytic {t:g}s | learned - analytic {t:g}s" for t in times
    )
    lines = [head + " |", "|---" * (1 + 3 * len(times)) + "|"]
    for g, name in enumerate(names):
        cells = []
        for k in range(len(times)):
            cells.append(f"{sums[k, g, 0]:.0f} / {sums[k, g, 1]:.0f}")
            if not sums[k, g, 1]:
                cells += ["-", "-"]
                continue
            cells.append(f"{r[k, g, 0]:.2f} / {r[k, g, 1]:.2f}")
            cells.append(f"{diff[k, g]:+.2f} [{low[k, g]:+.2f}, {high[k, g]:+.2f}]")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def false_pixels(result: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Summed over the scenes: each drawn map's pixels of the class where the target has none
    ``(2, K)``, those of them where the class was at t0 ``(2, K)``, the target's pixels ``(K,)``."""
    target_px = result["kind"].sum(axis=0)[:, :, 1].sum(axis=1)
    return result["false_px"].sum(axis=0), result["left_px"].sum(axis=0), target_px


def report(result: dict[str, np.ndarray]) -> dict:
    times, name = result["times"], str(result["label"])
    lines = [f"{len(result['tokens'])} scenes; {name} pixel recall of the selected proposal"]
    lines += [*table(result["kind"], KINDS, times, "motion"), ""]
    lines += [*table(result["origin"], ORIGINS, times, "at t0"), ""]
    false_px, left_px, target_px = false_pixels(result)
    for d, drawn in enumerate(DRAWN):
        cells = ", ".join(
            f"{t:g}s {false_px[d, k]:.0f} ({false_px[d, k] / max(target_px[k], 1):.2f} x the "
            f"target's {target_px[k]:.0f}; {left_px[d, k]:.0f} where one was at t0)"
            for k, t in enumerate(times)
        )
        lines.append(f"{drawn}: {name} pixels where the target has none: {cells}")
    print("\n".join(lines))
    r = {by: recall(result[by]) for by in ("kind", "origin")}
    return {
        "class": name,
        "scenes": len(result["tokens"]),
        "times": times.tolist(),
        "recall": {
            by: {
                name: {
                    f"{t:g}s": dict(zip(DRAWN, r[by][k, g].tolist())) for k, t in enumerate(times)
                }
                for g, name in enumerate(KINDS if by == "kind" else ORIGINS)
            }
            for by in r
        },
        "false_px": {drawn: false_px[d].tolist() for d, drawn in enumerate(DRAWN)},
        "left_px": {drawn: left_px[d].tolist() for d, drawn in enumerate(DRAWN)},
    }


def of_families(result: dict[str, np.ndarray], indexes: list[Path], keep: set[str]) -> dict:
    """The scenes of ``result`` whose family (from the splits' ``index.json``) is in ``keep``."""
    family = {}
    for index in indexes:
        family |= {s["token"]: s["family"] for s in json.loads(index.read_text())["scenes"]}
    missing = [t for t in result["tokens"] if t not in family]
    if missing:
        raise SystemExit(f"--index {indexes}: no family for {len(missing)} scenes ({missing[0]})")
    rows = np.array([family[t] in keep for t in result["tokens"]], bool)
    if not rows.any():
        raise SystemExit(f"--family {sorted(keep)}: none of the {len(rows)} scenes")
    return {k: v[rows] if k in PER_SCENE else v for k, v in result.items()}


def plot(result: dict[str, np.ndarray], path: Path) -> None:
    """Recall per motion kind and per t0 origin, learned beside analytic, one column per time;
    the error bars are the learned recall's 95 % scene bootstrap."""
    times = result["times"]
    fig = Figure(figsize=(4.2 * len(times), 6.0))
    FigureCanvasAgg(fig)
    for row, (by, names) in enumerate((("kind", KINDS), ("origin", ORIGINS))):
        r = recall(result[by])  # (K, G, M)
        _, low, high = scene_bootstrap(lambda g: recall(g)[..., 0], result[by], 1000)  # (K, G)
        for k, t in enumerate(times):
            ax = fig.add_subplot(2, len(times), row * len(times) + k + 1)
            x = np.arange(len(names))
            err = np.nan_to_num([r[k, :, 0] - low[k], high[k] - r[k, :, 0]])
            ax.bar(x - 0.2, r[k, :, 0], 0.4, yerr=err, capsize=2, label="learned")
            ax.bar(x + 0.2, r[k, :, 1], 0.4, label="analytic")
            ax.set_xticks(x, [n.replace("_", " ") for n in names], rotation=30, fontsize=7)
            ax.set(ylim=(0, 1.05), title=f"{t:g} s, by {'motion' if by == 'kind' else 't0 place'}")
            if k == 0:
                ax.set_ylabel(f"{result['label']} pixel recall")
            if row == 0 and k == 0:
                ax.legend(fontsize=7)
    false_px, _, target_px = false_pixels(result)
    share = ", ".join(
        f"{t:g} s {false_px[0, k] / target_px[k]:.2f} / {false_px[1, k] / target_px[k]:.2f}"
        for k, t in enumerate(times)
    )
    fig.suptitle(
        f"{len(result['tokens'])} scenes; {result['label']} pixels drawn where the target has "
        f"none, x the target's, learned / analytic: {share}",
        fontsize=8,
    )
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    write_bytes_atomic(path, buf.getvalue())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path)
    parser.add_argument("--data", type=Path)
    parser.add_argument("--scenes", type=int, default=0, help="first N scenes (0 = all)")
    parser.add_argument("--pool", type=Path, nargs="+", help="J.npz files of earlier runs")
    parser.add_argument("--family", nargs="+", help="only the scenes of these families")
    parser.add_argument("--index", type=Path, nargs="+", help="index.json of the splits read")
    parser.add_argument("--out", type=Path, help="write the numbers as JSON (and J.npz) here")
    parser.add_argument("--plot", type=Path, help="draw the recalls to this PNG")
    parser.add_argument(
        "--class", dest="label", choices=[c.name.lower() for c in CATEGORIES], default="vehicle"
    )
    add_checkpoint_set_arg(parser)
    args = parser.parse_args()
    if args.pool:
        missing = [str(p) for p in args.pool if not p.is_file()]
        if missing:
            parser.error(f"--pool: no such file {missing}")
        runs = [np.load(p) for p in args.pool]
        for p, r in zip(args.pool, runs):
            absent = {*PER_SCENE, "label", "times"} - set(r.files)
            if absent:
                parser.error(f"--pool {p}: not an agent_recall.py --out file (no {sorted(absent)})")
        if len({(tuple(r["times"]), str(r["label"])) for r in runs}) != 1:
            parser.error(f"--pool: the runs have other future times or classes ({args.pool})")
        result = {k: np.concatenate([r[k] for r in runs]) for k in PER_SCENE}
        result |= {"times": runs[0]["times"], "label": runs[0]["label"]}
    elif args.checkpoint and args.data:
        torch.set_num_threads(1)
        agent = load_agent(args.checkpoint, overrides=tuple(args.set))
        scenes = [s for _, s, _, _ in iter_scenes(args.data)]
        with torch.no_grad():
            label = BevClass[args.label.upper()]
            result = measure(agent, scenes[: args.scenes] if args.scenes else scenes, label)
    else:
        parser.error("give --checkpoint and --data, or --pool")
    if args.family:
        indexes = args.index or ([args.data / "index.json"] if args.data else [])
        result = of_families(result, indexes, set(args.family))
    summary = report(result)
    if args.plot:
        plot(result, args.plot)
    if args.out:
        write_json_atomic(args.out, {**summary, "checkpoint": str(args.checkpoint)})
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **result)
        write_bytes_atomic(args.out.with_suffix(".npz"), buffer.getvalue())


if __name__ == "__main__":
    main()
