"""Per-class IoU of a WoTE checkpoint's imagined future BEV against the simulated one, with the
analytic world model's raster of the same proposals as the bar (issue 13, item 1;
:mod:`wote.experiments.imagination`, what ``wote benchmark`` writes to ``world_model.json``).

    python benchmarks/world_model_iou.py --checkpoint runs/benchmark/train/wote/best.ckpt \\
        --data runs/benchmark/data/test --scenes 48 --out world_model.json

``--zero-flow`` (a decoder with ``bev_decoder.fine.flow``) zeroes the flow head first: the same
checkpoint with the current scene left in place under every future, so the difference to the
plain run is what the imagined motion adds. ``--flow-stats`` also prints how far the flow head
moves the scene (mean and 95th percentile over pixels, metres) over the futures it decoded.
With ``fine.flow_prior`` the head's flow is the learned correction on top of the constant-velocity
prior, and ``--zero-flow`` leaves the prior alone (constant velocity through the same decoder).
With a flow, the end-point error of the flow on the vehicles' pixels against the logged motion
(``wote.labels.future_flow``) is printed beside that of a zero flow (``flow`` in the JSON).
``--read-moved-classes`` (``fine.move_classes``) scores, instead of the head's output, the moved
current map the head is given, read as ``fine.residual`` adds it (a landed object hides the road
under it, no ego class; the largest class per pixel): what the head would draw by copying it.
``--set KEY=VALUE`` overrides the checkpoint's config at test time (fields that change no
weights), e.g. ``model.bev_decoder.fine.margin_px=[64,64,0,0]``: the fine map of a model trained
on the target's extent, read 32 m wider in front and behind (0.5 m pixels), or
``loss.bev_decode_tau=0.5``: the maps drawn with the class weights' shift of the decision half
undone (:func:`wote.model.losses.decode_bev`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from wote.cli.common import add_checkpoint_set_arg
from wote.data.dataset import iter_scenes
from wote.evaluation.learned import load_agent
from wote.experiments.figures.imagination import iou_table_lines
from wote.experiments.imagination import world_model_table
from wote.model.bev_decoder import BEVSemanticDecoder
from wote.model.bev_motion import moved_log_prior
from wote.model.fine_bev import FineHead, zero_flow


def record_flow(model: torch.nn.Module) -> list[torch.Tensor]:
    """Hook every fine-path flow head: each decoded future appends its flow in metres
    (M, 2, H, W) to the returned list."""
    out: list[torch.Tensor] = []
    for head in model.modules():
        if isinstance(head, FineHead) and head.flow is not None:

            def hook(module, inputs, flow, head=head):
                (x0, x1, y0, y1), m = head.target_m, head.cfg.margin_px
                h, w = flow.shape[-2:]  # the fine map's grid: the target's and its margins
                px_x, px_y = (x1 - x0) / (h - m[0] - m[1]), (y1 - y0) / (w - m[2] - m[3])
                scale = torch.tensor([px_y * w / 2, px_x * h / 2])[None, :, None, None]
                out.append(flow.detach().cpu() * scale)

            head.flow.register_forward_hook(hook)
    return out


def read_moved_classes(model: torch.nn.Module) -> int:
    """Make every decoder with ``fine.move_classes`` draw its futures as the moved current map
    itself, not as its head reads it: the head's bar from its own t0 map. The moved map is read
    as ``fine.residual`` reads it (:func:`moved_log_prior`: a landed object hides the road under
    it, no ego). Returns how many decoders."""
    n = 0
    for decoder in model.modules():
        if not isinstance(decoder, BEVSemanticDecoder) or not decoder.cfg.fine.move_classes:
            continue
        fine, residual = decoder.fine, decoder.cfg.fine.residual

        def hook(module, inputs, logits, fine=fine, residual=residual):
            extra = inputs[0][:, -fine.cfg.head_channels(fine.num_classes) :]
            moved = fine.moved_classes(extra)
            if not moved.any():  # the current map (its moved classes are zeros): as drawn
                return logits
            # a residual decoder adds its (positively weighted) prior to this itself
            return torch.zeros_like(logits) if residual else moved_log_prior(moved)

        decoder.head.register_forward_hook(hook)
        n += 1
    return n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--data", type=Path, required=True, help="a test split")
    parser.add_argument("--scenes", type=int, default=0, help="first N scenes (0 = all)")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--zero-flow", action="store_true", help="zero the flow head (see above)")
    parser.add_argument("--flow-stats", action="store_true", help="print the flow's size (above)")
    parser.add_argument(
        "--read-moved-classes",
        action="store_true",
        help="score the moved current map itself instead of the head (fine.move_classes)",
    )
    add_checkpoint_set_arg(parser)
    args = parser.parse_args()
    torch.set_num_threads(1)
    scenes = [s for _, s, _, _ in iter_scenes(args.data)]
    scenes = scenes[: args.scenes] if args.scenes else scenes
    agent = load_agent(args.checkpoint, overrides=tuple(args.set))
    if args.zero_flow and not zero_flow(agent.module.model):
        parser.error(f"--zero-flow: {args.checkpoint} has no bev_decoder.fine flow head")
    if args.read_moved_classes and not read_moved_classes(agent.module.model):
        parser.error(f"--read-moved-classes: {args.checkpoint} has no fine.move_classes")
    flows = record_flow(agent.module.model) if args.flow_stats else []
    table = world_model_table({agent.config.agent: agent}, scenes)
    print("\n".join(iou_table_lines(table)))
    for name, metrics in table.get("flow", {}).items():  # the flow against the logged motion
        for metric, by_time in metrics.items():
            cells = ", ".join(f"{t} {'-' if v is None else f'{v:.2f}'}" for t, v in by_time.items())
            print(f"{name} flow {metric}: {cells}")
    if flows:
        size = torch.cat([f.norm(dim=1).flatten() for f in flows]).numpy()
        mean, p95 = size.mean(), np.percentile(size, 95)
        print(f"flow over {len(flows)} decodes: mean {mean:.2f} m, p95 {p95:.2f} m")
    elif args.flow_stats:
        print("no flow head ran (no bev_decoder.fine flow in this checkpoint)")
    if args.out:
        args.out.write_text(json.dumps(table, indent=1))


if __name__ == "__main__":
    main()
