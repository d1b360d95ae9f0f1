"""Training losses (paper Sec. 3.4, Eq. 6-10). Pure functions returning named terms.

    L_total = L_traj + L_im + L_sim + L_BEV (+ the auxiliary imitation score of the refinement)

Terms of ``wote_loss`` (unweighted; ``total`` is the weighted sum, default weights those the authors
apply, wote_spec.md §8):

- ``traj`` (Eq. 9): winner-take-all L1 between the refined trajectory of the anchor nearest to the
  expert (L2 over the flattened poses) and the expert trajectory; heading error wrapped;
- ``im`` (Eq. 8): cross-entropy of the imitation logits against r*_im = softmax(-d_i) over the
  scored anchors; ``offset_im`` the same for the refinement decoder's score (weight 0.1);
- ``sim`` (Eq. 7): BCE with soft targets (NC in {0, 0.5, 1}, EP continuous) per metric, summed over
  the five metrics (= the authors' mean x 5);
- ``bev`` / ``future_bev`` (Eq. 6): focal loss on the current and on the supervised future maps,
  optionally weighted per class (``bev_class_weights``);
- ``future_flow`` (not in the paper, off by default): the fine path's flow against the logged
  objects' motion (:func:`flow_loss`);
- ``bev_dice`` / ``future_bev_dice`` (not in the paper, off by default): soft Dice of the same maps,
  one minus the mean over classes of 2 |P n T| / (|P| + |T|). A class weight w on the focal loss
  moves an uncertain pixel's optimum towards the class (with w = 10, a pixel that holds a vehicle
  one time in ten is best painted as one, hence blobs); Dice charges a predicted pixel outside the
  target as much as a target pixel missed, and weighs each class equally without a weight
  (issue 13, item 3).

:func:`decode_bev` (not a loss) draws a map from the BEV logits: the argmax after
``bev_decode_tau`` x log(class weight) is taken off, so that the decision does not keep the class
weights' shift towards the rare classes (issue 13, item 3; measured in ``benchmarks/RESULTS.md``).

Fixes of the authors' loss code (wote_spec.md §8, §12.1):
1. the imitation CE uses log_softmax of the logits; the authors softmax, clamp to [1e-6, 1 - 1e-6]
   and take the log, which kills the gradient of confident predictions;
2. the BCE uses logits (``binary_cross_entropy_with_logits``) instead of sigmoid + eps-clamped logs;
3. the focal loss takes pt from log_softmax (no clamping of pt at 1e-6);
4. the WTA heading error is wrapped to [-pi, pi) (the authors take the raw difference);
5. all K future steps are supervised when the target has K frames (the authors: 1 step, 1 anchor).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from wote.features.bev import BevClass
from wote.model.layers import trajectory_distance, wrap_angle
from wote.model.wote import WoTEOutput


@dataclass(frozen=True)
class WoTELossConfig:
    traj_weight: float = 1.0
    offset_im_weight: float = 0.1
    im_weight: float = 1.0
    sim_weight: float = 1.0
    bev_weight: float = 10.0
    future_bev_weight: float = 0.1
    focal_alpha: float = 0.5
    focal_gamma: float = 2.0
    # per-class pixel weights of both BEV focal losses, indexed by BevClass (empty: unweighted);
    # e.g. up-weighting vehicles and the ego, a few percent of the pixels, makes the world model
    # forecast where they go rather than only the road
    bev_class_weights: tuple[float, ...] = ()
    # weight of the soft Dice term beside each focal loss (times bev_weight, future_bev_weight);
    # 0 leaves it out. Measured in benchmarks/RESULTS.md (issue 13): no gain in imagined agents
    # at the CPU preset's budget, and the ego is lost at 1.0
    bev_dice_weight: float = 0.0
    # weight of the fine path's flow against the logged objects' motion (``future_flow``, not in
    # the paper; needs bev_decoder.fine with a flow; 0 leaves it out): the mean Huber error in
    # pixels over the agents' pixels plus future_flow_map_weight x the same over the rest of the
    # map (0: the flow is free off the agents, e.g. smooth around a moving car)
    future_flow_weight: float = 0.0
    future_flow_map_weight: float = 1.0
    # not a loss: the decision that draws a map from the BEV logits (:func:`decode_bev`), the
    # argmax of logits - bev_decode_tau x log(bev_class_weights); 0 is the plain argmax. One
    # value for every class, or one per class (as bev_class_weights), e.g. a rare class drawn
    # by its weighted argmax (0) and the others with half the weights' shift taken off (0.5)
    bev_decode_tau: float | tuple[float, ...] = 0.0

    def __post_init__(self) -> None:
        taus = np.atleast_1d(np.asarray(self.bev_decode_tau, float))
        if taus.any() and not self.bev_class_weights:
            raise ValueError(
                f"loss.bev_decode_tau={self.bev_decode_tau} shifts the decision by the class "
                "weights: needs loss.bev_class_weights"
            )
        if taus.size > 1 and taus.size != len(self.bev_class_weights):
            raise ValueError(
                f"loss.bev_decode_tau has {taus.size} entries for "
                f"{len(self.bev_class_weights)} class weights"
            )
        if any(w <= 0 for w in self.bev_class_weights):
            raise ValueError(f"loss.bev_class_weights: {self.bev_class_weights} must be > 0")


def focal_loss(
    logits: Tensor,
    target: Tensor,
    alpha: float = 0.5,
    gamma: float = 2.0,
    class_weights: tuple[float, ...] = (),
) -> Tensor:
    """Multi-class focal loss over pixels: logits (B, L, H, W), target (B, H, W) long.

    The mean over pixels, or with ``class_weights`` (L,) the mean weighted by each pixel's target
    class (as ``cross_entropy(weight=...)`` normalises)."""
    target = target[:, None].long()
    log_pt = F.log_softmax(logits, dim=1).gather(1, target).squeeze(1)  # (B, H, W)
    loss = -alpha * (1 - log_pt.exp()) ** gamma * log_pt
    if not class_weights:
        return loss.mean()
    if len(class_weights) != logits.shape[1]:
        raise ValueError(
            f"bev_class_weights has {len(class_weights)} entries for {logits.shape[1]} classes"
        )
    w = logits.new_tensor(class_weights)[target.squeeze(1)]  # (B, H, W)
    return (w * loss).sum() / w.sum().clamp_min(1e-12)


def decode_bev(logits: Tensor, cfg: WoTELossConfig, dim: int = -3) -> Tensor:
    """BEV logits (..., L, H, W) (classes on ``dim``) -> the drawn map (..., H, W) long: the
    argmax of ``logits - cfg.bev_decode_tau * log(cfg.bev_class_weights)``.

    A class weight w_c on the pixel loss moves a pixel's optimum from p_c to about
    w_c p_c / sum_k w_k p_k, so the plain argmax paints a rare, up-weighted class wherever it is
    a fair possibility: blobs around an uncertain car. tau = 1 undoes the weights (the decision
    for pixel accuracy; the logit adjustment of Menon et al., 2021); between 0 and 1 it trades
    the class's misses against its false pixels, which is what its IoU weighs. A tau per class
    takes each class's own share of its shift off."""
    tau = logits.new_tensor(cfg.bev_decode_tau)
    if not tau.any():
        return logits.argmax(dim)
    shape = [1] * logits.ndim
    shape[dim] = -1
    shift = (tau * logits.new_tensor(cfg.bev_class_weights).log()).reshape(shape)
    return (logits - shift).argmax(dim)


def soft_dice_loss(logits: Tensor, target: Tensor, eps: float = 1.0) -> Tensor:
    """1 - mean over classes of the soft Dice coefficient: logits (B, L, H, W), target (B, H, W).

    Sums run over the whole batch (pixels of all samples), so a class absent from one map still
    counts where another has it; a class absent from the whole batch scores eps / (|P| + eps),
    which predicting none of it drives to 1. ``eps`` (in pixels) keeps empty classes finite."""
    prob = torch.softmax(logits.float(), dim=1)  # (B, L, H, W)
    onehot = F.one_hot(target.long(), logits.shape[1]).permute(0, 3, 1, 2).to(prob.dtype)
    inter = (prob * onehot).sum(dim=(0, 2, 3))  # (L,)
    total = prob.sum(dim=(0, 2, 3)) + onehot.sum(dim=(0, 2, 3))  # (L,)
    return 1 - ((2 * inter + eps) / (total + eps)).mean()


def flow_loss(flow: Tensor, target: Tensor, classes: Tensor, map_weight: float = 1.0) -> Tensor:
    """The fine path's flow against :func:`wote.labels.future_flow.future_flow`: flow, target
    (N, 2, H, W) pixels (target NaN: unknown), the target maps' classes (N, H, W). The mean Huber
    error (1 px) over the pixels of vehicles and pedestrians plus ``map_weight`` x the mean over
    the other pixels (the ego's excluded: the decoder is given its box), so that the few moving
    pixels weigh as much as the still map."""
    known = torch.isfinite(target).all(dim=1) & (classes != int(BevClass.EGO))  # (N, H, W)
    agent = (classes == int(BevClass.VEHICLE)) | (classes == int(BevClass.PEDESTRIAN))
    error = F.smooth_l1_loss(flow, torch.nan_to_num(target), reduction="none", beta=1.0)
    error = error.sum(1)  # (N, H, W)
    total = flow.new_zeros(())
    for group, weight in ((known & agent, 1.0), (known & ~agent, map_weight)):
        if weight and bool(group.any()):
            total = total + weight * error[group].mean()
    return total


def soft_cross_entropy(logits: Tensor, target_prob: Tensor) -> Tensor:
    """-sum_i q_i log softmax(logits)_i, mean over the batch: (B, N), (B, N)."""
    return -(target_prob * F.log_softmax(logits, dim=-1)).sum(-1).mean()


def imitation_target(anchors: Tensor, expert: Tensor) -> Tensor:
    """r*_im = softmax(-d_i), d_i the L2 distance of anchor i to the expert.

    anchors (B, N, T, 3), expert (B, T, 3) -> (B, N)."""
    return torch.softmax(-trajectory_distance(anchors, expert), dim=-1)


def wta_l1(refined: Tensor, anchors: Tensor, expert: Tensor) -> Tensor:
    """Eq. 9: mean L1 of the winner's refined trajectory to the expert, (B, N, T, 3), (B, T, 3)."""
    winner = trajectory_distance(anchors, expert).argmin(dim=1)  # (B,)
    pred = refined[torch.arange(refined.shape[0], device=refined.device), winner]  # (B, T, 3)
    return trajectory_l1(pred, expert)


def trajectory_l1(pred: Tensor, expert: Tensor) -> Tensor:
    """Mean L1 over poses and (x, y, heading), heading difference wrapped: (B, T, 3) each."""
    diff = pred - expert
    diff = torch.cat([diff[..., :2], wrap_angle(diff[..., 2:])], dim=-1)
    return diff.abs().mean()


def sim_reward_bce(sim_logits: Tensor, sim_target: Tensor) -> Tensor:
    """Eq. 7: sum over the 5 metrics of the mean soft-target BCE: (B, N, 5), (B, N, 5) in [0, 1]."""
    bce = F.binary_cross_entropy_with_logits(sim_logits, sim_target.float(), reduction="none")
    return bce.mean(dim=(0, 1)).sum()


def supervised_future_maps(future_logits: Tensor, future_target: Tensor) -> tuple[Tensor, Tensor]:
    """The future maps a target supervises, flattened over samples, proposals and steps:
    (B, S, K, L, H, W), (B, S, K_t, H, W) -> (B*S*K_t, L, H, W), (B*S*K_t, H, W), K_t in {K, 1}
    (K_t = 1: only the last step, the authors' single 4-s target)."""
    k, k_t = future_logits.shape[2], future_target.shape[2]
    if k_t == 1 and k > 1:
        future_logits = future_logits[:, :, -1:]
    elif k_t != k:
        raise ValueError(f"future_bev_semantic has {k_t} frames, the world model {k} steps")
    return future_logits.flatten(0, 2), future_target.flatten(0, 2)


def _add_bev_terms(
    terms: dict[str, Tensor],
    weights: dict[str, float],
    key: str,
    logits: Tensor,
    target: Tensor,
    weight: float,
    cfg: WoTELossConfig,
) -> None:
    """The focal term ``key`` of maps (N, L, H, W) against (N, H, W) and, with
    ``bev_dice_weight``, the Dice term ``key_dice`` beside it."""
    terms[key] = focal_loss(logits, target, cfg.focal_alpha, cfg.focal_gamma, cfg.bev_class_weights)
    weights[key] = weight
    if cfg.bev_dice_weight:
        terms[f"{key}_dice"] = soft_dice_loss(logits, target)
        weights[f"{key}_dice"] = weight * cfg.bev_dice_weight


def wote_loss(
    output: WoTEOutput, targets: Mapping[str, Tensor], cfg: WoTELossConfig = WoTELossConfig()
) -> dict[str, Tensor]:
    """Named loss terms and their weighted ``total``.

    targets: 'trajectory' (B, T, 3); 'sim_rewards' (B, N, 5); 'bev_semantic' (B, H, W) long;
    'future_bev_semantic' (B, S, K_t, H, W) long with 'sampled_index' (B, S) (the model must have
    been called with these targets). Missing targets or predictions drop their terms.
    """
    expert = targets["trajectory"].float()
    terms: dict[str, Tensor] = {}
    weights: dict[str, float] = {}
    im_target = imitation_target(output.anchors, expert)  # (B, M)
    terms["traj"] = wta_l1(output.refined_trajectories, output.anchors, expert)
    terms["offset_im"] = soft_cross_entropy(output.offset_im_logits, im_target)
    terms["im"] = soft_cross_entropy(output.im_logits, im_target)
    weights.update(traj=cfg.traj_weight, offset_im=cfg.offset_im_weight, im=cfg.im_weight)
    if "sim_rewards" in targets:
        index = output.anchor_index[..., None].expand(-1, -1, 5)  # (B, M, 5)
        sim_target = targets["sim_rewards"].gather(1, index)
        terms["sim"] = sim_reward_bce(output.sim_logits, sim_target)
        weights["sim"] = cfg.sim_weight
    if output.bev_logits is not None and "bev_semantic" in targets:
        bev = (output.bev_logits, targets["bev_semantic"])
        _add_bev_terms(terms, weights, "bev", *bev, cfg.bev_weight, cfg)
    if output.future_bev_logits is not None and "future_bev_semantic" in targets:
        future = supervised_future_maps(output.future_bev_logits, targets["future_bev_semantic"])
        _add_bev_terms(terms, weights, "future_bev", *future, cfg.future_bev_weight, cfg)
    if cfg.future_flow_weight and "future_flow" in targets:
        if output.future_flow is None or output.future_bev_logits is None:
            raise ValueError(
                "loss.future_flow_weight > 0 needs bev_decoder.fine with a flow and supervised "
                "futures (targets['sampled_index'])"
            )
        flows = supervised_future_flow(output.future_flow, targets, output.future_flow_motion)
        terms["future_flow"] = flow_loss(*flows, cfg.future_flow_map_weight)
        weights["future_flow"] = cfg.future_flow_weight
    terms["total"] = sum(weights[k] * v for k, v in terms.items())
    return terms


def supervised_future_flow(
    flow: Tensor, targets: Mapping[str, Tensor], motion: str = "backward"
) -> tuple[Tensor, Tensor, Tensor]:
    """The flows a target supervises with their target and classes, flattened like
    :func:`supervised_future_maps`: flow (B, S, K, 2, H, W), targets 'future_flow' (B, K_t, 2,
    H, W) (the same for every anchor: the other agents follow the log) or (B, S, K_t, 2, H, W)
    (each sampled anchor's own: reactive agents), and the classes of the pixels the flow lives
    on, 'future_bev_semantic' (B, S, K_t, H, W) for a backward flow or 'bev_semantic' (B, H, W)
    for a forward one -> (B*S*K_t, 2, H, W) x 2, (B*S*K_t, H, W)."""
    target, classes = targets["future_flow"].float(), targets["future_bev_semantic"]
    if motion == "forward":  # the flow lives on the current map's pixels
        classes = targets["bev_semantic"][:, None, None].expand(-1, *classes.shape[1:3], -1, -1)
    if target.ndim == flow.ndim - 1:  # one target for every anchor
        target = target[:, None].expand(-1, flow.shape[1], -1, -1, -1, -1)
    k, k_t = flow.shape[2], target.shape[2]
    if (
        k_t not in (1, k)
        or target.shape[:2] != flow.shape[:2]
        or target.shape[-3:] != flow.shape[-3:]
    ):
        raise ValueError(
            f"future_flow target {tuple(target.shape)} does not match the flow {tuple(flow.shape)}"
        )
    flow = flow[:, :, -1:] if k_t == 1 < k else flow  # a single target: the last step
    return flow.flatten(0, 2), target.flatten(0, 2), classes.flatten(0, 2)


def trajectory_loss(pred: Tensor, expert: Tensor) -> dict[str, Tensor]:
    """Single-trajectory baselines (ego-status MLP): L1 to the expert."""
    loss = trajectory_l1(pred, expert.float())
    return {"traj": loss, "total": loss}


def transfuser_baseline_loss(
    trajectory: Tensor,
    bev_logits: Tensor | None,
    targets: Mapping[str, Tensor],
    traj_weight: float = 10.0,
    bev_weight: float = 10.0,
) -> dict[str, Tensor]:
    """TransFuser baseline (wote_spec.md §11): 10 L1(trajectory) + 10 CE(BEV semantics).
    The agent-detection terms are not used (no detection head is built)."""
    terms = {"traj": trajectory_l1(trajectory, targets["trajectory"].float())}
    total = traj_weight * terms["traj"]
    if bev_logits is not None and "bev_semantic" in targets:
        terms["bev"] = F.cross_entropy(bev_logits, targets["bev_semantic"].long())
        total = total + bev_weight * terms["bev"]
    terms["total"] = total
    return terms
