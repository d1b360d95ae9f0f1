"""Per-class IoU of a checkpoint's decoded *current* BEV (t0) against the t0 target (issue 13).

The world model can only draw in the future what the BEV decoder can draw at all: this is the
ceiling of :mod:`wote.experiments.imagination`'s future IoU. Works for every agent with a BEV
decoder (WoTE, model-free, WoTE-analytic, TransFuser); prints the IoU of vehicle, pedestrian, ego
and road (pixels pooled over the scenes), the predicted and target class shares, and each class's
mean predicted probability on its own target pixels (near 0: the decoder has given the class up;
near 0.5: it is unsure where the class is).

    python benchmarks/current_bev_iou.py --checkpoint runs/benchmark/train/model_free/best.ckpt \\
        --data runs/benchmark/data/val --scenes 96

The map drawn is :func:`wote.model.losses.decode_bev` of the logits (``loss.bev_decode_tau``;
``--set loss.bev_decode_tau=0.5`` reads a checkpoint with another decision).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from wote.cli.common import add_checkpoint_set_arg
from wote.core.observation import observe
from wote.data.dataset import iter_scenes
from wote.evaluation.learned import load_agent
from wote.experiments.imagination import IoUCounter
from wote.features.bev import BevClass, bev_semantic_map
from wote.model.losses import decode_bev


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--scenes", type=int, default=0, help="first N scenes (0 = all)")
    parser.add_argument("--out", type=Path, help="write the numbers as JSON here")
    add_checkpoint_set_arg(parser)
    args = parser.parse_args()
    torch.set_num_threads(1)
    agent = load_agent(args.checkpoint, overrides=tuple(args.set))
    bev = agent.config.data.targets.bev
    scenes = [s for _, s, _, _ in iter_scenes(args.data)]
    scenes = scenes[: args.scenes] if args.scenes else scenes
    counter, n = IoUCounter([0.0]), len(BevClass)
    shares = np.zeros((2, n))
    prob_on_target = np.zeros(n)  # sum over target pixels of the class's predicted probability
    with torch.no_grad():
        for scene in scenes:
            logits = agent.run([observe(scene)], None, return_bev=True).bev_logits
            pred = decode_bev(logits[0], agent.config.loss).cpu().numpy()
            target = bev_semantic_map(scene, config=bev)
            prob = torch.softmax(logits[0].float(), dim=0).cpu().numpy()  # (L, H, W)
            onehot = np.eye(n, dtype=bool)[target].transpose(2, 0, 1)  # (L, H, W)
            prob_on_target += (prob * onehot).sum(axis=(1, 2))
            counter.add(pred[None, None], target[None, None])
            shares += [np.bincount(m.ravel(), minlength=n)[:n] for m in (pred, target)]
    iou = {c: v["0s"] for c, v in counter.result().items()}
    target_pixels = shares[1].copy()
    shares /= shares.sum(axis=1, keepdims=True)
    names = [c.name.lower() for c in BevClass]
    mean_prob = {
        k: round(float(p / t), 4) for k, p, t in zip(names, prob_on_target, target_pixels) if t
    }
    result = {
        "checkpoint": str(args.checkpoint),
        "scenes": len(scenes),
        "iou": iou,
        "predicted_share": dict(zip(names, shares[0].round(4).tolist())),
        "target_share": dict(zip(names, shares[1].round(4).tolist())),
        "probability_on_target": mean_prob,
    }
    print(f"{args.checkpoint} ({len(scenes)} scenes): current-BEV IoU")
    print("  " + "  ".join(f"{c} {v:.3f}" if v is not None else f"{c} -" for c, v in iou.items()))
    print(
        "  predicted share "
        + " ".join(f"{k} {v:.3f}" for k, v in result["predicted_share"].items())
    )
    print(
        "  target share    " + " ".join(f"{k} {v:.3f}" for k, v in result["target_share"].items())
    )
    print("  probability on target " + " ".join(f"{k} {v:.3f}" for k, v in mean_prob.items()))
    if args.out:
        args.out.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
