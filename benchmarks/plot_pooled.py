"""Forest plot of pooled paired differences: one row per metric and scene family, one colour per
comparison (the ``--json`` files of ``benchmarks/pooled_comparison.py``).

Each marker is the mean per-scene difference ``a - b`` in points, its bar the 95 % interval; the
vertical line is no difference. Rows follow the first file's order: PDMS and its sub-scores, then
the families sorted by name.

    python benchmarks/pooled_comparison.py ... --json wote_vs_mf.json
    python benchmarks/pooled_comparison.py ... --json analytic_vs_mf.json
    python benchmarks/plot_pooled.py wote_vs_mf.json analytic_vs_mf.json --out pooled.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def rows(result: dict) -> list[tuple[str, dict]]:
    """(label, difference) per metric, then per family, of one ``--json`` file."""
    metrics = [(m.upper(), d) for m, d in result["metrics"].items()]
    return metrics + list(result["families"].items())


def plot_pooled(results: list[dict], path: Path, title: str = "") -> None:
    """Horizontal interval plot of several comparisons' differences, in points (x 100)."""
    labels = [label for label, _ in rows(results[0])]
    fig, ax = plt.subplots(figsize=(7.5, 0.32 * len(labels) + 0.3 * len(results) + 1.2))
    offsets = [0.25 * (i - (len(results) - 1) / 2) for i in range(len(results))]
    for result, offset in zip(results, offsets, strict=True):
        by_label = dict(rows(result))
        ys, means, lows, highs = [], [], [], []
        for y, label in enumerate(labels):
            if label in by_label:
                d = by_label[label]
                ys.append(y + offset)
                means.append(100 * d["mean"])
                lows.append(100 * (d["mean"] - d["low"]))
                highs.append(100 * (d["high"] - d["mean"]))
        first = next(iter(result["metrics"].values()))
        ax.errorbar(
            means,
            ys,
            xerr=[lows, highs],
            fmt="o",
            ms=4,
            capsize=2,
            label=f"{first['a']} - {first['b']}",
        )
    ax.axvline(0.0, color="0.4", lw=0.8)
    ax.set_yticks(range(len(labels)), labels)
    ax.invert_yaxis()
    ax.set_xlabel("paired difference, points (95 % BCa interval)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.6 / len(labels) - 0.04))
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", type=Path, help="--json files")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--title", default="")
    args = parser.parse_args()
    plot_pooled([json.loads(p.read_text()) for p in args.results], args.out, args.title)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
