"""A fine BEV path for the semantic decoder (issue 13, item 3; not in the paper).

The BEV state is an 8 x 8 grid of 8 m tokens; a car is 2 m x 4.5 m. Measured on the CPU preset,
the decoder then draws its own input's vehicles at IoU 0.12 to 0.20 even when the input is the
exact map (privileged raster), and the ego's future box at 0.2 to 0.3 though the model is told
where it is. The fine path gives the decoder what the tokens cannot hold, at the target's
resolution, and leaves the tokens, the world model and the reward model as they are (the
tensor operations that move a map, :func:`warp`, :func:`splat` and the residual's
:func:`moved_log_prior`, are in :mod:`wote.model.bev_motion`):

- ``FinePerception``: the encoder's own input (the LiDAR histogram, or the privileged raster)
  cropped to the target extent and resampled to the target grid, through three 3 x 3 convolutions
  (the third dilated) -> (B, C_f, H, W). It describes the current scene only.
- ``warp`` (``flow``): for a future state the decoder predicts a flow field from the state's
  upsampled tokens (zero-initialised, so it starts as the identity) and samples the fine map where
  the flow points back to. Only the imagined tokens can say what moves where, so a vehicle drawn
  away from its current place is the world model's imagination; ``flow = False`` or a zeroed flow
  head leaves the current scene in place (the "nothing moves" reading of the same decoder).
  Learned through the sampling alone the flow stays near zero; ``loss.future_flow_weight``
  supervises it with the logged objects' motion (:mod:`wote.labels.future_flow`).
- ``motion = "forward"``: the flow lives on the current pixels instead, is read from the
  imagined tokens *and* the fine map (which shows where each vehicle is now and, with two sweeps
  or frames, how it moves), and :func:`splat` moves every current pixel to where it goes. A
  backward flow has to be predicted where a car *will* be, which the tokens do not localise;
  supervised, it stays at the median motion, zero.
  The fine map is sampled with blurred copies beside it (``pools``: average pooling windows, 4
  and 16 pixels by default), so the flow gets a gradient from content up to half the largest
  window away, not only from the next pixel; ``flow_cell_px`` > 1 averages the flow over blocks
  of that many pixels, so each block's motion is learned from all its pixels' gradients.
- ``flow_prior = "constant_velocity"`` (forward motion only): the flow is the analytic world
  model's constant-velocity forecast of the objects seen in the past frames
  (``features['analytic_flow']``, :func:`wote.features.analytic.analytic_flow`) plus the learned
  flow, which starts at zero and so learns the correction. Supervised forward without it, the
  flow learns about a sixth of the vehicles' motion in 8 CPU epochs; the prior gives the rest
  from the observation, so the learning goes where constant velocity is wrong. The prior reads
  the observation's object tracks, as the analytic world model does: with the LiDAR encoder the
  agent is then no longer sensor-only. With a prior, :func:`zero_flow` leaves the prior
  ("constant velocity", not "nothing moves").
- ``move_classes``: the decoder's own current map (class probabilities, detached) is moved along
  the same flow as the fine map and given to the head as L more channels (zeros for the current
  map). Moving features adds a car's features to the road's under it, a mix the head never sees
  at t0, and a raster head that draws the t0 vehicles at IoU 0.89 drew the moved ones at a
  fraction of what the motion put in place; moved classes are what the head already knows how to
  draw, and a wrong flow now costs the future's class loss directly.
- ``residual`` (needs ``move_classes``): a future's logits are the head's plus the log of the
  moved current map (a landed object hides the road under it, as the targets draw objects over
  the map; the ego class is left out, as the ego moves by its box, not by the flow; renormalised
  per pixel), scaled by one learned weight that starts at 1. The head then draws the
  correction to the moved map, not the whole future: drawn by the head, the moved raster map
  scored vehicle IoU 0.29 at 2 s against 0.44 for the moved map itself. A pixel nothing lands on
  adds the same to every class, so the head alone decides there. Measured, it did not help:
  vehicles 0.25 (raster) and 0.16 (LiDAR) at 2 s against 0.29 and 0.18 without it, and the
  LiDAR run's ego fell from 0.83 to 0.66 by the argmax; drawn with ``loss.bev_decode_tau = 0.5``
  (:func:`wote.model.losses.decode_bev`) it is 0.88, level with the run without the residual
  (``benchmarks/RESULTS.md``).
- ``margin_px`` (forward motion only): the fine map covers the target grid plus that many of its
  pixels on the x_min, x_max, y_min, y_max sides, so that a car off the target that moves onto it
  by a future time is on the map to be moved; the moved map is cropped to the target. The token
  features, the ego box and the moved classes are zero on the margin. The LiDAR covers 32 m behind
  the target; the privileged raster (and the constant-velocity prior) are then drawn that much
  wider (``wote.features.inputs``), and the raster encoder reads the target part only
  (:func:`narrowed`). The splat of the exact t0 vehicles along the prior reaches vehicle IoU 0.46
  at 2 s from the target, 0.50 from 32 m behind it and 0.57 from 32 m on every side
  (``benchmarks/splat_ceiling.py``).
- ``ego_box``: the ego box at the pose the world model is given (``world_model.ego_pose =
  simulated``), rasterised on the target grid as one more input channel. The token splat puts the
  action at that pose with 8 m cells; this is the same information at 0.5 m. The current map gets
  an empty channel (its ego is where it always is, and the tokens draw it).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from wote.features.bev import BevClass
from wote.labels.future_flow import MOTIONS
from wote.model.bev_motion import (
    flow_pixels,
    moved_log_prior,
    normalised_flow,
    splat,
    warp,
    with_blurred,
)
from wote.model.layers import box_masks, crop_slices

FLOW_PRIORS = ("none", "constant_velocity")


@dataclass(frozen=True)
class FineBEVConfig:
    channels: int = 0  # width of the fine path; 0: off (the authors' decoder)
    flow: bool = True  # futures: sample the fine map along a flow decoded from the tokens
    ego_box: bool = True  # futures: the given ego box as an input channel (needs ego corners)
    pools: tuple[int, ...] = (4, 16)  # windows (pixels) of the blurred copies the flow samples
    flow_cell_px: int = 1  # the flow is constant over blocks of this many pixels (1: per pixel)
    # "backward": the flow lives on the future's pixels and samples the current scene there;
    # "forward": it lives on the current pixels, is read from the tokens and the fine map, and
    # moves (splats) each current pixel to where it goes
    motion: str = "backward"
    # "none" | "constant_velocity": the forward flow starts from the observed objects'
    # constant-velocity motion (features['analytic_flow']) and learns the correction
    flow_prior: str = "none"
    # futures: the current map's class probabilities moved along the flow, as head input
    move_classes: bool = False
    # futures: logits = head + log(moved current map), the head draws the correction
    residual: bool = False
    # pixels the fine map extends past the target on the x_min, x_max, y_min, y_max sides
    margin_px: tuple[int, int, int, int] = (0, 0, 0, 0)

    def __post_init__(self) -> None:
        if self.flow_cell_px < 1 or any(p < 2 for p in self.pools):
            raise ValueError(
                f"bev_decoder.fine: flow_cell_px={self.flow_cell_px} must be >= 1 and "
                f"pools={self.pools} >= 2"
            )
        if self.motion not in MOTIONS:
            raise ValueError(f"bev_decoder.fine.motion: {self.motion!r} not in {MOTIONS}")
        if self.flow_prior not in FLOW_PRIORS:
            raise ValueError(
                f"bev_decoder.fine.flow_prior: {self.flow_prior!r} not in {FLOW_PRIORS}"
            )
        if self.flow_prior != "none" and not (self.flow and self.motion == "forward"):
            raise ValueError(
                f"bev_decoder.fine.flow_prior={self.flow_prior!r} is a forward flow: needs "
                f"fine.flow and fine.motion=forward (got flow={self.flow}, motion={self.motion!r})"
            )

        if len(self.margin_px) != 4 or min(self.margin_px) < 0:
            raise ValueError(
                f"bev_decoder.fine.margin_px: {self.margin_px} must be 4 pixel counts >= 0"
            )
        if any(self.margin_px) and not (self.flow and self.motion == "forward"):
            raise ValueError(
                f"bev_decoder.fine.margin_px={self.margin_px} widens the map a forward flow "
                f"moves: needs fine.flow and fine.motion=forward (got motion={self.motion!r})"
            )
        if self.move_classes and not self.flow:
            raise ValueError("bev_decoder.fine.move_classes moves the current map: needs fine.flow")
        if self.residual and not self.move_classes:
            raise ValueError(
                "bev_decoder.fine.residual adds the moved current map: needs move_classes"
            )

    @property
    def enabled(self) -> bool:
        return self.channels > 0

    def head_channels(self, num_classes: int) -> int:
        """Channels the fine path adds in front of the decoder's head (L = ``num_classes``)."""
        if not self.enabled:
            return 0
        moved = num_classes if self.move_classes else 0
        return self.map_channels + moved + int(self.ego_box)

    @property
    def map_channels(self) -> int:
        """Channels of the fine map the head is given: the map, and its blurred copies with a
        flow (the first of the head's extra inputs, before the moved classes and the ego box)."""
        return self.channels * (1 + len(self.pools) if self.flow else 1)


def conv_bn(c_in: int, c_out: int, dilation: int = 1) -> list[nn.Module]:
    return [
        nn.Conv2d(c_in, c_out, 3, 1, dilation, dilation=dilation, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(True),
    ]


def widened_extent(
    target_m: tuple[float, ...], size: tuple[int, int], margin_px: tuple[int, ...]
) -> tuple[float, float, float, float]:
    """The extent (x0, x1, y0, y1) of the ``size`` grid over ``target_m`` widened by
    ``margin_px`` of its pixels on the x_min, x_max, y_min and y_max sides."""
    x0, x1, y0, y1 = target_m
    px, py = (x1 - x0) / size[0], (y1 - y0) / size[1]
    m = margin_px
    return (x0 - m[0] * px, x1 + m[1] * px, y0 - m[2] * py, y1 + m[3] * py)


def widened_size(size: tuple[int, ...], margin_px: tuple[int, ...]) -> tuple[int, int]:
    return (size[0] + margin_px[0] + margin_px[1], size[1] + margin_px[2] + margin_px[3])


def narrowed(x: Tensor, margin_px: tuple[int, ...]) -> Tensor:
    """(..., H + m0 + m1, W + m2 + m3) -> the (..., H, W) inside the margins."""
    h, w = x.shape[-2] - margin_px[1], x.shape[-1] - margin_px[3]
    return x[..., margin_px[0] : h, margin_px[2] : w]


def widen(x: Tensor, margin_px: tuple[int, ...]) -> Tensor:
    """(..., H, W) -> (..., H + m0 + m1, W + m2 + m3), zeros on the margins."""
    m = margin_px
    return F.pad(x, (m[2], m[3], m[0], m[1])) if any(m) else x


class FinePerception(nn.Module):
    """features[key] (B, C_in, H_in, W_in) over ``source_m`` -> (B, C_f, H', W') over
    ``target_m`` widened by ``cfg.margin_px`` on the ``output_size`` grid widened as much (crop,
    then bilinear resampling where the sizes differ)."""

    def __init__(
        self,
        cfg: FineBEVConfig,
        key: str,
        in_channels: int,
        source_m: tuple[float, float, float, float],
        target_m: tuple[float, float, float, float],
        output_size: tuple[int, int],
    ):
        super().__init__()
        self.key, self.source_m = key, source_m
        self.target_m = widened_extent(target_m, output_size, cfg.margin_px)
        self.output_size = widened_size(output_size, cfg.margin_px)
        (x0, x1, y0, y1), (s0, s1, t0, t1) = self.target_m, source_m
        if x0 < s0 - 1e-6 or x1 > s1 + 1e-6 or y0 < t0 - 1e-6 or y1 > t1 + 1e-6:
            raise ValueError(
                f"bev_decoder.fine.margin_px={cfg.margin_px}: the fine map {self.target_m} "
                f"reaches past features[{key!r}], which covers {source_m}"
            )
        c = cfg.channels
        self.net = nn.Sequential(*conv_bn(in_channels, c), *conv_bn(c, c), *conv_bn(c, c, 2))

    def forward(self, features: dict[str, Tensor]) -> Tensor:
        x = features[self.key].float()
        rows, cols = crop_slices(tuple(x.shape[-2:]), self.source_m, self.target_m)
        x = x[:, :, rows, cols]
        if tuple(x.shape[-2:]) != tuple(self.output_size):
            x = F.interpolate(x, self.output_size, mode="bilinear", align_corners=False)
        return self.net(x)


def ego_box_channel(corners: Tensor | None, like: Tensor, target_m: tuple[float, ...]) -> Tensor:
    """Ego boxes (M, 4, 2) -> their masks (M, 1, H, W) on the grid and in the dtype of ``like``
    (M, C, H, W); None: zeros."""
    m, size = like.shape[0], tuple(like.shape[-2:])
    if corners is None:
        return like.new_zeros(m, 1, *size)
    return box_masks(corners.to(like.dtype), size, target_m)[:, None].to(like.dtype)


class FineHead(nn.Module):
    """The decoder's fine inputs: upsampled token features x (M, hid, H, W), the fine map
    (B, C_f, H, W) of the B scenes, M = B x R maps per scene in order (scene-major), and
    optionally ego boxes (M, 4, 2) -> (M, head_channels, H, W)."""

    def __init__(self, cfg: FineBEVConfig, hid: int, target_m: tuple[float, ...], num_classes: int):
        super().__init__()
        self.cfg, self.target_m, self.num_classes = cfg, target_m, num_classes
        self.flow: nn.Conv2d | None = None
        if cfg.flow:
            reads = hid + (cfg.channels if cfg.motion == "forward" else 0)
            self.flow = nn.Conv2d(reads, 2, 3, 1, 1)
            self.zero_flow()
        self.residual_scale: nn.Parameter | None = None
        if cfg.residual:
            if num_classes != len(BevClass):
                raise ValueError(
                    f"bev_decoder.fine.residual reads the {len(BevClass)} BEV classes "
                    f"(wote.features.bev.BevClass), got num_classes={num_classes}"
                )
            self.residual_scale = nn.Parameter(torch.ones(()))

    def zero_flow(self) -> None:
        """The identity warp: the flow head's weights and bias to zero (its initial state)."""
        if self.flow is not None:
            nn.init.zeros_(self.flow.weight)
            nn.init.zeros_(self.flow.bias)

    def forward(
        self,
        x: Tensor,
        fine: Tensor,
        ego_corners: Tensor | None,
        future: bool,
        prior: Tensor | None = None,
        current: Tensor | None = None,
    ) -> tuple[Tensor, Tensor | None]:
        """-> the head's extra inputs (M, head_channels, H, W) and, for futures with a flow, the
        flow (M, 2, H, W) in normalised grid units (see :func:`warp`). ``prior`` (M, 2, H, W):
        the forward flow's prior in pixels (d_row, d_col), needed with ``cfg.flow_prior``;
        ``current`` (B, L, H, W): the current map's class probabilities, needed for futures with
        ``cfg.move_classes``."""
        source = with_blurred(fine, self.cfg.pools) if self.flow is not None else fine
        repeats, rest = divmod(x.shape[0], fine.shape[0])  # blurred once per scene, then shared
        if rest:
            raise ValueError(f"fine path: {x.shape[0]} maps for {fine.shape[0]} scenes")
        margin = self.cfg.margin_px
        if self.cfg.move_classes:
            if not future:  # the current map is what is being drawn
                current = x.new_zeros(fine.shape[0], self.num_classes, *x.shape[-2:])
            elif current is None:
                raise ValueError(
                    "bev_decoder.fine.move_classes: the decoder needs the current map's classes"
                )
            source = torch.cat([source, widen(current.to(source.dtype), margin)], dim=1)
        source = source.repeat_interleave(repeats, dim=0) if repeats > 1 else source
        flow = None
        if future and self.flow is not None and self.cfg.motion == "forward":
            now = source[:, : fine.shape[1]]  # the fine map itself, before its blurred copies
            flow = self.flow_field(torch.cat([widen(x, margin), now], dim=1))
            if self.cfg.flow_prior != "none":
                if prior is None:
                    raise ValueError(
                        f"bev_decoder.fine.flow_prior={self.cfg.flow_prior!r}: the decoder "
                        "needs the prior flow (features['analytic_flow'])"
                    )
                flow = flow + normalised_flow(prior.to(flow.dtype))
            source = narrowed(splat(source, flow), margin)
            if any(margin):  # the flow of the target's pixels, in the target grid's units
                flow = normalised_flow(narrowed(flow_pixels(flow), margin))
        elif future and self.flow is not None:  # backward: no margin (FineBEVConfig)
            flow = self.flow_field(x)
            source = warp(source, flow)
        else:  # the current map, or a future that is not moved: the target's part
            source = narrowed(source, margin)
        parts = [source]
        if self.cfg.ego_box:
            parts.append(ego_box_channel(ego_corners if future else None, x, self.target_m))
        return torch.cat(parts, dim=1), flow

    def moved_classes(self, extra: Tensor) -> Tensor:
        """The moved current map (M, L, H, W) inside the extra inputs :meth:`forward` returns
        (``cfg.move_classes``; zeros for the current map)."""
        start = self.cfg.map_channels
        return extra[:, start : start + self.num_classes]

    def log_prior(self, extra: Tensor) -> Tensor:
        """``cfg.residual``: what a future's logits add, from the extra inputs :meth:`forward`
        returns -> (M, L, H, W): the learned weight times :func:`moved_log_prior`. The moved map
        is detached here: through the log the flow's gradient is up to 1 / eps times the
        head's, and it wrecked the flow (val flow loss 19 to 27 after one epoch against 5 to
        7 without the residual); the flow learns from its own loss and the head's input."""
        return self.residual_scale * moved_log_prior(self.moved_classes(extra).detach())

    def flow_field(self, x: Tensor) -> Tensor:
        """The flow head's input (M, C, H, W) -> flow (M, 2, H, W), blockwise for
        flow_cell_px > 1."""
        flow, cell = self.flow(x), self.cfg.flow_cell_px
        if cell == 1:
            return flow
        coarse = F.avg_pool2d(flow, cell, stride=cell, ceil_mode=True)
        return F.interpolate(coarse, x.shape[-2:], mode="nearest")


def zero_flow(model: nn.Module) -> int:
    """Zero every fine-path flow head in ``model``, so each future reads the current scene in
    place (the "nothing moves" reading of a trained decoder); returns how many heads."""
    heads = [m for m in model.modules() if isinstance(m, FineHead) and m.flow is not None]
    for head in heads:
        head.zero_flow()
    return len(heads)
