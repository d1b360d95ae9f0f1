"""Small building blocks shared by the model files: MLPs, angle wrapping, token grids."""

from __future__ import annotations

import itertools
import math

import torch
from torch import Tensor, nn


def mlp(*dims: int, final_activation: bool = False) -> nn.Sequential:
    """Linear -> ReLU -> ... -> Linear over the given widths, e.g. ``mlp(24, 128, 256)``."""
    layers: list[nn.Module] = []
    for i, (d_in, d_out) in enumerate(itertools.pairwise(dims)):
        layers.append(nn.Linear(d_in, d_out))
        if i < len(dims) - 2 or final_activation:
            layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


def wrap_angle(angle: Tensor) -> Tensor:
    """Map angles (rad) to [-pi, pi)."""
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def tokens_to_grid(tokens: Tensor, hw: tuple[int, int]) -> Tensor:
    """(B, h*w, C) row-major tokens -> (B, C, h, w) map."""
    b, n, c = tokens.shape
    h, w = hw
    assert n == h * w, f"expected {h}*{w} tokens, got {n}"
    return tokens.transpose(1, 2).reshape(b, c, h, w)


def grid_to_tokens(grid: Tensor) -> Tensor:
    """(B, C, h, w) map -> (B, h*w, C) row-major tokens."""
    return grid.flatten(2).transpose(1, 2)


def transformer_encoder(
    d_model: int, n_head: int, d_ffn: int, n_layer: int, dropout: float
) -> nn.TransformerEncoder:
    """Post-LN, ReLU, batch-first ``nn.TransformerEncoder`` (the authors' setting)."""
    layer = nn.TransformerEncoderLayer(
        d_model, n_head, d_ffn, dropout, activation="relu", batch_first=True
    )
    return nn.TransformerEncoder(layer, n_layer, enable_nested_tensor=False)


def transformer_decoder(
    d_model: int, n_head: int, d_ffn: int, n_layer: int, dropout: float
) -> nn.TransformerDecoder:
    """Post-LN, ReLU, batch-first ``nn.TransformerDecoder``: self-attention over the queries,
    cross-attention to the memory, feed-forward."""
    layer = nn.TransformerDecoderLayer(
        d_model, n_head, d_ffn, dropout, activation="relu", batch_first=True
    )
    return nn.TransformerDecoder(layer, n_layer)


def trajectory_distance(trajectories: Tensor, target: Tensor) -> Tensor:
    """L2 distance in the flattened (T*3)-D pose space, as the authors use for the winner anchor
    and the imitation target (wote_spec.md §8.1-8.2): (B, N, T, 3), (B, T, 3) -> (B, N)."""
    diff = trajectories - target[:, None]
    return diff.flatten(2).norm(dim=-1)


def crop_slices(
    size: tuple[int, int], extent: tuple[float, ...], target: tuple[float, ...]
) -> tuple[slice, slice]:
    """Pixel slices of ``size`` (covering ``extent``) that cover ``target`` (x0, x1, y0, y1)."""
    out = []
    for axis, n in enumerate(size):
        lo, hi = extent[2 * axis], extent[2 * axis + 1]
        t_lo, t_hi = target[2 * axis], target[2 * axis + 1]
        if t_lo < lo or t_hi > hi:
            raise ValueError(
                f"BEV target extent {target} is not inside the encoder extent {extent}"
            )
        a = round((t_lo - lo) / (hi - lo) * n)
        b = round((t_hi - lo) / (hi - lo) * n)
        out.append(slice(a, max(b, a + 1)))
    return out[0], out[1]


def box_masks(corners: Tensor, size: tuple[int, int], extent_m: tuple[float, ...]) -> Tensor:
    """Boxes (M, 4, 2) (FL, RL, RR, FR corners, metres) -> masks (M, H, W) of the pixels whose
    centre is inside; rows follow x over [x0, x1), columns y over [y0, y1)."""
    h, w = size
    x0, x1, y0, y1 = extent_m
    xs = x0 + (torch.arange(h, device=corners.device, dtype=corners.dtype) + 0.5) * (x1 - x0) / h
    ys = y0 + (torch.arange(w, device=corners.device, dtype=corners.dtype) + 0.5) * (y1 - y0) / w
    centre = corners.mean(1)  # (M, 2)
    along = 0.5 * (corners[:, 0] + corners[:, 3] - corners[:, 1] - corners[:, 2])  # (M, 2)
    across = 0.5 * (corners[:, 0] + corners[:, 1] - corners[:, 2] - corners[:, 3])
    dx = xs[None, :, None] - centre[:, 0, None, None]  # (M, H, 1)
    dy = ys[None, None, :] - centre[:, 1, None, None]  # (M, 1, W)

    def within(axis: Tensor) -> Tensor:  # |d . axis| <= |axis|^2 / 2, d from the centre
        proj = dx * axis[:, 0, None, None] + dy * axis[:, 1, None, None]  # (M, H, W)
        return proj.abs() <= 0.5 * (axis**2).sum(-1)[:, None, None]

    return within(along) & within(across)
