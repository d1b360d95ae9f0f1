"""WoTE model: BEV encoders, trajectory refinement, BEV world model, reward model, losses."""

from wote.model.backbones import (
    BEVEncoderConfig,
    BEVRasterEncoderConfig,
    BEVStateEncoder,
    LiDAREncoderConfig,
)
from wote.model.baselines import (
    EgoStatusMLP,
    EgoStatusMLPConfig,
    PlannerOutput,
    TransFuserBaseline,
    TransFuserBaselineConfig,
    analytic_config,
    model_free_config,
)
from wote.model.bev_decoder import BEVDecoderConfig
from wote.model.losses import WoTELossConfig, wote_loss
from wote.model.presets import cpu_config, paper_config
from wote.model.resnet import ResNet, ResNetConfig, load_torchvision_state_dict, read_state_dict
from wote.model.reward import SIM_REWARD_NAMES, RewardConfig, final_reward
from wote.model.trajectory import TrajectoryConfig
from wote.model.transfuser import TransFuserConfig
from wote.model.world_model import WorldModelConfig
from wote.model.wote import WoTE, WoTEConfig, WoTEOutput

__all__ = [
    "SIM_REWARD_NAMES",
    "BEVDecoderConfig",
    "BEVEncoderConfig",
    "BEVRasterEncoderConfig",
    "BEVStateEncoder",
    "EgoStatusMLP",
    "EgoStatusMLPConfig",
    "LiDAREncoderConfig",
    "PlannerOutput",
    "ResNet",
    "ResNetConfig",
    "RewardConfig",
    "TrajectoryConfig",
    "TransFuserBaseline",
    "TransFuserBaselineConfig",
    "TransFuserConfig",
    "WoTE",
    "WoTEConfig",
    "WoTELossConfig",
    "WoTEOutput",
    "WorldModelConfig",
    "analytic_config",
    "cpu_config",
    "final_reward",
    "load_torchvision_state_dict",
    "model_free_config",
    "paper_config",
    "read_state_dict",
    "wote_loss",
]
