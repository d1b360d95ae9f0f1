"""Pictures of what WoTE checkpoints imagine, side by side on the same scenes (issue 13, item 3).

For each scene (the first ``--per-family`` scenes of each ``--family``, from the split's
``index.json``) and each checkpoint, draws the scene with the checkpoint's plan and its imagined
vs analytic vs simulated future BEV of the chosen proposal
(:func:`wote.experiments.figures.imagination.plot_imagination`) to ``OUT/<family>_<i>_<name>.png``.

    python benchmarks/imagination_pictures.py --data runs/benchmark/data/val --family lead_brake \\
        --out runs/pictures before=runs/a/best.ckpt after=runs/b/best.ckpt
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from wote.cli.common import add_checkpoint_set_arg
from wote.core.observation import observe
from wote.data.dataset import iter_scenes
from wote.evaluation.learned import load_agent
from wote.experiments.figures.imagination import plot_imagination


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="NAME=PATH of WoTE checkpoints")
    parser.add_argument("--data", type=Path, required=True, help="a split with index.json")
    parser.add_argument("--family", nargs="+", required=True, help="scene families to draw")
    parser.add_argument("--per-family", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True)
    add_checkpoint_set_arg(parser)
    args = parser.parse_args()
    torch.set_num_threads(1)
    pairs = [c.split("=", 1) for c in args.checkpoints]
    if any(len(p) != 2 for p in pairs):
        parser.error("checkpoints: expected NAME=PATH")
    agents = {name: load_agent(Path(path), overrides=tuple(args.set)) for name, path in pairs}
    index = json.loads((args.data / "index.json").read_text())["scenes"]
    families = {s["token"]: s["family"] for s in index}
    unknown = set(args.family) - set(families.values())
    if unknown:
        parser.error(f"--family {sorted(unknown)} not in {args.data / 'index.json'}")
    args.out.mkdir(parents=True, exist_ok=True)
    drawn = {f: 0 for f in args.family}
    for token, scene, _, _ in iter_scenes(args.data):
        fam = families.get(token)
        if fam not in drawn or drawn[fam] >= args.per_family:
            continue
        for name, agent in agents.items():
            path = args.out / f"{fam}_{drawn[fam]}_{name}.png"
            plot_imagination(scene, agent, {name: agent.plan(observe(scene))}, path)
            print(f"{path} ({token})", flush=True)
        drawn[fam] += 1
        if all(n >= args.per_family for n in drawn.values()):
            break


if __name__ == "__main__":
    main()
