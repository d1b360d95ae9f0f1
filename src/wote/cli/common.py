"""What the commands share: config and parallelism arguments, the example scene, scene
sources and the summary line."""

from __future__ import annotations

import argparse
from importlib import resources
from pathlib import Path

from wote.core.types import METRIC_NAMES, ValidationError
from wote.data.dataset import iter_scenes
from wote.data.integrity import open_scene_files
from wote.data.sources import open_source


def example_scene() -> Path:
    return Path(str(resources.files("wote") / "examples" / "straight_road.json"))


def add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", type=Path, help="YAML preset (partial configs are fine)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="dotted override, e.g. --set scorer.v1_compat=true (repeatable)",
    )


def add_checkpoint_set_arg(p: argparse.ArgumentParser) -> None:
    """--set for scripts that read a trained checkpoint: overrides that change no weights."""
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="test-time config override that changes no weights, e.g. loss.bev_decode_tau=0.5 "
        "or a wider fine map (repeatable)",
    )


def add_precision_arg(p: argparse.ArgumentParser) -> None:
    """``--precision fp32|bf16`` for a learned agent (bf16: autocast; changes no weights)."""
    p.add_argument(
        "--precision",
        default="fp32",
        choices=["fp32", "bf16"],
        help="a learned agent's inference precision (bf16: torch autocast; default fp32)",
    )


def add_parallel_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--backend", default="process", choices=["process", "ray", "serial"])
    p.add_argument("--no-progress", action="store_true")


def print_summary(summary: dict) -> None:
    print(" ".join(f"{k:>8}" for k in METRIC_NAMES))
    print(" ".join(f"{summary[k]:8.4f}" for k in METRIC_NAMES))
    if "epdms" in summary:  # scorer.version=v2: NAVSIM v2's EPDMS columns too
        v2 = [k for k in summary if k.startswith("v2_")] + ["tlc", "lk", "hc", "ec", "epdms"]
        print(" ".join(f"{k:>8}" for k in v2))
        print(" ".join(f"{summary[k]:8.4f}" for k in v2))
    print(
        f"scenes {summary['num_scenes']}, proposals {summary['num_proposals']}, "
        f"failed {summary['num_failed']}"
    )


SCENE_FORMATS = ("wote", "navsim", "av2", "scenarionet", "womd")


def add_source_args(p: argparse.ArgumentParser, with_format: bool = True) -> None:
    """--format, --maps, --ego and --filter: how scenes are read and which are kept."""
    if with_format:
        p.add_argument(
            "--format",
            default="wote",
            choices=list(SCENE_FORMATS),
            help="read the data as a wote dataset (default) or a raw source",
        )
        p.add_argument("--maps", type=Path, help="nuPlan maps folder (navsim format only)")
    p.add_argument(
        "--ego",
        choices=["sdc", "interesting", "moving"],
        help="scenarionet / womd: which vehicles drive the scenes (= --set reader.ego.mode=...)",
    )
    p.add_argument(
        "--filter",
        default="none",
        choices=["none", "navsim"],
        help="keep only NAVSIM-like scenes (ego moves, a route, not solved by constant "
        "velocity); fine-tune with --set filter.<field>=...",
    )


def add_source_set_arg(p: argparse.ArgumentParser) -> None:
    """--set for commands whose only options are the reader's and the filter's."""
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="reader.<field>=value or filter.<field>=value (repeatable)",
    )


def split_overrides(overrides: list[str]) -> tuple[list[str], list[str], list[str]]:
    """``--set`` items split into (others, ``reader.*`` without the prefix, ``filter.*``
    without the prefix)."""
    rest, reader, flt = [], [], []
    for item in overrides:
        key = item.split("=", 1)[0].strip()
        if key.startswith("reader."):
            reader.append(item.strip()[len("reader.") :])
        elif key.startswith("filter."):
            flt.append(item.strip()[len("filter.") :])
        else:
            rest.append(item)
    return rest, reader, flt


def source_options(args: argparse.Namespace, fmt: str):
    """The reader config of ``fmt`` and the scene filter from --ego, --filter and --set."""
    from wote.data.filters import named_filter
    from wote.data.sources import reader_config

    rest, reader, flt = split_overrides(getattr(args, "overrides", []))
    if rest and not hasattr(args, "config"):
        raise ValidationError(
            f"--set {rest[0]}: this command takes only reader.* and filter.* options"
        )
    if getattr(args, "ego", None):
        if fmt not in ("scenarionet", "womd"):
            raise ValidationError(f"--ego: only for --format scenarionet or womd, not {fmt!r}")
        reader = [f"ego.mode={args.ego}", *reader]
    return reader_config(fmt, reader), named_filter(getattr(args, "filter", "none"), flt)


def open_scenes(
    path: Path,
    fmt: str,
    maps_root: Path | None = None,
    config=None,
    allow_partial: bool = False,
):
    """(token, scene or error) pairs from a dataset in our format or a raw source (``config``:
    the reader options; ``allow_partial``: read an unfinished wote dataset)."""
    if fmt == "wote":
        if config is not None:
            raise ValidationError("--set reader.*: a wote dataset has no reader options")
        return [(token, scene) for token, scene, _, _ in iter_scenes(path, allow_partial)]
    return list(open_source(fmt, path, maps_root, config))


def read_and_filter(args: argparse.Namespace, path: Path, fmt: str, maps_root=None):
    """Scenes of ``path`` through the reader options and the scene filter of ``args``; returns
    the (token, scene or error) pairs kept and the filter counts (printed when a filter is on).
    """
    from wote.data.filters import filter_scenes

    config, flt = source_options(args, fmt)
    scenes = open_scenes(path, fmt, maps_root, config, getattr(args, "allow_partial", False))
    kept, counts = filter_scenes(scenes, flt, getattr(args, "filter", "none"))
    print_filter(counts)
    return kept, counts


def print_filter(counts: dict) -> None:
    """One line of filter counts (nothing when no filter is on)."""
    if counts["filter"] in ("", "none") and not sum(counts["dropped"].values()):
        return
    dropped = ", ".join(f"{k} {v}" for k, v in counts["dropped"].items())
    print(f"filter {counts['filter']}: kept {counts['kept']} of {counts['scenes_in']} ({dropped})")


def dataset_notes(path: Path, fmt: str = "wote", allow_partial: bool = False) -> dict:
    """What ``summary.json`` must say about the data beyond the scores: the unfinished datasets
    read with ``--allow-partial``. Checks the dataset against its index (before any work)."""
    if fmt != "wote":
        return {}
    partial = open_scene_files(path, allow_partial).partial
    return {"partial_datasets": list(partial)} if partial else {}


def add_partial_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="read a dataset whose writer did not finish (its finished shards; noted in "
        "summary.json)",
    )


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value
