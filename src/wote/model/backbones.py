"""BEV encoders and the BEV state B_t (paper Sec. 3.1, "Multi-modal BEV Encoder").

Three encoders map the input features to a BEV feature map (B, C_enc, h', w'):

- ``transfuser``: camera + LiDAR, ``wote.model.transfuser`` (the paper's choice);
- ``lidar``: the LiDAR ResNet alone (no camera);
- ``bev_raster``: privileged input, the rasterised current scene (B, C_r, 128, 256), e.g. one-hot
  semantic classes, optionally stacked over past frames; a plain strided conv encoder.

Past frames enter as channels: multi-sweep LiDAR (``lidar_channels`` = 2 x sweeps) and history
channels of the raster (``in_channels`` = classes x frames).

``BEVStateEncoder`` turns the map into the BEV state used everywhere downstream: a 1x1 conv to the
model width c, adaptive average pooling to the token grid h x w, row-major flattening and a learned
positional embedding: (B, h*w, c) (wote_spec.md §2.5). Each encoder exposes ``extent_m`` = (x0, x1,
y0, y1), the metric area its map covers, rows along x and columns along y.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from wote.model.layers import grid_to_tokens
from wote.model.resnet import RESNET34_LAYERS, ResNet, ResNetConfig
from wote.model.transfuser import TransFuserConfig, TransFuserEncoder


@dataclass(frozen=True)
class LiDAREncoderConfig:
    layers: tuple[int, int, int, int] = RESNET34_LAYERS
    width: int = 64
    lidar_channels: int = 2  # 2 per sweep
    last_stride: int = 2  # 1: output stride 16 (see ResNetConfig)
    extent_m: tuple[float, float, float, float] = (-32.0, 32.0, -32.0, 32.0)


@dataclass(frozen=True)
class BEVRasterEncoderConfig:
    in_channels: int = 8  # semantic classes (x history frames)
    channels: tuple[int, ...] = (32, 64, 128, 256)  # one stride-2 stage each
    extent_m: tuple[float, float, float, float] = (0.0, 32.0, -32.0, 32.0)  # pdm_spec.md §10


@dataclass(frozen=True)
class BEVEncoderConfig:
    kind: str = "transfuser"  # "transfuser" | "lidar" | "bev_raster"
    transfuser: TransFuserConfig = field(default_factory=TransFuserConfig)
    lidar: LiDAREncoderConfig = field(default_factory=LiDAREncoderConfig)
    bev_raster: BEVRasterEncoderConfig = field(default_factory=BEVRasterEncoderConfig)

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """The extent of the chosen encoder's input (x0, x1, y0, y1)."""
        chosen = {"transfuser": self.transfuser, "lidar": self.lidar, "bev_raster": self.bev_raster}
        return chosen[self.kind].extent_m


class LiDAREncoder(nn.Module):
    """features['lidar'] (B, C_l, Hl, Wl) -> (B, 8w, Hl/32, Wl/32) (/16 with ``last_stride=1``)."""

    def __init__(self, cfg: LiDAREncoderConfig):
        super().__init__()
        self.extent_m = cfg.extent_m
        self.lidar_encoder = ResNet(
            ResNetConfig(cfg.layers, cfg.width, cfg.lidar_channels, last_stride=cfg.last_stride)
        )
        self.out_channels = self.lidar_encoder.channels[-1]

    def forward(self, features: dict[str, Tensor]) -> Tensor:
        return self.lidar_encoder(features["lidar"])[-1]


class BEVRasterEncoder(nn.Module):
    """features['bev_raster'] (B, C_r, H, W) -> (B, channels[-1], H/2**S, W/2**S): per stage a
    3x3/2 conv and a 3x3 conv, each with BN and ReLU."""

    def __init__(self, cfg: BEVRasterEncoderConfig):
        super().__init__()
        self.extent_m = cfg.extent_m
        layers: list[nn.Module] = []
        c_prev = cfg.in_channels
        for c in cfg.channels:
            layers += [
                nn.Conv2d(c_prev, c, 3, 2, 1, bias=False),
                nn.BatchNorm2d(c),
                nn.ReLU(True),
                nn.Conv2d(c, c, 3, 1, 1, bias=False),
                nn.BatchNorm2d(c),
                nn.ReLU(True),
            ]
            c_prev = c
        self.net = nn.Sequential(*layers)
        self.out_channels = c_prev

    def forward(self, features: dict[str, Tensor]) -> Tensor:
        return self.net(features["bev_raster"])


def build_bev_encoder(cfg: BEVEncoderConfig) -> nn.Module:
    if cfg.kind == "transfuser":
        return TransFuserEncoder(cfg.transfuser)
    if cfg.kind == "lidar":
        return LiDAREncoder(cfg.lidar)
    if cfg.kind == "bev_raster":
        return BEVRasterEncoder(cfg.bev_raster)
    raise ValueError(
        f"encoder.kind: unknown BEV encoder {cfg.kind!r} "
        "(expected 'transfuser', 'lidar' or 'bev_raster')"
    )


def lidar_map_side(cfg: BEVEncoderConfig, lidar_grid_px: int) -> int | None:
    """Side of the square BEV map a LiDAR-based encoder makes from a ``lidar_grid_px`` grid (the
    ResNet's output stride, 32 or 16 with a last stride of 1); None for ``bev_raster``."""
    stride = {"transfuser": cfg.transfuser.lidar_last_stride, "lidar": cfg.lidar.last_stride}
    return lidar_grid_px // (16 * stride[cfg.kind]) if cfg.kind in stride else None


def required_inputs(cfg: BEVEncoderConfig) -> tuple[str, ...]:
    """Feature keys the encoder reads."""
    return {"transfuser": ("camera", "lidar"), "lidar": ("lidar",), "bev_raster": ("bev_raster",)}[
        cfg.kind
    ]


class BEVStateEncoder(nn.Module):
    """Input features -> BEV state B_t as tokens (B, h*w, c), plus a learned position embedding."""

    def __init__(self, cfg: BEVEncoderConfig, d_model: int, tokens_hw: tuple[int, int]):
        super().__init__()
        self.cfg = cfg
        self.encoder = build_bev_encoder(cfg)
        self.extent_m = self.encoder.extent_m
        self.tokens_hw = tokens_hw
        self.bev_downscale = nn.Conv2d(self.encoder.out_channels, d_model, 1)
        self.pos_embedding = nn.Parameter(torch.randn(tokens_hw[0] * tokens_hw[1], d_model))

    def forward(self, features: dict[str, Tensor]) -> Tensor:
        missing = [k for k in required_inputs(self.cfg) if k not in features]
        if missing:
            raise KeyError(
                f"BEV encoder {self.cfg.kind!r} needs features {missing}; got {sorted(features)}"
            )
        bev = self.bev_downscale(self.encoder(features))  # (B, c, h', w')
        if tuple(bev.shape[-2:]) != self.tokens_hw:
            bev = F.adaptive_avg_pool2d(bev, self.tokens_hw)  # (B, c, h, w)
        return grid_to_tokens(bev) + self.pos_embedding  # (B, h*w, c)
