"""Moving a BEV map along a flow (issue 13, item 3): the pure tensor operations of the fine path
(:mod:`wote.model.fine_bev`).

Flows are in normalised grid units (x: columns, y: rows, [-1, 1] across the map) as
``torch.nn.functional.grid_sample`` reads them; :func:`flow_pixels` and :func:`normalised_flow`
convert to and from pixels (d_row, d_col), the units of :func:`wote.labels.future_flow.future_flow`.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from wote.features.bev import BevClass

# the residual's moved map: an object that lands hides the road under it, as in the targets
# (objects are drawn over the map); the ego is left out (it moves by its box)
OBJECT_CLASSES = [int(c) for c in (BevClass.STATIC_OBJECT, BevClass.VEHICLE, BevClass.PEDESTRIAN)]
STUFF_CLASSES = [int(c) for c in (BevClass.BACKGROUND, BevClass.ROAD, BevClass.WALKWAY)]
STUFF_CLASSES.append(int(BevClass.CENTERLINE))


def with_blurred(fine: Tensor, pools: tuple[int, ...] = (4, 16)) -> Tensor:
    """(M, C, H, W) -> (M, C * (1 + len(pools)), H, W): the map and its average-pooled copies
    (window p, stride 1, same size), so that sampling it has a gradient p / 2 pixels away."""
    copies = [fine]
    for p in pools:  # a p x p box filter as two 1-D passes: 2p, not p^2, reads per pixel
        pad = (p // 2 - 1 + p % 2, p // 2, p // 2 - 1 + p % 2, p // 2)  # same size for any p
        x = F.avg_pool2d(F.pad(fine, pad, mode="replicate"), (p, 1), stride=1)
        copies.append(F.avg_pool2d(x, (1, p), stride=1))
    return torch.cat(copies, dim=1)


def warp(fine: Tensor, flow: Tensor) -> Tensor:
    """Sample fine (M, C, H, W) at each pixel's position plus flow (M, 2, H, W), in normalised
    grid units (x: columns, y: rows, [-1, 1] across the map; zeros outside)."""
    h, w = fine.shape[-2:]
    rows = torch.linspace(-1 + 1 / h, 1 - 1 / h, h, device=fine.device, dtype=fine.dtype)
    cols = torch.linspace(-1 + 1 / w, 1 - 1 / w, w, device=fine.device, dtype=fine.dtype)
    base = torch.stack(torch.meshgrid(cols, rows, indexing="xy"), dim=-1)  # (H, W, 2) as (x, y)
    grid = base[None] + flow.permute(0, 2, 3, 1)  # (M, H, W, 2)
    return F.grid_sample(fine, grid, mode="bilinear", padding_mode="zeros", align_corners=False)


def splat(source: Tensor, flow: Tensor) -> Tensor:
    """Move each pixel of source (M, C, H, W) to its position plus flow (M, 2, H, W), normalised
    grid units as :func:`warp`: bilinear splatting (each pixel spreads over the four pixels around
    its target) and the sum of what lands on a pixel, so that a car moved onto the road adds its
    features to the road's, which stays. Pixels nothing lands on are zero: the place a car left
    is empty, not the car again."""
    m, c, h, w = source.shape
    px = flow_pixels(flow)  # (M, 2, H, W) rows, cols
    rows = torch.arange(h, device=flow.device, dtype=flow.dtype)[:, None] + px[:, 0]
    cols = torch.arange(w, device=flow.device, dtype=flow.dtype)[None, :] + px[:, 1]
    r0, c0 = rows.floor(), cols.floor()
    out = source.new_zeros(m, c, h * w)
    values = source.reshape(m, c, h * w)
    for r, col in ((r0, c0), (r0 + 1, c0), (r0, c0 + 1), (r0 + 1, c0 + 1)):
        inside = (r >= 0) & (r < h) & (col >= 0) & (col < w)
        share = (1 - (rows - r).abs()) * (1 - (cols - col).abs()) * inside  # (M, H, W)
        index = (r.clamp(0, h - 1) * w + col.clamp(0, w - 1)).long().reshape(m, 1, h * w)
        share = share.reshape(m, 1, h * w)
        out = out.scatter_add(2, index.expand(-1, c, -1), values * share)
    return out.reshape(m, c, h, w)


def moved_log_prior(moved: Tensor, eps: float = 0.01) -> Tensor:
    """A moved current map (M, L, H, W) of the BEV classes -> log(q + eps): q is the map with the
    road under a landed object hidden and without its ego class, renormalised per pixel. eps
    bounds the log (and its gradient into the flow) where a class did not land; a pixel nothing
    landed on gets log(eps) for every class, the same for all."""
    objects = moved[:, OBJECT_CLASSES]
    cover = objects.sum(dim=1, keepdim=True).clamp(max=1.0)
    q = torch.cat([moved[:, STUFF_CLASSES] * (1 - cover), objects], dim=1)
    q = q / q.sum(dim=1, keepdim=True).clamp_min(1e-6)
    log_q = torch.full_like(moved, math.log(eps))  # the ego class: nothing lands
    log_q[:, STUFF_CLASSES + OBJECT_CLASSES] = (q + eps).log()
    return log_q


def flow_pixels(flow: Tensor) -> Tensor:
    """A flow (..., 2, H, W) in normalised grid units (x: columns, y: rows) -> pixels (d_row,
    d_col), the units of :func:`wote.labels.future_flow.future_flow`."""
    h, w = flow.shape[-2:]
    return torch.stack([flow[..., 1, :, :] * (h / 2), flow[..., 0, :, :] * (w / 2)], dim=-3)


def normalised_flow(pixels: Tensor) -> Tensor:
    """The inverse of :func:`flow_pixels`: pixels (..., 2, H, W) (d_row, d_col) -> normalised
    grid units (x: columns, y: rows)."""
    h, w = pixels.shape[-2:]
    return torch.stack([pixels[..., 1, :, :] * (2 / w), pixels[..., 0, :, :] * (2 / h)], dim=-3)
