"""The analytic world model: a reference for the learned one (issue 13).

In place of imagining B_{t+k} with a transformer (Eq. 2-3), the future state of trajectory i is
*encoded* from a BEV raster drawn without learning: the map and a constant-velocity forecast of
the objects seen in the past frames (``base``, computed from the observation by
:mod:`wote.features.analytic`) with the ego box where the simulator takes the ego tracking
trajectory i (``ego_corners``). The same reward model then scores [B_t, S_1, ..., S_K]. Whatever
WoTE gains over it needs a *learned* world model.

    raster_k^i = onehot(base_k) with channel EGO = box(ego_corners_k^i)      (L, H, W)
    S_k^i      = FutureRasterEncoder(raster_k^i)  on the token cells the raster covers, 0 elsewhere
    S_k^i     += splat(a_t^i, ego centre k)        (as the learned world model splats its action)

The encoder's first convolution is linear in its input, so it runs on the shared base once per
sample and time and on the ego mask (one channel) once per trajectory: exactly the convolution of
the full raster, at a fraction of the cost. The ego is a channel of its own, so an ego box over a
vehicle keeps both (the target map paints the ego over it).

Shape letters: B batch, M trajectories per sample, K future times, L classes, H/W raster, c width.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from wote.model.layers import box_masks, crop_slices, grid_to_tokens
from wote.model.world_model import WorldModelConfig, splat_tokens

EGO_CLASS = 7  # BevClass.EGO


class FutureRasterEncoder(nn.Module):
    """Future rasters -> tokens on the cells of the (h, w) grid that the raster covers.

    base (B, K, H, W) labels, ego masks (B, M, K, H, W) -> (B*M, K, h*w, c)."""

    def __init__(
        self,
        num_classes: int,
        d_model: int,
        tokens_hw: tuple[int, int],
        extent_m: tuple[float, float, float, float],
        target_extent_m: tuple[float, float, float, float],
    ):
        super().__init__()
        self.num_classes, self.tokens_hw = num_classes, tokens_hw
        self.rows, self.cols = crop_slices(tokens_hw, extent_m, target_extent_m)
        hid = d_model // 2
        self.patch = nn.Conv2d(num_classes, hid, 4, 4)  # linear: split into base + ego below
        self.conv = nn.Sequential(nn.ReLU(True), nn.Conv2d(hid, d_model, 3, 2, 1), nn.ReLU(True))
        self.proj = nn.Conv2d(d_model, d_model, 1)

    def forward(self, base: Tensor, ego: Tensor) -> Tensor:
        b, m, k = ego.shape[:3]
        onehot = F.one_hot(base.long(), self.num_classes).permute(0, 1, 4, 2, 3).float()
        onehot[:, :, EGO_CLASS] = 0.0  # the ego comes from the masks
        x_base = self.patch(onehot.flatten(0, 1))  # (B*K, hid, H/4, W/4), bias included
        w_ego = self.patch.weight[:, EGO_CLASS : EGO_CLASS + 1]  # (hid, 1, 4, 4)
        x_ego = F.conv2d(ego.flatten(0, 2)[:, None].float(), w_ego, stride=4)  # (B*M*K, hid, ...)
        x_base = x_base.view(b, 1, k, *x_base.shape[1:])
        x = (x_ego.view(b, m, k, *x_ego.shape[1:]) + x_base).flatten(0, 2)  # (B*M*K, hid, ...)
        rows, cols = self.rows.stop - self.rows.start, self.cols.stop - self.cols.start
        x = self.proj(F.adaptive_avg_pool2d(self.conv(x), (rows, cols)))  # (B*M*K, c, r, c')
        grid = x.new_zeros(x.shape[0], x.shape[1], *self.tokens_hw)
        grid[:, :, self.rows, self.cols] = x
        return grid_to_tokens(grid).view(b * m, k, -1, x.shape[1])  # (B*M, K, hw, c)


class AnalyticWorldModel(nn.Module):
    """bev (B*M, hw, c), action (B*M, c), base (B, K, H, W), ego_corners (B*M, K, 4, 2)
    -> states [B_t, S_1, ..., S_K] each (B*M, hw, c) and actions [a_t] * (K + 1)."""

    def __init__(
        self,
        cfg: WorldModelConfig,
        d_model: int,
        tokens_hw: tuple[int, int],
        extent_m: tuple[float, float, float, float],
        target_extent_m: tuple[float, float, float, float],
        num_classes: int = 8,
    ):
        super().__init__()
        self.cfg, self.tokens_hw, self.extent_m = cfg, tokens_hw, extent_m
        self.target_extent_m = target_extent_m
        self.encoder = FutureRasterEncoder(
            num_classes, d_model, tokens_hw, extent_m, target_extent_m
        )
        self.pos_embedding = nn.Parameter(torch.randn(tokens_hw[0] * tokens_hw[1], d_model) * 0.02)

    def splat(self, bev: Tensor, action: Tensor, xy: Tensor) -> Tensor:
        if not self.cfg.ego_splat:
            return bev
        return splat_tokens(bev, action, xy, self.tokens_hw, self.extent_m)

    def forward(
        self, bev: Tensor, action: Tensor, base: Tensor, ego_corners: Tensor
    ) -> tuple[list[Tensor], list[Tensor]]:
        bm, k = ego_corners.shape[:2]
        b = base.shape[0]
        if base.shape[1] != k or k != self.cfg.num_steps:
            raise ValueError(
                f"analytic world model: base has {base.shape[1]} times, ego_corners {k}, "
                f"num_steps {self.cfg.num_steps}"
            )
        masks = box_masks(ego_corners.flatten(0, 1), tuple(base.shape[-2:]), self.target_extent_m)
        futures = self.encoder(base, masks.view(b, bm // b, k, *base.shape[-2:]))
        origin = bev.new_zeros(bm, 2)
        states, actions = [self.splat(bev, action, origin)], [action]
        centre = ego_corners.mean(2)  # (B*M, K, 2)
        for j in range(k):
            state = futures[:, j] + self.pos_embedding
            states.append(self.splat(state, action, centre[:, j]))
            actions.append(action)
        return states, actions
