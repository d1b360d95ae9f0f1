"""Paired PDMS difference of two agents pooled over several evaluations (data or training seeds).

Each pair is ``A_DIR:B_DIR``, two evaluation folders (``DIR/eval/<agent>`` of ``wote benchmark``
or ``wote eval --out``) scored on the same test scenes; the scene pairs of all of them are pooled
and one BCa bootstrap interval of the mean difference is printed (:mod:`wote.evaluation.compare`).
``--subscores`` adds the same for NC, DAC, EP, TTC and comfort; ``--index`` (the test splits'
``index.json`` files) adds one line per scene family; ``--json`` writes every line's numbers
(``{"metrics": {metric: difference}, "families": {family: difference}}``, for
``benchmarks/plot_pooled.py``).

    python benchmarks/pooled_comparison.py --names wote model_free \\
        runs/benchmark/eval/wote:runs/benchmark/eval/model_free \\
        runs/benchmark_seed1/eval/wote:runs/benchmark_seed1/eval/model_free
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from wote.core.io import write_json_atomic
from wote.evaluation.compare import PairedDifference, pooled_difference, read_scene_scores

SUBSCORES = ("nc", "dac", "ep", "ttc", "comfort")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pairs", nargs="+", metavar="A_DIR:B_DIR")
    parser.add_argument("--names", nargs=2, default=("a", "b"), metavar=("A", "B"))
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    parser.add_argument("--subscores", action="store_true", help="also NC, DAC, EP, TTC, C")
    parser.add_argument("--index", nargs="*", type=Path, default=[], help="index.json files")
    parser.add_argument("--json", type=Path, help="write the differences here")
    args = parser.parse_args()
    dirs = []
    for pair in args.pairs:
        a, sep, b = pair.partition(":")
        if not sep:
            parser.error(f"{pair!r}: expected A_DIR:B_DIR")
        dirs.append((Path(a), Path(b)))

    def pooled(metric: str, keep=lambda token: True) -> PairedDifference:
        runs = [
            tuple({t: v for t, v in run.items() if keep(t)} for run in pair)
            for pair in scores[metric]
        ]
        names = (f"{args.names[0]} ({len(runs)} runs)", args.names[1])
        return pooled_difference(runs, names, metric=metric, seed=args.seed)

    metrics = ("pdms", *(SUBSCORES if args.subscores else ()))
    scores = {  # every scores.csv read once per metric
        m: [tuple(read_scene_scores(d / "scores.csv", m) for d in pair) for pair in dirs]
        for m in metrics
    }
    result: dict[str, dict[str, PairedDifference]] = {"metrics": {}, "families": {}}
    for metric in metrics:
        result["metrics"][metric] = pooled(metric)
        print(result["metrics"][metric].describe())
    family = {
        s["token"]: s["family"] for p in args.index for s in json.loads(p.read_text())["scenes"]
    }
    for name in sorted(set(family.values())):
        result["families"][name] = pooled("pdms", lambda t, n=name: family.get(t) == n)
        print(f"family {name}: {result['families'][name].describe()}")
    if args.json:
        out = {k: {n: d.as_dict() for n, d in v.items()} for k, v in result.items()}
        write_json_atomic(args.json, out)


if __name__ == "__main__":
    main()
