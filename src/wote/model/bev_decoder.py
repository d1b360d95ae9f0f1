"""BEV semantic decoder (paper Sec. 3.4, "Supervision of BEV States").

Decodes a BEV state (current B_t or a predicted future B_{t+k}) into semantic logits
(B, L, H, W), L = 8 classes (background, road, walkways, centerline, static objects, vehicles,
pedestrians, ego), on the target grid of pdm_spec.md §10: 128 x 256 at 0.25 m, rows x in [0, 32) m,
columns y in [-32, 32) m. The layers follow wote_spec.md §7.1: 1x1 conv c -> 2c, 1x1 conv to the
hidden width, bilinear x2 + 3x3 conv, bilinear to the intermediate size + 3x3 conv, 3x3 conv, 1x1
conv to L, bilinear to the output size. The same weights decode current and future states.

Fix of wote_spec.md §12.1 item 10 (``crop_to_target``, default on): the authors stretch the whole
feature extent (x in [-32, 32] m) onto the front-only target (x in [0, 32) m). Here the intermediate
map, which covers the encoder's extent, is cropped to the target extent before the head, so every
output pixel is decoded from features at its own location. With ``crop_to_target=False`` the map is
stretched as the authors do.

``upsample = "learned"`` (not the authors'): the authors' decoder interpolates the 8 x 8 token grid
bilinearly, so at the CPU preset's 16 x 16 intermediate map a pixel is 4 m, larger than a car's
width, and the decoder of that preset draws road and background only (vehicle, pedestrian and ego
IoU 0.00 on the current map as on the futures, issue 13). The learned mode crops the token grid to
the target extent (plus one token of context), then doubles the resolution with transposed
convolutions (stride 2, each followed by a 3 x 3 convolution) until a pixel is no larger than a
target pixel, so each token decodes its own sharp patch; then crops exactly to the target.

``fine.channels > 0`` (not the authors', issue 13): the head also reads a fine map of the current
scene at the target resolution, moved under a future state by a flow decoded from that state's
tokens, and the ego box the state was imagined for (:mod:`wote.model.fine_bev`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from wote.model.backbones import BEVEncoderConfig
from wote.model.bev_motion import flow_pixels
from wote.model.fine_bev import FineBEVConfig, FineHead, FinePerception, widened_extent
from wote.model.layers import crop_slices, tokens_to_grid


@dataclass(frozen=True)
class BEVDecoderConfig:
    num_classes: int = 8
    output_size: tuple[int, int] = (128, 256)  # (H, W) of the semantic target
    hidden: int = 64
    intermediate_size: tuple[int, int] = (64, 64)  # over the encoder's extent
    crop_to_target: bool = True
    target_extent_m: tuple[float, float, float, float] = (0.0, 32.0, -32.0, 32.0)
    upsample: str = "bilinear"  # "bilinear" (the authors') | "learned" (transposed convolutions)
    fine: FineBEVConfig = field(default_factory=FineBEVConfig)  # off by default (fine_bev.py)

    def __post_init__(self) -> None:
        if self.upsample not in ("bilinear", "learned"):
            raise ValueError(f"bev_decoder.upsample: {self.upsample!r} not bilinear | learned")


def token_window(
    tokens_hw: tuple[int, int],
    extent: tuple[float, ...],
    target: tuple[float, ...],
    margin: int = 1,
) -> tuple[tuple[slice, slice], tuple[float, float, float, float]]:
    """The token rows / columns that cover ``target`` plus ``margin`` tokens of context (inside
    the grid), and the metric extent (x0, x1, y0, y1) of that window."""
    crop_slices(tokens_hw, extent, target)  # raises if the target is not inside the extent
    slices, window = [], []
    for axis, n in enumerate(tokens_hw):
        lo, hi = extent[2 * axis], extent[2 * axis + 1]
        cell = (hi - lo) / n
        a = max(math.floor((target[2 * axis] - lo) / cell + 1e-9) - margin, 0)
        b = min(math.ceil((target[2 * axis + 1] - lo) / cell - 1e-9) + margin, n)
        slices.append(slice(a, b))
        window += [lo + a * cell, lo + b * cell]
    return (slices[0], slices[1]), (window[0], window[1], window[2], window[3])


def upsample_stages(cell_m: float, pixel_m: float) -> int:
    """How many resolution doublings take a token cell of ``cell_m`` to <= ``pixel_m``."""
    return max(math.ceil(math.log2(cell_m / pixel_m) - 1e-9), 0)


class LearnedUpsampler(nn.Module):
    """Token grid (B, c, h, w) over ``extent_m`` -> features (B, hid, H_t, W_t) over ``target_m``
    at ``output_size`` or finer: the :func:`token_window` crop, then ``stages`` x (ConvTranspose
    2x2 stride 2 + ReLU + 3x3 conv + ReLU), widths halving from c / 2 down to ``hid``, enough
    stages that a cell is no larger than a target pixel, then the exact crop to the target."""

    def __init__(
        self,
        d_model: int,
        hid: int,
        tokens_hw: tuple[int, int],
        extent_m: tuple[float, float, float, float],
        target_m: tuple[float, float, float, float],
        output_size: tuple[int, int],
    ):
        super().__init__()
        self.window, window_m = token_window(tokens_hw, extent_m, target_m)
        cell_m = max(  # the coarser axis sets the doublings
            (extent_m[1] - extent_m[0]) / tokens_hw[0],
            (extent_m[3] - extent_m[2]) / tokens_hw[1],
        )
        pixel_m = min(
            (target_m[1] - target_m[0]) / output_size[0],
            (target_m[3] - target_m[2]) / output_size[1],
        )
        stages = upsample_stages(cell_m, pixel_m)
        layers: list[nn.Module] = []
        width = d_model
        for i in range(stages):
            out = max(hid, d_model >> (i + 1))
            layers += [
                nn.ConvTranspose2d(width, out, 2, stride=2),
                nn.ReLU(True),
                nn.Conv2d(out, out, 3, 1, 1),
                nn.ReLU(True),
            ]
            width = out
        layers.append(nn.Conv2d(width, hid, 1))
        self.layers = nn.Sequential(*layers)
        size = tuple((w.stop - w.start) << stages for w in self.window)
        self.crop = crop_slices(size, window_m, target_m)

    def forward(self, grid: Tensor) -> Tensor:
        x = self.layers(grid[:, :, self.window[0], self.window[1]])
        return x[:, :, self.crop[0], self.crop[1]]


class BEVSemanticDecoder(nn.Module):
    """BEV tokens (B, h*w, c) -> semantic logits (B, L, H, W) (``cfg.upsample``: bilinear as
    the authors, or learned)."""

    def __init__(
        self,
        cfg: BEVDecoderConfig,
        d_model: int,
        tokens_hw: tuple[int, int],
        extent_m: tuple[float, float, float, float],
    ):
        super().__init__()
        self.cfg, self.tokens_hw, hid = cfg, tokens_hw, cfg.hidden
        self.learned: LearnedUpsampler | None = None
        if cfg.upsample == "learned":
            self.learned = LearnedUpsampler(
                d_model, hid, tokens_hw, extent_m, cfg.target_extent_m, cfg.output_size
            )
        else:
            self.crop = (
                crop_slices(cfg.intermediate_size, extent_m, cfg.target_extent_m)
                if cfg.crop_to_target
                else (slice(None), slice(None))
            )
            self.bev_upscale = nn.Conv2d(d_model, 2 * d_model, 1)
            self.reduce = nn.Sequential(nn.Conv2d(2 * d_model, hid, 1), nn.ReLU(True))
            self.up1 = nn.Sequential(nn.Conv2d(hid, hid, 3, 1, 1), nn.ReLU(True))
            self.up2 = nn.Sequential(nn.Conv2d(hid, hid, 3, 1, 1), nn.ReLU(True))
        self.fine: FineHead | None = None
        if cfg.fine.enabled:
            self.fine = FineHead(cfg.fine, hid, cfg.target_extent_m, cfg.num_classes)
        c_head = hid + cfg.fine.head_channels(cfg.num_classes)
        self.head = nn.Sequential(
            nn.Conv2d(c_head, hid, 3, 1, 1), nn.ReLU(True), nn.Conv2d(hid, cfg.num_classes, 1)
        )

    def forward(
        self,
        tokens: Tensor,
        fine: Tensor | None = None,
        ego_corners: Tensor | None = None,
        future: bool = False,
    ) -> Tensor:
        """tokens (M, h*w, c); with ``cfg.fine``: the fine map (B, C_f, H, W) of the B current
        scenes (M = B x R, scene-major), the ego boxes (M, 4, 2) the states were imagined for
        (``future``) -> (M, L, H, W)."""
        return self.decode(tokens, fine, ego_corners, future)[0]

    def decode(
        self,
        tokens: Tensor,
        fine: Tensor | None = None,
        ego_corners: Tensor | None = None,
        future: bool = False,
        prior: Tensor | None = None,
        current: Tensor | None = None,
    ) -> tuple[Tensor, Tensor | None]:
        """:meth:`forward` and the fine path's flow (M, 2, H, W) in pixels (d_row, d_col) where
        it has one (futures with ``fine.flow``), else None. ``prior`` (M, 2, H, W) pixels: the
        forward flow's prior (``fine.flow_prior``); ``current`` (B, L, H, W): the current map's
        class probabilities (``fine.move_classes``)."""
        x = self.features(tokens)  # (M, hid, h_t, w_t) over the target extent
        flow = None
        if self.fine is not None:
            if fine is None:
                raise ValueError("bev_decoder.fine is on: the decoder needs the fine map")
            x = self.resize(x)
            extra, flow = self.fine(x, fine, ego_corners, future, prior, current)
            logits = self.head(torch.cat([x, extra], dim=1))
            if future and self.cfg.fine.residual:  # the head draws the moved map's correction
                logits = logits + self.fine.log_prior(extra)
        else:
            logits = self.head(x)
        return self.resize(logits), None if flow is None else flow_pixels(flow)

    def resize(self, x: Tensor) -> Tensor:
        if tuple(x.shape[-2:]) == tuple(self.cfg.output_size):
            return x
        return F.interpolate(x, self.cfg.output_size, mode="bilinear", align_corners=False)

    def features(self, tokens: Tensor) -> Tensor:
        """Tokens (M, h*w, c) -> upsampled features (M, hid, h_t, w_t) over the target extent."""
        grid = tokens_to_grid(tokens, self.tokens_hw)
        if self.learned is not None:
            return self.learned(grid)
        x = self.reduce(self.bev_upscale(grid))  # (M, hid, h, w)
        x = self.up1(F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False))
        x = F.interpolate(x, self.cfg.intermediate_size, mode="bilinear", align_corners=False)
        x = self.up2(x)  # (M, hid, *intermediate_size) over the encoder extent
        return x[:, :, self.crop[0], self.crop[1]]


def build_fine_perception(encoder: BEVEncoderConfig, decoder: BEVDecoderConfig) -> FinePerception:
    """The fine path of ``decoder.fine`` over the input of ``encoder`` (the LiDAR histogram over
    the encoder's extent, or the privileged raster, drawn as wide as the fine map)."""
    key, in_channels = {
        "transfuser": ("lidar", encoder.transfuser.lidar_channels),
        "lidar": ("lidar", encoder.lidar.lidar_channels),
        "bev_raster": ("bev_raster", encoder.bev_raster.in_channels),
    }[encoder.kind]
    target, size = decoder.target_extent_m, decoder.output_size
    source_m = encoder.extent_m
    if key == "bev_raster":  # drawn as wide as the fine map (wote.features.inputs)
        source_m = widened_extent(target, size, decoder.fine.margin_px)
    return FinePerception(decoder.fine, key, in_channels, source_m, target, size)
