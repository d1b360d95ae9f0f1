"""The Lightning module of every learned agent: the model, its losses, the optimiser.

:class:`AgentModule` wraps the agent's model with its named loss terms (``train/<term>``,
``val/<term>``, ``val/ade_m``, ``val/fde_m``) and Adam (lr 1e-4, the paper; optional warm-up +
cosine). Validation runs the model in eval mode (as at test time: WoTE scores its refined
trajectories), so its ``im``/``sim`` terms compare test-time scores with the anchors' labels.
Its checkpoints are self-describing: ``checkpoint["wote"]`` holds the format, the agent, the
resolved :class:`~wote.training.config.TrainConfig` and the anchors' hash; the anchors
``(N, 8, 3)`` are a buffer of the state dict; the torch RNG state rides along, so a resumed run
continues exactly as an uninterrupted one on CPU.
"""

from __future__ import annotations

import math
import time

import lightning as L
import numpy as np
import torch
from torch import Tensor, nn

from wote.core.config import ConfigError, from_dict, to_dict
from wote.labels.anchors import Anchors
from wote.model import (
    EgoStatusMLP,
    TransFuserBaseline,
    TransFuserBaselineConfig,
    WoTE,
    analytic_config,
    model_free_config,
    wote_loss,
)
from wote.model.losses import trajectory_loss, transfuser_baseline_loss
from wote.training.config import TrainConfig, needs_ego_boxes, uses_anchors

CHECKPOINT_FORMAT, CHECKPOINT_VERSION = "wote.checkpoint", 1


def build_model(config: TrainConfig, anchors: Tensor | None) -> nn.Module:
    if config.agent == "ego_mlp":
        return EgoStatusMLP(config.ego_mlp)
    if config.agent == "transfuser":
        return TransFuserBaseline(TransFuserBaselineConfig.from_wote(config.model))
    if anchors is None or len(anchors) == 0:
        raise ConfigError(f"agent {config.agent!r} needs trajectory anchors (data.anchors)")
    cfg = config.model
    if config.agent == "model_free":
        cfg = model_free_config(cfg)
    elif config.agent == "wote_analytic":
        cfg = analytic_config(cfg)
    return WoTE(cfg, anchors)


class AgentModule(L.LightningModule):
    """Any agent with its losses. ``config`` is ``to_dict(TrainConfig)`` (a hyper-parameter);
    ``anchors (N, T, 3)`` is a persistent buffer, so checkpoints carry it."""

    def __init__(self, config: dict, anchors: Tensor | np.ndarray | None = None):
        super().__init__()
        self.save_hyperparameters("config")
        self.config = from_dict(TrainConfig, config)
        t = self.config.model.trajectory.num_poses
        a = torch.zeros(0, t, 3) if anchors is None else torch.tensor(np.array(anchors)).float()
        self.register_buffer("anchors", a)
        self.model = build_model(self.config, self.anchors if uses_anchors(self.config) else None)

    def losses(self, features: dict, targets: dict) -> tuple[dict[str, Tensor], Tensor]:
        """Named loss terms (with ``total``) and the driven trajectory (B, T, 3)."""
        if uses_anchors(self.config):
            # validation has no simulator for the refined trajectories: it scores the anchors
            anchors_only = needs_ego_boxes(self.config) and not self.training
            out = self.model(features, targets, score_anchors=anchors_only)
            return wote_loss(out, targets, self.config.loss), out.trajectory
        out = self.model(features)
        if self.config.agent == "transfuser":
            return transfuser_baseline_loss(out.trajectory, out.bev_logits, targets), out.trajectory
        return trajectory_loss(out.trajectory, targets["trajectory"]), out.trajectory

    def on_after_batch_transfer(self, batch, dataloader_idx: int):
        features, targets = batch
        for k in ("bev_semantic", "future_bev_semantic"):  # uint8 in transit, long for the loss
            if k in targets:
                targets[k] = targets[k].long()
        return features, targets

    def training_step(self, batch, batch_idx: int) -> Tensor:
        terms, _ = self.losses(*batch)
        logs = {f"train/{k}": v.detach() for k, v in terms.items()}
        b = len(batch[1]["trajectory"])
        self.log_dict(logs, on_step=True, on_epoch=True, batch_size=b, sync_dist=True)
        return terms["total"]

    def on_train_epoch_start(self) -> None:
        self._epoch_start = time.perf_counter()

    def on_train_epoch_end(self) -> None:  # wall time of the epoch's training (validation excluded)
        self.log("time/train_epoch_s", time.perf_counter() - self._epoch_start, sync_dist=True)

    def validation_step(self, batch, batch_idx: int) -> None:
        terms, trajectory = self.losses(*batch)
        error = (trajectory[..., :2] - batch[1]["trajectory"][..., :2]).norm(dim=-1)  # (B, T)
        terms.update(ade_m=error.mean(), fde_m=error[:, -1].mean())
        self.log_dict(
            {f"val/{k}": v for k, v in terms.items()}, batch_size=len(error), sync_dist=True
        )

    def configure_optimizers(self):
        o = self.config.optim
        named = list(self.model.named_parameters())
        image = [p for n, p in named if "image_encoder" in n]
        groups = [{"params": [p for n, p in named if "image_encoder" not in n], "lr": o.lr}]
        if image:
            groups.append({"params": image, "lr": o.lr * o.image_lr_mult})
        opt_cls = torch.optim.AdamW if o.optimizer == "adamw" else torch.optim.Adam
        opt = opt_cls(groups, lr=o.lr, weight_decay=o.weight_decay)
        if o.schedule == "none":
            return opt
        horizon = o.cosine_epochs or self.trainer.max_epochs
        floor = o.min_lr / o.lr

        def factor(epoch: int) -> float:  # multiplies every group's own lr
            if epoch < o.warmup_epochs:
                return (epoch + 1) / o.warmup_epochs
            progress = min((epoch - o.warmup_epochs) / max(horizon - o.warmup_epochs, 1), 1.0)
            return floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * progress))

        scheduler = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": scheduler, "interval": "epoch"}}

    @property
    def anchors_hash(self) -> str:
        """The hash of the anchors buffer ("" when the agent has none), as checkpoints record it."""
        return Anchors(self.anchors.cpu().numpy()).hash if len(self.anchors) else ""

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["wote"] = {
            "format": CHECKPOINT_FORMAT,
            "format_version": CHECKPOINT_VERSION,
            "agent": self.config.agent,
            "config": to_dict(self.config),
            "anchors_hash": self.anchors_hash,
        }
        checkpoint["wote_rng"] = {"torch": torch.get_rng_state()}
        if torch.cuda.is_available():
            checkpoint["wote_rng"]["cuda"] = torch.cuda.get_rng_state_all()

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        rng = checkpoint.get("wote_rng", {})
        if "torch" in rng:
            torch.set_rng_state(rng["torch"])
        if "cuda" in rng and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(rng["cuda"])
