"""Model presets: the paper's WoTE sizes and the tiny CPU model of ``configs/cpu.yaml``."""

from __future__ import annotations

from dataclasses import replace

from wote.model.backbones import BEVEncoderConfig
from wote.model.bev_decoder import BEVDecoderConfig
from wote.model.reward import RewardConfig
from wote.model.trajectory import TrajectoryConfig
from wote.model.transfuser import TransFuserConfig
from wote.model.world_model import WorldModelConfig
from wote.model.wote import WoTEConfig


def paper_config(**overrides) -> WoTEConfig:
    """The paper's sizes (wote_spec.md): ResNet-34 TransFuser, c = 256, 8x8 BEV, K = 2."""
    return replace(WoTEConfig(), **overrides)


def cpu_config(**overrides) -> WoTEConfig:
    """The model of ``configs/cpu.yaml``: a tiny WoTE that trains on a laptop CPU (camera
    3x64x256, LiDAR 2x128x128 -> 8x8 BEV tokens, BEV targets 64x128)."""
    tf = TransFuserConfig(
        image_layers=(1, 1, 1, 1),
        lidar_layers=(1, 1, 1, 1),
        image_width=16,
        lidar_width=16,
        image_anchors=(2, 8),
        lidar_anchors=(8, 8),
        lidar_last_stride=1,
        n_layer=1,
        block_exp=2,
    )
    cfg = WoTEConfig(
        d_model=64,
        tokens_hw=(8, 8),
        encoder=BEVEncoderConfig(transfuser=tf),
        trajectory=TrajectoryConfig(
            te_hidden=64,
            te_layers=1,
            te_heads=4,
            te_ffn=128,
            refine_layers=1,
            refine_heads=4,
            refine_ffn=128,
            offset_hidden=128,
            score_hidden=32,
        ),
        world_model=WorldModelConfig(n_layer=1, n_head=4, d_ffn=128),
        reward=RewardConfig(head_hidden=32),
        bev_decoder=BEVDecoderConfig(output_size=(64, 128), hidden=16, intermediate_size=(16, 16)),
        train_num_anchors=32,
    )
    return replace(cfg, **overrides)
