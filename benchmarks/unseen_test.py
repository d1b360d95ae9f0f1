"""Evaluate checkpoints on a test split of a data seed that nothing was chosen on (issue 13).

Builds (or reuses) ``OUT/seed<S>``: the test split of data seed ``S`` generated exactly as
``wote benchmark --seed S`` would (same preset, world and scene count) and its PDM-Closed
references, then evaluates each ``NAME=AGENT:CHECKPOINT`` on it with the benchmark's evaluation
config, into ``OUT/seed<S>/eval/NAME`` (skipped when its ``summary.json`` exists). With
``--iou``, WoTE checkpoints also get ``world_model.json`` there
(:mod:`wote.experiments.imagination`, the same loaded agent, ``--set`` included).
``--split val`` evaluates the validation split instead (the split choices are made on), into
``eval/val/NAME``; ``--root DIR`` uses an existing benchmark folder in place of ``OUT/seed<S>``
(e.g. the choices, on the val split of the folder the checkpoints were trained from).
``--set KEY=VALUE`` overrides the learned agents' configs at test time (e.g. the paper's Table 4:
``--set "model.reward.weights=[0, 0.5, 0.5, 1.0]"`` scores with the simulation rewards only).
Pool the results with ``benchmarks/pooled_comparison.py``.

Unlike ``wote powered``, which trains every arm on each test data seed's own train split, the
checkpoints here come from anywhere (e.g. one benchmark folder's train split): a cheaper design that
still keeps the test scenes unseen by every choice.

    python benchmarks/unseen_test.py --out runs/unseen --seed 101 \\
        --benchmark runs/benchmark/benchmark_config.yaml \\
        wote=wote:runs/benchmark/train/wote/best.ckpt \\
        model_free=model_free:runs/benchmark/train/model_free/best.ckpt
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from wote.core.config import load_config, to_dict
from wote.core.io import write_json_atomic
from wote.evaluation.learned import load_agent
from wote.evaluation.loop import evaluate_planner
from wote.experiments.benchmark import Benchmark, BenchmarkConfig
from wote.experiments.imagination import world_model_table


def unseen_bench(config_path: Path | None, seed: int, root: Path, split: str = "test") -> Benchmark:
    """The benchmark of data seed ``seed`` in ``root`` with its ``split`` and that split's
    PDM-Closed references built (the benchmark's own stages: kept when they match)."""
    overrides = [f"seed={seed}", "progress=false"]
    config = (
        load_config(BenchmarkConfig, config_path, overrides)
        if config_path
        else BenchmarkConfig(seed=seed, progress=False)
    )
    bench = Benchmark(config, root, eval_split=split)
    bench.ensure_split(split)
    bench.references()
    return bench


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", metavar="NAME=AGENT:CHECKPOINT")
    parser.add_argument("--out", type=Path, help="holds seed<S>/ (unless --root is given)")
    parser.add_argument("--seed", type=int, required=True, help="the unseen data seed")
    parser.add_argument(
        "--benchmark", type=Path, help="a benchmark_config.yaml (default: defaults)"
    )
    parser.add_argument("--split", choices=("test", "val"), default="test")
    parser.add_argument("--root", type=Path, help="benchmark folder (default: OUT/seed<S>)")
    parser.add_argument("--iou", action="store_true", help="world_model.json for WoTE runs")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if not (args.root or args.out):
        parser.error("give --out or --root")
    root = args.root or args.out / f"seed{args.seed}"
    bench = unseen_bench(args.benchmark, args.seed, root, args.split)
    scenes = bench.test_scenes()
    for run in args.runs:
        name, _, rest = run.partition("=")
        agent, sep, ckpt = rest.partition(":")
        if not (name and sep and ckpt):
            parser.error(f"{run!r}: expected NAME=AGENT:CHECKPOINT")
        out = bench.layout.eval(bench.eval_name(name))
        evaluated = (out / "summary.json").exists()
        imagined = not (args.iou and agent == "wote") or (out / "world_model.json").exists()
        model = None  # loaded once, for the evaluation and the IoU table alike
        if not (evaluated and imagined):
            model = load_agent(ckpt, expected_agent=agent, overrides=tuple(args.overrides))
        if not evaluated:
            table = evaluate_planner(
                [(s.token, s) for s in scenes],
                model,
                bench.config.evaluation,
                bench.references(),
                allow_missing=True,
                progress=False,
                desc=name,
            )
            meta = {
                "config": to_dict(bench.config.evaluation),
                "data_seed": args.seed,
                "split": args.split,
                "overrides": args.overrides,
            }
            table.write(out, {"agent": agent, "checkpoint": ckpt, **meta})
        pdms = json.loads((out / "summary.json").read_text())["pdms"]
        where = f"{len(scenes)} {args.split} scenes of data seed {args.seed}"
        print(f"{name}: PDMS {100 * pdms:.1f} on {where}")
        if not imagined:
            write_json_atomic(out / "world_model.json", world_model_table({"wote": model}, scenes))


if __name__ == "__main__":
    main()
