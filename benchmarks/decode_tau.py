"""The decision that draws the imagined BEV, swept: per-class IoU of a WoTE checkpoint's decoded
futures against the simulated ones for several ``loss.bev_decode_tau`` at once (issue 13,
item 3), with each one's paired difference to the plain argmax (tau = 0).

A class weight w_c on the BEV loss moves a pixel's optimum from p_c to about w_c p_c / sum, so the
plain argmax paints a rare, up-weighted class wherever it is a fair possibility;
:func:`wote.model.losses.decode_bev` subtracts tau x log(w_c) first (tau = 1 undoes the weights).
The model runs once a scene and every tau reads the same logits, so the differences are paired by
construction. Proposals: the selected one and 4 random anchors a scene, as in ``world_model.json``
(:func:`wote.experiments.imagination.world_model_iou`); the analytic raster of the same proposals
is the bar, and each tau's difference to it (selected proposal) is printed too. The interval of a
difference is a percentile bootstrap over scenes (the IoU pools pixels, so a resample sums the
scenes' intersections and unions). ``--out J.json`` also writes ``J.npz``: the per-scene counts
(``learned (tau, scene, set, 2, class, time)``, ``analytic (scene, set, 2, class, time)``;
intersection, union; ``taus``, ``times``, ``tokens``), and ``--pool J1.npz J2.npz ...``
prints and writes (``--out``) the same table and differences over the scenes of those runs
together. ``--versus B1.npz B2.npz ...`` (with ``--pool``) adds each tau's paired difference to
another checkpoint's runs on the same scenes (e.g. a fine-tune against the run it started from),
and ``--with C1.npz C2.npz ...`` adds another training seed's runs on the same scenes to
``--pool``'s, scene by scene (each scene's pixels of both seeds pooled; the bootstrap resamples
scenes, so a scene's two seeds stay together).
``--class-tau pedestrian=0`` draws that class with its own tau in every row (a per-class
``loss.bev_decode_tau``), e.g. a rare class by its weighted argmax while the sweep runs over the
others. On a generated split (its ``index.json`` names each scene's family) the vehicles' IoU
is also printed per family.

    python benchmarks/decode_tau.py --checkpoint OUT/best.ckpt --data runs/benchmark/data/val \\
        --tau 0 0.25 0.5 0.75 1 --out tau.json --plot tau.png [--set KEY=VALUE ...]
    python benchmarks/decode_tau.py --pool seed101/tau.npz seed102/tau.npz
    python benchmarks/decode_tau.py --pool new101.npz new102.npz --versus old101.npz old102.npz
    python benchmarks/decode_tau.py --pool s0_101.npz s0_102.npz --with s1_101.npz s1_102.npz
"""

from __future__ import annotations

import argparse
import io
import json
from dataclasses import replace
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
from wote.experiments.imagination import (
    CLASSES,
    analytic_futures,
    iou_counts,
    probability_on_target,
    proposals_and_logits,
    simulated_futures,
)
from wote.features.bev import BevClass
from wote.model.fine_bev import zero_flow
from wote.model.losses import decode_bev
from wote.training.config import future_times

SETS = ("selected", "random_anchors")


def pooled_iou(c: np.ndarray) -> np.ndarray:
    """Per-scene counts ``(..., N, 2, C, K)`` -> pooled IoU ``(..., C, K)`` (NaN: class absent)."""
    inter, union = c[..., 0, :, :].sum(-3), c[..., 1, :, :].sum(-3)
    return np.where(union > 0, inter / np.maximum(union, 1), np.nan)


def paired_interval(
    a: np.ndarray, b: np.ndarray, resamples: int = 10_000, seed: int = 0, level: float = 0.95
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-scene counts ``(N, 2, C, K)`` of two decisions -> pooled IoU difference a - b
    ``(C, K)`` and its percentile bootstrap interval over scenes (low, high)."""

    def difference(pair: np.ndarray) -> np.ndarray:  # (N, 2 decisions, 2, C, K)
        return pooled_iou(pair[:, 0]) - pooled_iou(pair[:, 1])

    return scene_bootstrap(difference, np.stack([a, b], axis=1), resamples, seed, level)


def family_lines(
    learned: np.ndarray,
    taus: list[float],
    families: list[str],
    times,
    bar: np.ndarray | None = None,
    cls: str = "vehicle",
) -> list[str]:
    """Per-scene counts ``(tau, N, set, 2, C, K)`` and each scene's family -> a markdown table of
    the selected proposal's pooled ``cls`` IoU per family (rows) and tau (columns), with the
    analytic raster's (``bar`` ``(N, set, 2, C, K)``) in the last columns when given."""
    c = list(CLASSES).index(cls)
    head = [f"tau {t:g} {k:g}s" for t in taus for k in times]
    head += [f"analytic {k:g}s" for k in times] if bar is not None else []
    lines = [f"| {cls}, family (scenes) | " + " | ".join(head) + " |", "|---|" + "---|" * len(head)]
    for fam in sorted(set(families)):
        rows = np.array([f == fam for f in families])
        iou = list(pooled_iou(learned[:, rows, 0])[:, c].ravel())  # (tau x K)
        iou += list(pooled_iou(bar[rows, 0])[c]) if bar is not None else []
        lines.append(f"| {fam} ({rows.sum()}) | " + " | ".join(map(cell, iou)) + " |")
    return lines


def scene_families(index: Path, tokens: list[str]) -> list[str] | None:
    """Each token's family from a generated split's ``index.json`` (None: the split names none)."""
    family = {s["token"]: s["family"] for s in json.loads(index.read_text()).get("scenes", [])}
    return [family.get(t, "?") for t in tokens] if family else None


def cell(v: float) -> str:
    return "-" if np.isnan(v) else f"{v:.2f}"


def plot(taus: list[float], iou: np.ndarray, bar: np.ndarray, times, path: Path) -> None:
    """IoU of the selected proposals against tau, one panel per class, 2 s and 4 s."""
    names = [n for n in CLASSES if n != "pedestrian" or np.isfinite(iou[:, 0, 1]).any()]
    fig = Figure(figsize=(3.2 * len(names), 3.0))
    FigureCanvasAgg(fig)
    for j, name in enumerate(names):
        ax, c = fig.add_subplot(1, len(names), j + 1), list(CLASSES).index(name)
        for k, t in enumerate(times):
            line = ax.plot(taus, iou[:, 0, c, k], "o-", label=f"learned {t:g} s")[0]
            ax.axhline(bar[0, c, k], ls="--", color=line.get_color(), label=f"analytic {t:g} s")
        ax.set(title=name, xlabel="bev_decode_tau", ylim=(0, 1.02))
        if j == 0:
            ax.set_ylabel("IoU, selected proposal")
            ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    write_bytes_atomic(path, buf.getvalue())


def decisions(loss, taus: list[float], fixed: dict[int, float]) -> list:
    """One loss config per tau, drawing every class with that tau except the classes of
    ``fixed`` (:class:`BevClass` index -> their own tau)."""
    if not fixed:
        return [replace(loss, bev_decode_tau=t) for t in taus]
    n = len(loss.bev_class_weights)
    return [replace(loss, bev_decode_tau=tuple(fixed.get(c, t) for c in range(n))) for t in taus]


def measure(
    agent, scenes: list, taus: list[float], seed: int = 0, fixed: dict[int, float] | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-scene counts ``(tau, N, set, 2, C, K)`` of the learned futures drawn with each tau
    (the classes of ``fixed`` with their own), ``(N, set, 2, C, K)`` of the analytic raster of
    the same proposals, and ``(N, 2, C, K)`` the selected proposal's
    :func:`~wote.experiments.imagination.probability_on_target`."""
    drawings = decisions(agent.config.loss, taus, fixed or {})
    times, n_anchors = future_times(agent.config), agent.module.model.anchors.shape[0]
    learned = np.zeros((len(taus), len(scenes), len(SETS), 2, len(CLASSES), len(times)))
    bar = np.zeros((len(scenes), len(SETS), 2, len(CLASSES), len(times)))
    prob = np.zeros((len(scenes), 2, len(CLASSES), len(times)))  # selected proposal
    for i, scene in enumerate(tqdm(scenes, desc="scenes", unit="scene")):
        draw = np.random.default_rng([seed, i]).choice(n_anchors, 4, replace=False)
        evaluated, logits, _, _ = proposals_and_logits(agent, scene, draw)
        target = simulated_futures(scene, evaluated, agent)
        analytic = analytic_futures(scene, evaluated, agent)
        prob[i] = probability_on_target(logits[:1], target[:1])
        for s, part in enumerate((slice(0, 1), slice(1, None))):
            bar[i, s] = iou_counts(analytic[part], target[part])
            for j, decision in enumerate(drawings):
                drawn = decode_bev(logits[part], decision).cpu().numpy()
                learned[j, i, s] = iou_counts(drawn, target[part])
    return learned, bar, prob


def interval(mean: np.ndarray, low: np.ndarray, high: np.ndarray) -> dict:
    return {"mean": mean.tolist(), "low": low.tolist(), "high": high.tolist()}


def difference_cells(mean, low, high, times, digits: int) -> str:
    """The vehicles' and the ego's differences ``(C, K)`` with their intervals, one line."""
    f = f"+.{digits}f"
    return "; ".join(
        f"{c} {t:g}s {mean[a, b]:{f}} [{low[a, b]:{f}}, {high[a, b]:{f}}]"
        for a, c in enumerate(CLASSES)
        for b, t in enumerate(times)
        if c in ("vehicle", "ego")
    )


def summarise(
    learned: np.ndarray, bar: np.ndarray, taus: list[float], times
) -> tuple[dict, list[str]]:
    """The pooled IoU per tau, each tau's paired difference to the argmax and to the analytic
    raster -> (the JSON's content, the printed lines)."""
    iou = pooled_iou(learned.transpose(0, 2, 1, 3, 4, 5))  # (tau, set, C, K)
    bar_iou = pooled_iou(bar.transpose(1, 0, 2, 3, 4))  # (set, C, K)
    cols = [f"{c} {t:g}s" for c in CLASSES for t in times]
    lines = ["| decision | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    lines += [
        f"| tau {t:g} | " + " | ".join(map(cell, iou[j, 0].ravel())) + " |"
        for j, t in enumerate(taus)
    ]
    lines.append("| analytic | " + " | ".join(map(cell, bar_iou[0].ravel())) + " |")
    result: dict = {"taus": taus, "scenes": learned.shape[1]}
    result["analytic"] = {s: bar_iou[k].tolist() for k, s in enumerate(SETS)}
    result["iou"], result["difference_to_argmax"], result["difference_to_analytic"] = {}, {}, {}
    v = list(CLASSES).index("vehicle")
    for j, tau in enumerate(taus):
        key = f"{tau:g}"
        result["iou"][key] = {s: iou[j, k].tolist() for k, s in enumerate(SETS)}
        mean, low, high = paired_interval(learned[j, :, 0], bar[:, 0])
        result["difference_to_analytic"][key] = interval(mean, low, high)
        cells = [
            f"{t:g}s {mean[v, b]:+.3f} [{low[v, b]:+.3f}, {high[v, b]:+.3f}]"
            for b, t in enumerate(times)
        ]
        lines.append(f"tau {tau:g} - analytic, vehicle, selected: " + "; ".join(cells))
        if not tau:
            continue
        diffs = {
            s: interval(*paired_interval(learned[j, :, k], learned[0, :, k]))
            for k, s in enumerate(SETS)
        }
        result["difference_to_argmax"][key] = diffs
        mean, low, high = (np.array(diffs["selected"][f]) for f in ("mean", "low", "high"))
        cells = difference_cells(mean, low, high, times, digits=2)
        lines.append(f"tau {tau:g} - argmax, selected (95% scene bootstrap): {cells}")
    result["layout"] = "iou[tau][set]: (class, time) over classes " + ", ".join(CLASSES)
    return result, lines


def read_counts(paths: list[Path]) -> tuple[np.ndarray, np.ndarray, list[float], tuple]:
    """``--pool``: the per-scene counts of several ``--out`` runs (the same taus), scenes of
    all runs together."""
    runs = [np.load(p) for p in paths]
    for p, z in zip(paths, runs):
        missing = {"learned", "analytic", "taus", "times"} - set(z.files)
        if missing:
            raise SystemExit(f"{p}: field(s) {sorted(missing)} missing (not a decode_tau.py --out)")
        if z["taus"].tolist() != runs[0]["taus"].tolist():
            raise SystemExit(f"{p}: taus {z['taus'].tolist()} differ from {paths[0]}'s")
    learned = np.concatenate([z["learned"] for z in runs], axis=1)
    bar = np.concatenate([z["analytic"] for z in runs], axis=0)
    return learned, bar, runs[0]["taus"].tolist(), tuple(runs[0]["times"].tolist())


def versus(
    learned: np.ndarray, base: np.ndarray, taus: list[float], times
) -> tuple[dict, list[str]]:
    """Per-scene counts ``(tau, N, set, 2, C, K)`` of two checkpoints on the same N scenes ->
    each tau's paired difference (selected proposal), first - base: (JSON, printed lines)."""
    result, lines = {}, []
    for j, tau in enumerate(taus):
        mean, low, high = paired_interval(learned[j, :, 0], base[j, :, 0])
        result[f"{tau:g}"] = interval(mean, low, high)
        cells = difference_cells(mean, low, high, times, digits=3)
        lines.append(f"tau {tau:g} - versus, selected (95% scene bootstrap): {cells}")
    return result, lines


def read_same_scenes(
    pool: list[Path], others: list[Path], learned: np.ndarray, taus, flag: str
) -> tuple[np.ndarray, np.ndarray]:
    """``--versus`` / ``--with``: the per-scene counts (learned, analytic) of other runs, one per
    ``--pool`` run, checked to be of the same scenes (the same count and taus; the same tokens
    where both files hold them)."""
    other, bar, other_taus, _ = read_counts(others)
    if len(others) != len(pool) or other_taus != taus or other.shape[1:] != learned.shape[1:]:
        raise SystemExit(
            f"{flag} {[str(p) for p in others]}: runs {len(others)}, taus {other_taus}, scenes "
            f"{other.shape[1]} differ from --pool's {len(pool)}, {taus}, {learned.shape[1]}"
        )
    for p, q in zip(pool, others):
        a, b = tokens_of(p), tokens_of(q)
        if a is not None and b is not None and a != b:
            raise SystemExit(f"{q}: field 'tokens': other scenes than {p}'s")
    return other, bar


def tokens_of(run: Path) -> list[str] | None:
    """The scene tokens of a J.npz, in its scenes' order (None: written before it held them)."""
    z = np.load(run)
    return z["tokens"].tolist() if "tokens" in z.files else None


def pooled_families(args: argparse.Namespace) -> list[str]:
    """``--index``: the family of each pooled scene, from one ``index.json`` per ``--pool`` run
    (whose J.npz must hold the tokens)."""
    if len(args.index) != len(args.pool):
        raise SystemExit(f"--index: {len(args.index)} files for {len(args.pool)} --pool runs")
    names = []
    for run, index in zip(args.pool, args.index):
        tokens = tokens_of(run)
        if tokens is None:
            raise SystemExit(f"{run}: field 'tokens' missing: its scenes' families are unknown")
        families = scene_families(index, tokens)
        if families is None:
            raise SystemExit(f"{index}: field 'scenes' names no families")
        names += families
    return names


def class_taus(items: list[str], parser: argparse.ArgumentParser) -> dict[int, float]:
    """``--class-tau pedestrian=0`` -> {BevClass.PEDESTRIAN: 0.0}."""
    out = {}
    for item in items:
        name, _, value = item.partition("=")
        if name.upper() not in BevClass.__members__ or not value:
            parser.error(
                f"--class-tau {item!r}: expected CLASS=TAU, CLASS one of "
                f"{[c.name.lower() for c in BevClass]}"
            )
        out[int(BevClass[name.upper()])] = float(value)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path)
    parser.add_argument("--data", type=Path)
    parser.add_argument("--pool", type=Path, nargs="+", help="J.npz files of --out runs to pool")
    parser.add_argument("--versus", type=Path, nargs="+", help="with --pool: a base's J.npz files")
    parser.add_argument(
        "--with",
        dest="together",
        type=Path,
        nargs="+",
        action="append",
        default=[],
        help="with --pool: another training seed's J.npz files on the same scenes, added",
    )
    parser.add_argument(
        "--index", type=Path, nargs="+", help="with --pool: each run's index.json, for families"
    )
    parser.add_argument("--tau", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75, 1.0])
    parser.add_argument("--scenes", type=int, default=0, help="first N scenes (0 = all)")
    parser.add_argument("--zero-flow", action="store_true", help="the flow prior alone")
    add_checkpoint_set_arg(parser)
    parser.add_argument("--out", type=Path, help="write the numbers as JSON here")
    parser.add_argument("--plot", type=Path, help="IoU against tau, as a figure")
    parser.add_argument("--seed", type=int, default=0, help="the random anchors' draw")
    parser.add_argument(
        "--class-tau",
        action="append",
        default=[],
        metavar="CLASS=TAU",
        help="draw this class (a BevClass name, e.g. pedestrian) with its own tau at every --tau",
    )
    args = parser.parse_args()
    if args.pool:
        learned, bar, taus, times = read_counts(args.pool)
        for runs in args.together:  # the same scenes: counts add up scene by scene
            more, more_bar = read_same_scenes(args.pool, runs, learned, taus, "--with")
            learned, bar = learned + more, bar + more_bar
        result, lines = summarise(learned, bar, taus, times)
        seeds = 1 + len(args.together)
        print(f"{learned.shape[1]} scenes pooled from {len(args.pool)} runs x {seeds}")
        print("\n".join(lines))
        if args.index:
            print("\n".join(family_lines(learned, taus, pooled_families(args), times, bar)))
        if args.versus:
            base, _ = read_same_scenes(args.pool, args.versus, learned, taus, "--versus")
            result["difference_to_versus"], lines = versus(learned, base, taus, times)
            result["versus"] = [str(p) for p in args.versus]
            print("\n".join(lines))
        if args.out:
            pooled = [str(p) for p in args.pool + [q for runs in args.together for q in runs]]
            write_json_atomic(args.out, {**result, "pooled": pooled})
        return
    if not (args.checkpoint and args.data):
        parser.error("give --checkpoint and --data (or --pool)")
    torch.set_num_threads(1)
    taus = sorted({0.0, *args.tau})
    fixed = class_taus(args.class_tau, parser)
    agent = load_agent(args.checkpoint, overrides=tuple(args.set))
    if agent.config.agent != "wote":
        parser.error(f"{args.checkpoint}: agent {agent.config.agent!r} decodes no futures")
    if any(taus) and not agent.config.loss.bev_class_weights:
        parser.error(f"{args.checkpoint}: trained without loss.bev_class_weights, tau is moot")
    if args.zero_flow and not zero_flow(agent.module.model):
        parser.error(f"--zero-flow: {args.checkpoint} has no bev_decoder.fine flow head")
    items = [(t, s) for t, s, _, _ in iter_scenes(args.data)]
    items = items[: args.scenes] if args.scenes else items
    tokens, scenes = [t for t, _ in items], [s for _, s in items]
    times = future_times(agent.config)
    learned, bar, prob = measure(agent, scenes, taus, args.seed, fixed)
    result, lines = summarise(learned, bar, taus, times)
    with np.errstate(invalid="ignore", divide="ignore"):
        on_target = prob[:, 0].sum(axis=0) / prob[:, 1].sum(axis=0)  # (C, K)
    result["probability_on_target"] = {
        c: {f"{t:g}s": float(on_target[i, k]) for k, t in enumerate(times)}
        for i, c in enumerate(CLASSES)
    }
    lines.append(
        "mean predicted probability of each class on its own target pixels, selected: "
        + "; ".join(
            f"{c} " + " / ".join(f"{on_target[i, k]:.3f}" for k in range(len(times)))
            for i, c in enumerate(CLASSES)
        )
    )
    result["class_tau"] = {BevClass(c).name.lower(): t for c, t in fixed.items()}
    own = "".join(f", {BevClass(c).name.lower()} at tau {t:g}" for c, t in fixed.items())
    print(f"{len(scenes)} scenes, {args.checkpoint}{own}")
    print("\n".join(lines))
    index = args.data / "index.json"
    names = scene_families(index, tokens) if index.exists() else None
    if names:  # generated splits name each scene's family
        print("\n".join(family_lines(learned, taus, names, times, bar)))
    if args.out:  # and the per-scene counts beside it, for pooling several runs
        write_json_atomic(args.out, {**result, "checkpoint": str(args.checkpoint)})
        buf = io.BytesIO()
        np.savez_compressed(
            buf,
            learned=learned,
            analytic=bar,
            taus=np.array(taus),
            times=np.array(times),
            tokens=np.array(tokens),
        )
        write_bytes_atomic(args.out.with_suffix(".npz"), buf.getvalue())
    if args.plot:
        iou = pooled_iou(learned.transpose(0, 2, 1, 3, 4, 5))
        plot(taus, iou, pooled_iou(bar.transpose(1, 0, 2, 3, 4)), times, args.plot)


if __name__ == "__main__":
    main()
