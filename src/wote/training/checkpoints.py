"""Checkpoints of the learned agents: reading them, refusing a resume that would mix runs, and
rebuilding a module from the file alone.

A checkpoint (``wote.checkpoint`` v1, written by :func:`wote.training.trainer.train`) is a
Lightning checkpoint plus ``checkpoint["wote"]`` = {format, format_version, agent, config (the
resolved TrainConfig as a dict), anchors_hash}; the anchors ``(N, 8, 3)`` are the ``anchors``
buffer of its state dict.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import torch

from wote.core.config import ConfigError, apply_overrides, as_current, to_dict
from wote.core.types import ValidationError
from wote.labels.anchors import Anchors
from wote.training.config import TrainConfig
from wote.training.module import CHECKPOINT_FORMAT, CHECKPOINT_VERSION, AgentModule


def read_checkpoint(path: str | Path) -> dict:
    """A checkpoint written by :func:`train`, checked (errors name the file and the field)."""
    path = Path(path)
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, ValueError) as e:
        raise ValidationError(f"{path}: cannot read the checkpoint: {e}") from e
    meta = ckpt.get("wote") if isinstance(ckpt, dict) else None
    header = (CHECKPOINT_FORMAT, CHECKPOINT_VERSION)
    if not meta or (meta.get("format"), meta.get("format_version")) != header:
        raise ValidationError(f"{path}: field 'wote' is not a {CHECKPOINT_FORMAT} v1 header")
    if "state_dict" not in ckpt or "anchors" not in ckpt["state_dict"]:
        raise ValidationError(f"{path}: field 'state_dict' (with 'anchors') is missing")
    return ckpt


def _differences(a, b, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        keys = sorted(set(a) | set(b))
        return [d for k in keys for d in _differences(a.get(k), b.get(k), f"{prefix}{k}.")]
    return [] if a == b else [prefix.rstrip(".")]


# Fields a resumed run may change: where things are, how fast or how long it runs, how its maps
# are drawn. Any other change (seed, model, loss, optimiser, what the data is made of, batch
# size) is another run.
RESUMABLE_CHANGES = (
    "data.dataset",  # the datasets' contents are compared instead (trainer.check_data_identity)
    "data.val_dataset",
    "data.anchors",  # the anchors' hash is compared instead
    "data.anchor_scores",
    "data.cache_dir",
    "data.cache_workers",
    "data.cache_backend",
    "trainer.max_epochs",
    "trainer.num_workers",
    "trainer.accelerator",
    "trainer.devices",
    "trainer.strategy",
    "trainer.num_nodes",
    "trainer.precision",
    "trainer.val_every_n_epochs",
    "trainer.log_every_n_steps",
    "trainer.progress",
    "loss.bev_decode_tau",  # how the maps are drawn, not what is learned
    "trainer.init_from",  # read only when a run starts, never on a resume
)


def _value(d: dict, dotted: str):
    for part in dotted.split("."):
        d = d.get(part) if isinstance(d, dict) else None
    return d


def check_resume(ckpt: dict, config, anchors: Anchors | None, path: Path) -> None:
    """Refuse to resume a checkpoint made with another configuration (anything but the
    :data:`RESUMABLE_CHANGES`) or other anchors, naming each field with both values; warn about
    the changes allowed (e.g. more epochs, a moved dataset). ``config`` is a TrainConfig."""
    old = as_current(type(config), ckpt["wote"]["config"]) or ckpt["wote"]["config"]
    new = to_dict(config)
    changed = _differences(old, new)
    fatal = [d for d in changed if d not in RESUMABLE_CHANGES]
    if fatal:
        both = "; ".join(f"{d}: {_value(old, d)!r} there, {_value(new, d)!r} now" for d in fatal)
        raise ConfigError(
            f"{path}: cannot resume, the checkpoint was trained with another configuration "
            f"({both[:600]}); use another out_dir or resume=False (wote train --fresh)"
        )
    if anchors is not None and ckpt["wote"]["anchors_hash"] != anchors.hash:
        raise ConfigError(f"{path}: cannot resume with other anchors than the checkpoint's")
    rest = [d for d in changed if d not in fatal]
    if rest:
        warnings.warn(f"{path}: resuming with changed {', '.join(rest)}", stacklevel=3)


def init_weights(module: AgentModule, path: str | Path) -> None:
    """Start ``module`` from the weights of the checkpoint at ``path`` (``trainer.init_from``):
    refused, naming the file and the field, for another agent, other anchors or parameters that
    are missing, extra or of another shape. The optimiser and the epoch start afresh."""
    ckpt = read_checkpoint(path)
    meta, field, agent = ckpt["wote"], f"{path}: trainer.init_from", module.config.agent
    if meta["agent"] != agent:
        raise ConfigError(f"{field} holds a {meta['agent']!r} agent, not {agent!r}")
    if meta["anchors_hash"] != module.anchors_hash:
        raise ConfigError(f"{field} was trained with other anchors than this run's")
    own, theirs = module.state_dict(), ckpt["state_dict"]
    wrong = sorted(set(own) ^ set(theirs)) + [
        f"{k} {tuple(theirs[k].shape)} there, {tuple(v.shape)} here"
        for k, v in own.items()
        if k in theirs and theirs[k].shape != v.shape
    ]
    if wrong:
        raise ConfigError(f"{field} has other parameters than this model: {'; '.join(wrong[:8])}")
    module.load_state_dict(theirs, strict=True)


def load_module(
    checkpoint: str | Path, overrides: tuple[str, ...] = (), expected_agent: str | None = None
) -> AgentModule:
    """The trained module of a checkpoint (config, anchors and weights from the file alone).

    ``overrides``: dotted config overrides applied before the model is built, for fields that
    change no weights (e.g. ``model.reward.weights``, ``model.eval_trajectories``)."""
    ckpt = read_checkpoint(checkpoint)
    agent = ckpt["wote"]["agent"]
    if expected_agent is not None and agent != expected_agent:
        raise ValidationError(f"{checkpoint}: holds a {agent!r} agent, not {expected_agent!r}")
    config = ckpt["wote"]["config"]
    if overrides:  # fields added since the checkpoint was written take their defaults
        current = as_current(TrainConfig, config)
        config = apply_overrides(config if current is None else current, list(overrides))
    module = AgentModule(config, ckpt["state_dict"]["anchors"])
    module.load_state_dict(ckpt["state_dict"], strict=True)
    return module
