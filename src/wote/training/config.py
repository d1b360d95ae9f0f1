"""The training configuration of the learned agents and its consistency checks.

Agents: ``wote`` (paper), ``wote_analytic`` (WoTE with the analytic world model of
:mod:`wote.model.analytic`, issue 13), ``model_free`` (WoTE without the world model, Table 3 row 2),
``transfuser`` (one regressed trajectory, Table 3 row 1) and ``ego_mlp`` (ego status only).
:class:`TrainConfig` is the whole of a run (model, losses, data, optimiser, trainer); every
checkpoint carries it resolved. :func:`check_config` names every field where the model and the
data disagree before any work starts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wote.core.config import ConfigError
from wote.core.types import PLAN_DT_S
from wote.features.bev import NUM_BEV_CLASSES
from wote.model import EgoStatusMLPConfig, WoTEConfig, WoTELossConfig
from wote.model.backbones import lidar_map_side, required_inputs
from wote.model.bev_decoder import build_fine_perception
from wote.training.dataset import DataConfig

AGENTS = ("wote", "wote_analytic", "model_free", "transfuser", "ego_mlp")
IMAGINING = ("wote", "wote_analytic")  # agents with future states (and future BEV times)


@dataclass(frozen=True)
class OptimConfig:
    """Optimiser. ``image_lr_mult`` scales the camera branch's lr (the authors meant 0.1, but
    their scheduler overwrote it, wote_spec.md §9.2; here it is honoured). ``schedule``:
    ``none`` (paper) or ``warmup_cosine`` (per epoch: linear warm-up, then cosine to ``min_lr``
    over ``cosine_epochs``, 0 = ``max_epochs``; authors: 3 and 100)."""

    optimizer: str = "adam"  # adam | adamw
    lr: float = 1e-4
    weight_decay: float = 0.0
    image_lr_mult: float = 1.0
    schedule: str = "none"
    warmup_epochs: int = 0
    cosine_epochs: int = 0
    min_lr: float = 1e-6
    grad_clip: float = 0.0  # 0 = off (authors)


@dataclass(frozen=True)
class TrainerConfig:
    """Lightning Trainer settings. ``batch_size`` is per device (total = x devices x nodes)."""

    max_epochs: int = 30
    batch_size: int = 16
    num_workers: int = 4
    precision: str = "32-true"  # "16-mixed" on GPUs (authors)
    accelerator: str = "auto"
    devices: int | str = "auto"
    strategy: str = "auto"  # "ddp" for multi-GPU
    num_nodes: int = 1
    deterministic: bool = True  # deterministic algorithms (warn where unavailable)
    val_every_n_epochs: int = 1
    log_every_n_steps: int = 10
    monitor: str = ""  # "" = val/total with validation data, else train/total_epoch
    progress: bool = True
    # A checkpoint whose weights start a fresh run (fine-tuning, e.g. with a wider fine map):
    # same agent, anchors and parameter shapes; "" = random initialisation. A resume ignores it.
    init_from: str = ""


@dataclass(frozen=True)
class TrainConfig:
    agent: str = "wote"
    seed: int = 0
    model: WoTEConfig = field(default_factory=WoTEConfig)
    loss: WoTELossConfig = field(default_factory=WoTELossConfig)
    ego_mlp: EgoStatusMLPConfig = field(default_factory=EgoStatusMLPConfig)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)


# ----------------------------------------------------------------------------------- model


def model_inputs(config: TrainConfig) -> tuple[str, ...]:
    """Feature keys the agent reads besides the ego status."""
    if config.agent == "ego_mlp":
        return ()
    extra = ("analytic_future",) if config.agent == "wote_analytic" else ()
    if config.agent == "wote" and config.model.bev_decoder.fine.flow_prior == "constant_velocity":
        extra = ("analytic_flow",)
    return (*required_inputs(config.model.encoder), *extra)


def input_margin_px(config: TrainConfig) -> tuple[int, int, int, int]:
    """Pixels by which the BEV raster and the analytic flow are wider than the BEV grid (x_min,
    x_max, y_min, y_max sides): the fine path's ``margin_px`` for WoTE, else none."""
    fine = config.model.bev_decoder.fine
    if config.agent == "wote" and fine.enabled:
        return tuple(fine.margin_px)
    return (0, 0, 0, 0)


def needs_ego_boxes(config: TrainConfig) -> bool:
    """Whether the model scores trajectories on their simulated ego boxes (features
    'anchor_ego_corners' in training, a simulator at test time)."""
    wm = config.model.world_model
    return config.agent == "wote_analytic" or (
        config.agent == "wote" and wm.enabled and wm.ego_pose == "simulated"
    )


def future_times(config: TrainConfig) -> tuple[float, ...]:
    """Times (s) of the future BEV targets: the world model's K steps (or data.future_times_s)."""
    wm, traj = config.model.world_model, config.model.trajectory
    if config.agent not in IMAGINING or not wm.enabled:
        return ()
    if config.data.future_times_s:
        return tuple(config.data.future_times_s)
    step = traj.num_poses // wm.num_steps
    return tuple(round((k + 1) * step * PLAN_DT_S, 6) for k in range(wm.num_steps))


def supervises_flow(config: TrainConfig) -> bool:
    """Whether the fine path's flow is supervised (the cache then holds ``future_flow`` of the
    flow's ``motion``)."""
    return config.agent == "wote" and config.loss.future_flow_weight > 0


def uses_anchors(config: TrainConfig) -> bool:
    return config.agent in ("wote", "wote_analytic", "model_free")


def check_config(config: TrainConfig) -> None:
    """Raise ConfigError naming every field where the model and the data disagree."""
    m, d, errors = config.model, config.data, []
    if config.agent not in AGENTS:
        errors.append(f"agent: {config.agent!r} is not one of {AGENTS}")
    if config.trainer.max_epochs < 1:
        errors.append(f"trainer.max_epochs={config.trainer.max_epochs}: train at least 1 epoch")
    enc, bev = m.encoder, d.targets.bev
    inputs = model_inputs(config) if config.agent in AGENTS else ()
    lidar = {"transfuser": enc.transfuser.lidar_channels, "lidar": enc.lidar.lidar_channels}
    if "lidar" in inputs and lidar[enc.kind] != d.features.lidar_channels:
        errors.append(
            f"model.encoder.{enc.kind}.lidar_channels={lidar[enc.kind]}, but data.features "
            f"makes {d.features.lidar_channels} LiDAR channels"
        )
    if (
        "bev_raster" in inputs
        and enc.bev_raster.in_channels != NUM_BEV_CLASSES * d.bev_raster_frames
    ):
        errors.append(
            f"model.encoder.bev_raster.in_channels={enc.bev_raster.in_channels}, but "
            f"data.bev_raster_frames={d.bev_raster_frames} gives "
            f"{NUM_BEV_CLASSES * d.bev_raster_frames}"
        )
    side = lidar_map_side(enc, d.features.lidar_grid_px)
    if "lidar" in inputs and side is not None and side < max(m.tokens_hw):
        errors.append(
            f"model.tokens_hw={m.tokens_hw}, but the {enc.kind} encoder's BEV map is "
            f"{side} x {side}: pooling would copy cells (set the LiDAR ResNet's last "
            "stride to 1 or use fewer tokens)"
        )
    extent = (
        bev.x_min_m,
        bev.x_min_m + bev.height_px * bev.pixel_size_m,
        bev.y_min_m,
        bev.y_min_m + bev.width_px * bev.pixel_size_m,
    )
    if inputs and tuple(m.bev_decoder.output_size) != (bev.height_px, bev.width_px):
        errors.append(
            f"model.bev_decoder.output_size={m.bev_decoder.output_size}, but the BEV targets "
            f"are {(bev.height_px, bev.width_px)} (data.targets.bev)"
        )
    if "bev_raster" in inputs and not np.allclose(enc.bev_raster.extent_m, extent):
        errors.append(
            f"model.encoder.bev_raster.extent_m={enc.bev_raster.extent_m}, but the "
            f"raster (data.targets.bev) covers {extent}"
        )
    if inputs and not np.allclose(m.bev_decoder.target_extent_m, extent):
        errors.append(
            f"model.bev_decoder.target_extent_m={m.bev_decoder.target_extent_m}, "
            f"data.targets.bev covers {extent}"
        )
    times, k = future_times(config), m.world_model.num_steps
    if times and len(times) not in (1, k):
        errors.append(f"data.future_times_s={times}: need 1 or {k} (world_model.num_steps) times")
    if config.agent == "wote_analytic" and len(times) != k:
        errors.append(f"agent wote_analytic: needs {k} future times (one a step), got {times}")
    if times and 0 < m.train_num_anchors <= d.num_sampled:
        errors.append(
            f"model.train_num_anchors={m.train_num_anchors} must exceed data.num_sampled="
            f"{d.num_sampled} (the expert's anchor is scored too)"
        )
    fine = m.bev_decoder.fine
    if supervises_flow(config) and not (times and fine.enabled and fine.flow):
        errors.append(
            f"loss.future_flow_weight={config.loss.future_flow_weight} supervises the fine "
            "path's flow: needs model.bev_decoder.fine.channels > 0, fine.flow and a world model"
        )
    if fine.flow_prior != "none" and (len(times) != k or not fine.enabled):
        errors.append(
            f"model.bev_decoder.fine.flow_prior={fine.flow_prior!r}: needs the fine path "
            f"(fine.channels > 0) and {k} future times (one a step), got {times}"
        )
    if config.agent == "wote" and fine.enabled and any(fine.margin_px):
        try:  # the LiDAR must cover the wider fine map (the raster is drawn as wide)
            build_fine_perception(m.encoder, m.bev_decoder)
        except ValueError as e:
            errors.append(f"model.{e}")
    if fine.move_classes and not (fine.enabled and m.world_model.enabled):
        errors.append(
            "model.bev_decoder.fine.move_classes moves the current map into the futures: needs "
            "the fine path (fine.channels > 0) and a world model"
        )
    if supervises_flow(config) and d.sim.agents != "log_replay" and fine.motion != "forward":
        errors.append(
            f"loss.future_flow_weight with data.sim.agents={d.sim.agents!r}: reactive agents' "
            f"flow targets are built for bev_decoder.fine.motion=forward (got {fine.motion!r})"
        )
    if config.optim.optimizer not in ("adam", "adamw"):
        errors.append(f"optim.optimizer: {config.optim.optimizer!r} is not adam or adamw")
    if config.optim.schedule not in ("none", "warmup_cosine"):
        errors.append(f"optim.schedule: {config.optim.schedule!r} is not none or warmup_cosine")
    if errors:
        raise ConfigError("config: " + "; ".join(errors))
