"""Training of the learned agents with Lightning: caches, loaders, checkpoints, resume.

:func:`train` builds (or finishes) the feature/target caches (:mod:`wote.training.cache`) once per
node, then fits :class:`~wote.training.module.AgentModule` with a Lightning Trainer: checkpoints
``out_dir/last.ckpt`` (every epoch) and ``out_dir/best.ckpt`` (lowest ``monitor``), CSV logs in
``out_dir/logs`` merged into ``out_dir/metrics.csv`` (:func:`merge_metrics`). A run resumes from
``out_dir/last.ckpt`` when present (``resume=True``), refusing a checkpoint made with another
configuration or anchors (:func:`wote.training.checkpoints.check_resume`) or on other data:
``out_dir/data_identity.json`` records the datasets' identity
(:func:`wote.data.integrity.dataset_identity`, a digest of their shards' bytes), and a resume on
datasets with other contents is an error naming both. A new run may start from another run's
weights (``trainer.init_from``, :func:`wote.training.checkpoints.init_weights`). One writer per
``out_dir`` (:class:`wote.core.outdir.WriterLock`, taken by rank 0). Multi-GPU: set
``trainer.devices`` / ``trainer.strategy`` (``configs/paper.yaml``: 8 GPUs, DDP); each rank reads
its share of the cache (:class:`~wote.training.dataset.EpochSampler`). Curves are drawn by the
callers (``wote train``, the benchmark) with :func:`wote.experiments.figures.curves.plot_curves`.
"""

from __future__ import annotations

import csv
import json
import os
from contextlib import nullcontext
from pathlib import Path

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger
from torch.utils.data import DataLoader

from wote.core.config import ConfigError, save_config, to_dict
from wote.core.io import write_json_atomic, write_text_atomic
from wote.core.outdir import WriterLock
from wote.core.types import ValidationError
from wote.data.integrity import dataset_identity, describe_identity
from wote.labels.anchors import Anchors, load_anchors
from wote.training.cache import cache_path
from wote.training.checkpoints import check_resume, init_weights, read_checkpoint
from wote.training.config import (
    TrainConfig,
    check_config,
    future_times,
    input_margin_px,
    model_inputs,
    needs_ego_boxes,
    supervises_flow,
    uses_anchors,
)
from wote.training.dataset import EpochSampler, TrainingDataset, make_spec, prepare_cache
from wote.training.module import AgentModule


class TrainingData(L.LightningDataModule):
    """Caches (``prepare_data``: once per node) and loaders over them (``setup``: every rank)."""

    def __init__(self, config: TrainConfig, anchors: Anchors | None, cache_root: Path):
        super().__init__()
        self.config, self.anchors, self.cache_root = config, anchors, cache_root
        self.spec = make_spec(
            config.data,
            model_inputs(config),
            future_times(config),
            anchors,
            config.model.bev_decoder.fine.motion if supervises_flow(config) else "",
            input_margin_px(config),
        )
        self.sources = {"train": config.data.dataset, "val": config.data.val_dataset}
        self.sets: dict[str, TrainingDataset] = {}

    def prepare_data(self) -> None:
        for source in filter(None, self.sources.values()):
            prepare_cache(
                source,
                self.cache_root,
                self.config.data,
                self.spec,
                self.anchors,
                self.config.trainer.progress,
            )

    def setup(self, stage: str | None = None) -> None:
        d = self.config.data
        for split, source in self.sources.items():
            if source and split not in self.sets:
                folder = cache_path(source, self.cache_root, self.spec)[0]
                self.sets[split] = TrainingDataset(
                    folder, d.num_sampled, d.sampling_seed, needs_ego_boxes(self.config)
                )
                if len(self.sets[split]) == 0:
                    raise ValidationError(f"{source}: no usable scenes ({folder}/manifest.json)")

    def _loader(self, split: str, shuffle: bool) -> DataLoader:
        t, ds = self.config.trainer, self.sets[split]
        return DataLoader(
            ds,
            batch_size=t.batch_size,
            sampler=EpochSampler(len(ds), shuffle, self.config.seed),
            num_workers=t.num_workers,
            persistent_workers=t.num_workers > 0,
            pin_memory=torch.cuda.is_available(),
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True)

    def val_dataloader(self) -> DataLoader | list:
        return self._loader("val", False) if "val" in self.sets else []


def merge_metrics(out_dir: str | Path) -> list[dict[str, str]]:
    """Rows of every ``logs/version_*/metrics.csv`` in run order; a resumed run's rows replace
    the earlier rows from its first step on. Written to ``out_dir/metrics.csv``."""
    out = Path(out_dir)
    rows: list[dict[str, str]] = []
    versions = sorted((out / "logs").glob("version_*"), key=lambda p: int(p.name.split("_")[1]))
    for v in versions:
        if not (v / "metrics.csv").exists():
            continue
        with open(v / "metrics.csv", newline="") as f:
            new = list(csv.DictReader(f))
        if new:
            first = int(new[0]["step"])
            rows = [r for r in rows if int(r["step"]) < first] + new
    keys = list(dict.fromkeys(k for r in rows for k in r))
    lines = [",".join(keys)] + [",".join(r.get(k) or "" for k in keys) for r in rows]
    write_text_atomic(out / "metrics.csv", "\n".join(lines) + "\n")
    return rows


def resolve_anchors(config: TrainConfig, anchors: Anchors | np.ndarray | None) -> Anchors | None:
    """The anchors of a run: given, ``data.anchors``, or those saved with ``data.anchor_scores``."""
    if not uses_anchors(config):
        return None
    if anchors is not None:
        return anchors if isinstance(anchors, Anchors) else Anchors(np.asarray(anchors))
    d = config.data
    path = d.anchors or (str(Path(d.anchor_scores) / "anchors.npz") if d.anchor_scores else "")
    return load_anchors(path) if path else None


DATA_IDENTITY = "data_identity.json"


def check_data_identity(config: TrainConfig, out: Path, resuming: bool) -> None:
    """Refuse to resume on datasets whose contents differ from those the run started on (an
    error naming both); record them for the next resume."""
    d = config.data
    now = {s: dataset_identity(p) for s, p in (("train", d.dataset), ("val", d.val_dataset)) if p}
    path = out / DATA_IDENTITY
    if resuming and path.exists():
        try:
            before = json.loads(path.read_text())["datasets"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ValidationError(f"{path}: cannot read: {e}") from e
        for split in sorted(set(before) | set(now)):
            a, b = before.get(split), now.get(split)
            if (a or {}).get("sha256") != (b or {}).get("sha256"):
                raise ConfigError(
                    f"{out / 'last.ckpt'}: cannot resume on other {split} data: the run started "
                    f"on {describe_identity(a) if a else 'none'}, this one reads "
                    f"{describe_identity(b) if b else 'none'}; use another out_dir or "
                    "resume=False (wote train --fresh)"
                )
    write_json_atomic(path, {"format": "wote.train_data", "format_version": 1, "datasets": now})


_RANK_VARIABLES = ("RANK", "LOCAL_RANK", "NODE_RANK", "SLURM_PROCID")


def _is_rank_zero() -> bool:
    """Whether this process is the run's first (DDP launchers, torchrun and SLURM give the others
    a non-zero rank in one of these)."""
    return all(int(os.environ.get(v, "0") or 0) == 0 for v in _RANK_VARIABLES)


def train(
    config: TrainConfig,
    out_dir: str | Path,
    resume: bool = True,
    anchors: Anchors | np.ndarray | None = None,
) -> Path:
    """Train ``config.agent``; returns the best checkpoint (``last.ckpt`` when there is none).

    ``anchors`` (N, 8, 3) override ``config.data.anchors``; when resuming without either, the
    checkpoint's anchors are used. ``resume=False`` starts afresh (overwriting checkpoints)."""
    check_config(config)
    out = Path(out_dir)
    lock = WriterLock(out, f"wote train --agent {config.agent}") if _is_rank_zero() else None
    with lock or nullcontext():
        return _train(config, out, resume, anchors)


def _train(config: TrainConfig, out: Path, resume: bool, anchors) -> Path:
    """:func:`train` once ``out`` is held: resume checks, caches, the Lightning fit."""
    out.mkdir(parents=True, exist_ok=True)
    L.seed_everything(config.seed, workers=True)
    anchors = resolve_anchors(config, anchors)
    last, ckpt_path = out / "last.ckpt", None
    if resume and last.exists():
        ckpt = read_checkpoint(last)
        if anchors is None and uses_anchors(config):
            anchors = Anchors(ckpt["state_dict"]["anchors"].numpy())
        check_resume(ckpt, config, anchors, last)
        ckpt_path = str(last)
    if uses_anchors(config) and anchors is None:
        raise ConfigError("data.anchors: the wote and model_free agents need trajectory anchors")
    if _is_rank_zero():
        check_data_identity(config, out, resuming=ckpt_path is not None)
    save_config(config, out / "config.yaml")
    t = config.trainer
    cache_root = Path(config.data.cache_dir or out / "cache")
    data = TrainingData(config, anchors, cache_root)
    module = AgentModule(to_dict(config), None if anchors is None else anchors.poses)
    if t.init_from and ckpt_path is None:
        init_weights(module, t.init_from)
    monitor = t.monitor or ("val/total" if config.data.val_dataset else "train/total_epoch")
    kw = {"dirpath": out, "save_top_k": 1, "enable_version_counter": False}
    best = ModelCheckpoint(filename="best", monitor=monitor, mode="min", **kw)
    every_epoch = ModelCheckpoint(filename="last", save_on_train_epoch_end=True, **kw)
    trainer = L.Trainer(
        max_epochs=t.max_epochs,
        accelerator=t.accelerator,
        devices=t.devices,
        strategy=t.strategy,
        num_nodes=t.num_nodes,
        precision=t.precision,
        deterministic="warn" if t.deterministic else False,
        default_root_dir=out,
        logger=CSVLogger(out, name="logs"),
        callbacks=[best, every_epoch, LearningRateMonitor()],
        log_every_n_steps=t.log_every_n_steps,
        check_val_every_n_epoch=t.val_every_n_epochs,
        num_sanity_val_steps=0,
        limit_val_batches=1.0 if config.data.val_dataset else 0,
        enable_progress_bar=t.progress,
        enable_model_summary=t.progress,
        gradient_clip_val=config.optim.grad_clip or None,
        use_distributed_sampler=False,
    )
    trainer.fit(module, datamodule=data, ckpt_path=ckpt_path)
    if trainer.is_global_zero:
        merge_metrics(out)
    return out / "best.ckpt" if (out / "best.ckpt").exists() else last
