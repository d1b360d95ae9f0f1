"""TransFuser BEV encoder: image and LiDAR ResNets fused by transformers after every stage.

Chitta et al. (2022), "TransFuser"; the configuration WoTE uses is in wote_spec.md §2. After each
of the four ResNet stages both feature maps are average-pooled to small anchor grids (image 8x32,
LiDAR 8x8), concatenated into one token sequence, mixed by a small GPT (pre-LN blocks), split,
upsampled back and added residually to their branches. The BEV state is the LiDAR branch's last
stage after the fourth fusion: (B, 8w, Hl/32, Wl/32), i.e. (B, 512, 8, 8) for the paper's sizes.
A small CPU grid keeps the paper's 8 x 8 map with ``lidar_last_stride=1`` (128 x 128 LiDAR / 16).

Frames: the LiDAR histogram has rows = x (forward, increasing) and columns = y (left, increasing)
over ``extent_m``; the BEV map keeps that layout.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from wote.model.resnet import RESNET34_LAYERS, ResNet, ResNetConfig

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class TransFuserConfig:
    image_layers: tuple[int, int, int, int] = RESNET34_LAYERS
    lidar_layers: tuple[int, int, int, int] = RESNET34_LAYERS
    image_width: int = 64
    lidar_width: int = 64
    camera_channels: int = 3
    lidar_channels: int = 2  # 2 per sweep (the data pipeline's histogram); authors: 1
    image_anchors: tuple[int, int] = (8, 32)  # token grid the image features are pooled to
    lidar_anchors: tuple[int, int] = (8, 8)
    lidar_last_stride: int = 2  # 1: BEV map at LiDAR stride 16 (8 x 8 from a 128 x 128 grid)
    n_layer: int = 2  # GPT blocks per fusion
    n_head: int = 4
    block_exp: int = 4  # MLP expansion
    dropout: float = 0.1
    # ImageNet mean/std on the [0, 1] RGB camera input (authors: none, wote_spec.md §12.1 item 11)
    normalize_image: bool = True
    extent_m: tuple[float, float, float, float] = (-32.0, 32.0, -32.0, 32.0)  # x0, x1, y0, y1


class SelfAttention(nn.Module):
    """Multi-head self-attention over all tokens (no mask)."""

    def __init__(self, d: int, n_head: int, dropout: float):
        super().__init__()
        assert d % n_head == 0, f"width {d} not divisible by {n_head} heads"
        self.n_head = n_head
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)
        self.dropout = dropout
        self.resid_drop = nn.Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        b, n, d = x.shape
        q, k, v = self.qkv(x).view(b, n, 3, self.n_head, d // self.n_head).permute(2, 0, 3, 1, 4)
        y = F.scaled_dot_product_attention(
            q, k, v, dropout_p=self.dropout if self.training else 0.0
        )  # (B, nh, n, d/nh)
        return self.resid_drop(self.proj(y.transpose(1, 2).reshape(b, n, d)))


class Block(nn.Module):
    """Pre-LN transformer block: x + attn(LN(x)), then x + MLP(LN(x))."""

    def __init__(self, d: int, n_head: int, block_exp: int, dropout: float):
        super().__init__()
        self.ln1 = nn.LayerNorm(d)
        self.attn = SelfAttention(d, n_head, dropout)
        self.ln2 = nn.LayerNorm(d)
        self.mlp = nn.Sequential(
            nn.Linear(d, block_exp * d),
            nn.ReLU(True),
            nn.Linear(block_exp * d, d),
            nn.Dropout(dropout),
        )

    def forward(self, x: Tensor) -> Tensor:
        x = x + self.attn(self.ln1(x))
        return x + self.mlp(self.ln2(x))


class GPTFusion(nn.Module):
    """Fuse one stage: pool both maps to their anchor grids, mix all tokens, return residuals."""

    def __init__(self, c_img: int, c_lidar: int, cfg: TransFuserConfig):
        super().__init__()
        self.img_hw, self.lidar_hw = cfg.image_anchors, cfg.lidar_anchors
        n_tokens = self.img_hw[0] * self.img_hw[1] + self.lidar_hw[0] * self.lidar_hw[1]
        self.lidar_to_img = nn.Conv2d(c_lidar, c_img, 1)
        self.img_to_lidar = nn.Conv2d(c_img, c_lidar, 1)
        self.pos_emb = nn.Parameter(torch.zeros(1, n_tokens, c_img))
        self.drop = nn.Dropout(cfg.dropout)
        self.blocks = nn.Sequential(
            *[Block(c_img, cfg.n_head, cfg.block_exp, cfg.dropout) for _ in range(cfg.n_layer)]
        )
        self.ln_f = nn.LayerNorm(c_img)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.normal_(m.weight, 0.0, 0.02)
                nn.init.zeros_(m.bias)

    def forward(self, img: Tensor, lidar: Tensor) -> tuple[Tensor, Tensor]:
        b = img.shape[0]
        img_t = F.adaptive_avg_pool2d(img, self.img_hw)  # (B, Ci, 8, 32)
        lidar_t = self.lidar_to_img(F.adaptive_avg_pool2d(lidar, self.lidar_hw))  # (B, Ci, 8, 8)
        n_img = self.img_hw[0] * self.img_hw[1]
        x = torch.cat([img_t.flatten(2), lidar_t.flatten(2)], dim=2).transpose(1, 2)  # (B, n, Ci)
        x = self.ln_f(self.blocks(self.drop(x + self.pos_emb)))
        img_out = x[:, :n_img].transpose(1, 2).reshape(b, -1, *self.img_hw)
        lidar_out = self.img_to_lidar(x[:, n_img:].transpose(1, 2).reshape(b, -1, *self.lidar_hw))
        img_res = F.interpolate(img_out, img.shape[-2:], mode="bilinear", align_corners=False)
        lidar_res = F.interpolate(lidar_out, lidar.shape[-2:], mode="bilinear", align_corners=False)
        return img_res, lidar_res


class TransFuserEncoder(nn.Module):
    """features['camera'] (B, 3, Hc, Wc) in [0, 1], features['lidar'] (B, C_l, Hl, Wl)
    -> BEV map (B, 8 * lidar_width, Hl/32, Wl/32) (Hl/16, Wl/16 with ``lidar_last_stride=1``)."""

    def __init__(self, cfg: TransFuserConfig):
        super().__init__()
        self.cfg = cfg
        self.extent_m = cfg.extent_m
        self.image_encoder = ResNet(
            ResNetConfig(cfg.image_layers, cfg.image_width, cfg.camera_channels)
        )
        self.lidar_encoder = ResNet(
            ResNetConfig(
                cfg.lidar_layers,
                cfg.lidar_width,
                cfg.lidar_channels,
                last_stride=cfg.lidar_last_stride,
            )
        )
        self.fusions = nn.ModuleList(
            GPTFusion(ci, cl, cfg)
            for ci, cl in zip(self.image_encoder.channels, self.lidar_encoder.channels)
        )
        self.out_channels = self.lidar_encoder.channels[-1]
        self.register_buffer("image_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), False)
        self.register_buffer("image_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), False)

    def forward(self, features: dict[str, Tensor]) -> Tensor:
        img, lidar = features["camera"], features["lidar"]
        if self.cfg.normalize_image and img.shape[1] == 3:
            img = (img - self.image_mean) / self.image_std
        img = self.image_encoder.stem(img)  # (B, wi, Hc/4, Wc/4)
        lidar = self.lidar_encoder.stem(lidar)  # (B, wl, Hl/4, Wl/4)
        stages = zip(self.image_encoder.stages, self.lidar_encoder.stages, self.fusions)
        for img_stage, lidar_stage, fusion in stages:
            img, lidar = img_stage(img), lidar_stage(lidar)
            img_res, lidar_res = fusion(img, lidar)
            img, lidar = img + img_res, lidar + lidar_res
        return lidar  # (B, 8 wl, Hl/32, Wl/32) or /16; the image branch output is not used
