"""WoTE inference latency: backbone vs trajectory prediction vs trajectory evaluation.

Times one forward pass (batch 1, eval mode, all N trajectories) for N = 64 / 128 / 256 on the
paper-size config (ResNet-34 TransFuser, camera 3x256x1024, LiDAR 2x256x256, c = 256, 8x8 BEV,
K = 2) and the CPU config, and prints a table and a final JSON line. The paper reports 17.2 /
17.9 / 18.7 ms on an NVIDIA L20 (Table 5); use ``--device cuda`` for a comparable number.

    python benchmarks/latency.py --device cuda
    python benchmarks/latency.py --device cpu --configs cpu --repeats 5

Stages: ``backbone`` = BEV encoder and tokens; ``prediction`` = TE on the anchors + refinement
(Eq. 1); ``evaluation`` = TE on the refined trajectories + world model (K steps over B*N pairs) +
reward model + Eq. 4 + argmax; ``total`` = ``WoTE.forward`` end to end (no BEV decoding).
Weights are random: latency does not depend on them.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

import torch

from wote.model import WoTE, cpu_config, final_reward, paper_config

INPUTS = {  # (camera CxHxW, lidar CxHxW)
    "paper": ((3, 256, 1024), (2, 256, 256)),
    "cpu": ((3, 64, 256), (2, 128, 128)),
}


def synthetic_anchors(n: int) -> torch.Tensor:
    """n arcs over 4 s (8 poses): speeds 0-15 m/s, curvatures +-0.1 1/m."""
    t = torch.arange(1, 9, dtype=torch.float32) * 0.5
    g = torch.Generator().manual_seed(0)
    speed = torch.rand(n, 1, generator=g) * 15.0
    curvature = (torch.rand(n, 1, generator=g) - 0.5) * 0.2
    heading = curvature * speed * t
    k = torch.where(curvature.abs() < 1e-6, torch.full_like(curvature, 1e-6), curvature)
    return torch.stack([torch.sin(heading) / k, (1 - torch.cos(heading)) / k, heading], dim=-1)


def timed(fn: Callable[[], object], device: torch.device, warmup: int, repeats: int) -> float:
    """Median wall time of fn() in ms."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        start = time.perf_counter()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
        times.append((time.perf_counter() - start) * 1e3)
    return statistics.median(times)


def bench_config(name: str, args: argparse.Namespace, device: torch.device) -> list[dict]:
    torch.manual_seed(0)
    cfg = paper_config() if name == "paper" else cpu_config()
    model = WoTE(cfg, synthetic_anchors(256)).eval().to(device)
    camera, lidar = INPUTS[name]
    features = {
        "camera": torch.rand(args.batch, *camera, device=device),
        "lidar": torch.rand(args.batch, *lidar, device=device),
        "ego_status": torch.randn(args.batch, 8, device=device),
    }
    rows = []
    for n in args.num_trajectories:
        model.set_anchors(synthetic_anchors(n))
        row = {"config": name, "num_trajectories": n, "batch": args.batch}
        row.update(time_stages(model, features, args, device))
        row["params_m"] = round(model.num_parameters() / 1e6, 3)
        rows.append(row)
        print(_format_row(row), flush=True)
    return rows


def time_stages(
    model: WoTE, features: dict[str, torch.Tensor], args: argparse.Namespace, device: torch.device
) -> dict[str, float]:
    with torch.inference_mode(), torch.autocast(device.type, enabled=args.half):
        bev = model.encode_scene(features)  # (B, hw, c)
        status = model.status_encoding(features["ego_status"])  # (B, c)
        anchors = model.anchors[model.select_anchors(args.batch, None)]  # (B, N, T, 3)
        action, refined, _ = model.propose(bev, status, anchors)

        def evaluation() -> torch.Tensor:
            inputs = {"score_anchors": False, "simulate_ego": None}
            _, _, _, im, sim = model.score(bev, status, anchors, action, refined, inputs)
            return final_reward(im, sim, model.cfg.reward.weights).argmax(1)

        stages = {
            "backbone": lambda: model.encode_scene(features),
            "prediction": lambda: model.propose(bev, status, anchors),
            "evaluation": evaluation,
            "total": lambda: model(features),
        }
        return {
            f"{stage}_ms": round(timed(fn, device, args.warmup, args.repeats), 3)
            for stage, fn in stages.items()
        }


def _format_row(row: dict) -> str:
    return (
        f"{row['config']:>6} {row['num_trajectories']:>5} {row['backbone_ms']:>11.2f} "
        f"{row['prediction_ms']:>11.2f} {row['evaluation_ms']:>11.2f} {row['total_ms']:>10.2f} "
        f"{row['params_m']:>9.2f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--configs", nargs="+", default=["paper", "cpu"], choices=list(INPUTS))
    parser.add_argument("--num-trajectories", nargs="+", type=int, default=[64, 128, 256])
    parser.add_argument("--batch", type=int, default=1)
    parser.add_argument("--warmup", type=int, default=None, help="default: 10 cuda, 2 cpu")
    parser.add_argument("--repeats", type=int, default=None, help="default: 50 cuda, 10 cpu")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--half", action="store_true", help="autocast (fp16 cuda / bf16 cpu)")
    args = parser.parse_args()
    device = torch.device(args.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        parser.error("--device cuda but CUDA is not available")
    cuda = device.type == "cuda"
    args.warmup = args.warmup if args.warmup is not None else (10 if cuda else 2)
    args.repeats = args.repeats if args.repeats is not None else (50 if cuda else 10)
    if args.threads:
        torch.set_num_threads(args.threads)
    name = (
        torch.cuda.get_device_name(device) if cuda else f"cpu ({torch.get_num_threads()} threads)"
    )
    print(
        f"device: {name}; batch {args.batch}; median of {args.repeats} runs; "
        f"{'autocast' if args.half else 'fp32'}"
    )
    print(
        f"{'config':>6} {'N':>5} {'backbone_ms':>11} {'predict_ms':>11} {'evaluate_ms':>11} "
        f"{'total_ms':>10} {'params_M':>9}"
    )
    rows = [row for cfg in args.configs for row in bench_config(cfg, args, device)]
    print(
        json.dumps(
            {
                "benchmark": "wote_latency",
                "device": name,
                "half": args.half,
                "torch": torch.__version__,
                "results": rows,
            }
        )
    )


if __name__ == "__main__":
    main()
