"""Reward model (paper Sec. 3.3, Eq. 5) and the final reward (Eq. 4).

    r_i = RewardModel(B_all^i, a_all^i)                                                     (Eq. 5)
    B_all^i = cat([B_t, B_{t+1}^i, ..., B_{t+K}^i])        along channels, ((K+1) c, h, w)
    a_all^i = MLP(cat([a_t^i, a_{t+1}^i, ..., a_{t+K}^i]))  (c,)

2D convolutions (3x3 + BN + ReLU, twice) over B_all, global average pooling to B_pool (c,), then
S^i = cat([B_pool, a_all]) (2c,) -> MLP -> reward feature -> heads: one imitation logit and five
simulation logits in the order ``SIM_REWARD_NAMES`` (sigmoid gives the reward). With the world model
switched off, K = 0: B_all = B_t and a_all = MLP(a_t) (paper Table 3, row 2).

The final reward (Eq. 4) as the authors compute it (wote_spec.md §6.3), maximised:

    r_final = w0 log r_im + w1 log r_NC + w2 log r_DAC + w3 log(5 r_TTC + 2 r_C + 5 r_EP)

with r_im the softmax of the imitation logits over the N evaluated trajectories. The paper's Eq. 4
carries an overall minus sign, which would select the worst trajectory; we follow the code. Logs
are taken as log_softmax / logsigmoid, so no term can reach log(0) (the authors add no epsilon).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from wote.model.layers import mlp

SIM_REWARD_NAMES = ("nc", "dac", "ep", "ttc", "comfort")
NC, DAC, EP, TTC, COMFORT = range(5)


@dataclass(frozen=True)
class RewardConfig:
    head_hidden: int = 128
    # dilation of both 3 x 3 convolutions: 1 (the paper's) sees 5 x 5 tokens around each cell, 2
    # sees 9 x 9 (on an 8 x 8 grid, the whole map from the ego cells)
    conv_dilation: int = 1
    # (w0 imitation, w1 NC, w2 DAC, w3 weighted TTC/comfort/EP term), Eq. 4
    weights: tuple[float, float, float, float] = (0.1, 0.5, 0.5, 1.0)


class RewardModel(nn.Module):
    """states K+1 x (M, hw, c), actions K+1 x (M, c) -> imitation logits (M,), sim logits (M, 5)."""

    def __init__(
        self, cfg: RewardConfig, d_model: int, num_states: int, tokens_hw: tuple[int, int]
    ):
        super().__init__()
        self.tokens_hw = tokens_hw
        c, d = d_model, cfg.conv_dilation
        if d < 1:
            raise ValueError(f"RewardConfig.conv_dilation must be >= 1, got {d}")
        self.conv = nn.Sequential(
            nn.Conv2d(num_states * c, c, 3, 1, padding=d, dilation=d),
            nn.BatchNorm2d(c),
            nn.ReLU(True),
            nn.Conv2d(c, c, 3, 1, padding=d, dilation=d),
            nn.BatchNorm2d(c),
            nn.ReLU(True),
            nn.AdaptiveAvgPool2d(1),
        )
        self.action_mlp = mlp(num_states * c, c, c)
        self.feature_mlp = mlp(2 * c, c, c)
        self.im_head = mlp(c, cfg.head_hidden, 1)
        self.sim_heads = nn.ModuleList(mlp(c, cfg.head_hidden, 1) for _ in SIM_REWARD_NAMES)

    def forward(self, states: list[Tensor], actions: list[Tensor]) -> tuple[Tensor, Tensor]:
        m = states[0].shape[0]
        h, w = self.tokens_hw
        bev_all = (
            torch.cat(states, dim=-1).transpose(1, 2).reshape(m, -1, h, w)
        )  # (M, (K+1)c, h, w)
        bev_pool = self.conv(bev_all).flatten(1)  # (M, c)
        a_all = self.action_mlp(torch.cat(actions, dim=-1))  # (M, c)
        s = self.feature_mlp(torch.cat([bev_pool, a_all], dim=-1))  # (M, c)
        sim = torch.cat([head(s) for head in self.sim_heads], dim=-1)  # (M, 5)
        return self.im_head(s).squeeze(-1), sim


def final_reward(
    im_logits: Tensor, sim_logits: Tensor, weights: tuple[float, float, float, float]
) -> Tensor:
    """Eq. 4 over the last trajectory axis: im_logits (B, N), sim_logits (B, N, 5) -> (B, N)."""
    w0, w1, w2, w3 = weights
    im_logits, sim_logits = im_logits.float(), sim_logits.float()  # fp32 logs under autocast
    sim = torch.sigmoid(sim_logits)
    log_sim = F.logsigmoid(sim_logits)
    weighted = 5 * sim[..., TTC] + 2 * sim[..., COMFORT] + 5 * sim[..., EP]
    return (
        w0 * torch.log_softmax(im_logits, dim=-1)
        + w1 * log_sim[..., NC]
        + w2 * log_sim[..., DAC]
        + w3 * torch.log(weighted.clamp_min(1e-12))
    )
