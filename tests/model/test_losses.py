"""Loss terms on small hand-computed cases."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
import torch

from wote.features.bev import BevClass
from wote.model.losses import (
    WoTELossConfig,
    decode_bev,
    flow_loss,
    focal_loss,
    imitation_target,
    sim_reward_bce,
    soft_cross_entropy,
    soft_dice_loss,
    supervised_future_maps,
    trajectory_l1,
    transfuser_baseline_loss,
    wote_loss,
    wta_l1,
)
from wote.model.wote import WoTEOutput


def zero_output(
    b: int,
    m: int,
    refined_offset: float = 0.0,
    anchor_index: torch.Tensor | None = None,
    **maps: torch.Tensor,
) -> WoTEOutput:
    """A WoTEOutput of b samples and m scored anchors, all at the origin with zero logits; the
    refined trajectories ``refined_offset`` off the anchors; ``maps``: BEV logits."""
    anchors = torch.zeros(b, m, 8, 3)
    return WoTEOutput(
        trajectory=torch.zeros(b, 8, 3),
        chosen_index=torch.zeros(b, dtype=torch.long),
        refined_trajectories=anchors + refined_offset,
        anchors=anchors,
        anchor_index=torch.zeros(b, m, dtype=torch.long) if anchor_index is None else anchor_index,
        evaluated_trajectories=anchors,
        offset_im_logits=torch.zeros(b, m),
        im_logits=torch.zeros(b, m),
        sim_logits=torch.zeros(b, m, 5),
        final_reward=torch.zeros(b, m),
        **maps,
    )


def test_focal_loss_hand_computed():
    logits = torch.tensor([[[[0.0]], [[math.log(3.0)]]]])  # (1, 2, 1, 1): p = (0.25, 0.75)
    for label, p in ((1, 0.75), (0, 0.25)):
        expected = -0.5 * (1 - p) ** 2 * math.log(p)
        got = focal_loss(logits, torch.tensor([[[label]]]), alpha=0.5, gamma=2.0)
        assert got.item() == pytest.approx(expected, rel=1e-6)
    # gamma = 0, alpha = 1 is the cross-entropy
    lg, tg = torch.randn(2, 4, 3, 5), torch.randint(0, 4, (2, 3, 5))
    torch.testing.assert_close(
        focal_loss(lg, tg, 1.0, 0.0), torch.nn.functional.cross_entropy(lg, tg)
    )


def test_class_weighted_focal_loss_is_the_weighted_mean():
    torch.manual_seed(0)
    lg, tg = torch.randn(2, 4, 3, 5), torch.randint(0, 4, (2, 3, 5))
    weights = (1.0, 2.0, 0.5, 5.0)
    # gamma = 0, alpha = 1: the class-weighted cross-entropy, normalised the same way
    torch.testing.assert_close(
        focal_loss(lg, tg, 1.0, 0.0, weights),
        torch.nn.functional.cross_entropy(lg, tg, weight=torch.tensor(weights)),
    )
    torch.testing.assert_close(focal_loss(lg, tg, 0.5, 2.0, (3.0,) * 4), focal_loss(lg, tg))
    with pytest.raises(ValueError, match="4 classes"):
        focal_loss(lg, tg, 0.5, 2.0, (1.0, 2.0))


def test_decode_bev_undoes_the_class_weights_shift():
    # one pixel's free logits fitted by the class-weighted loss to labels that are class 1 three
    # times in ten: the optimum is w p / sum (10 x 0.3 against 0.7), so the plain argmax paints
    # the rare class, and tau = 1 draws the likelier one
    weights = (1.0, 10.0)
    target = torch.tensor([0] * 7 + [1] * 3)[None, :, None]  # (1, 10, 1): ten draws
    logits = torch.zeros(1, 2, 1, 1, requires_grad=True)
    opt = torch.optim.LBFGS([logits], max_iter=100)

    def closure():
        opt.zero_grad()
        loss = focal_loss(logits.expand(1, 2, 10, 1), target, 1.0, 0.0, weights)
        loss.backward()
        return loss

    opt.step(closure)
    fitted = logits.detach()[0]  # (L, H, W)
    torch.testing.assert_close(fitted.softmax(0)[:, 0, 0], torch.tensor([0.7, 3.0]) / 3.7)
    plain = WoTELossConfig(bev_class_weights=weights)
    assert decode_bev(fitted, plain).item() == 1
    assert decode_bev(fitted, replace(plain, bev_decode_tau=1.0)).item() == 0
    assert decode_bev(fitted, replace(plain, bev_decode_tau=0.5)).item() == 1  # 3 / sqrt(10) > 0.7

    # classes on dim -3 of any batch shape (S, K, L, H, W); tau = 0 is the argmax
    lg = torch.randn(2, 3, 4, 5, 6)
    cfg = WoTELossConfig(bev_class_weights=(1.0, 2.0, 5.0, 20.0), bev_decode_tau=0.5)
    shift = 0.5 * torch.tensor([1.0, 2.0, 5.0, 20.0]).log()[:, None, None]
    assert torch.equal(decode_bev(lg, cfg), (lg - shift).argmax(2))
    assert torch.equal(decode_bev(lg, replace(cfg, bev_decode_tau=0.0)), lg.argmax(2))
    assert torch.equal(decode_bev(lg[0, 0], cfg), (lg[0, 0] - shift).argmax(0))


def test_decode_tau_needs_positive_class_weights():
    with pytest.raises(ValueError, match="needs loss.bev_class_weights"):
        WoTELossConfig(bev_decode_tau=0.5)
    with pytest.raises(ValueError, match="must be > 0"):
        WoTELossConfig(bev_class_weights=(1.0, 0.0))


def test_soft_dice_hand_computed_and_charges_over_painting():
    big = 20.0
    # a 1 x 4 map, classes (background, vehicle); one vehicle pixel
    target = torch.tensor([[[0, 0, 0, 1]]])
    exact = torch.zeros(1, 2, 1, 4)
    exact[0, 0, 0, :3] = big
    exact[0, 1, 0, 3] = big
    assert soft_dice_loss(exact, target).item() == pytest.approx(0.0, abs=1e-6)
    # painting the vehicle over two pixels: vehicle (2*1+1)/(2+1+1), background (2*2+1)/(2+3+1)
    blob = exact.clone()
    blob[0, :, 0, 2] = torch.tensor([0.0, big])
    expected = 1 - (3 / 4 + 5 / 6) / 2
    assert soft_dice_loss(blob, target).item() == pytest.approx(expected, rel=1e-5)
    # a class absent from the whole batch costs nothing when none of it is predicted
    absent = torch.zeros(1, 2, 1, 4)
    absent[0, 0] = big
    assert soft_dice_loss(absent, torch.zeros(1, 1, 4, dtype=torch.long)).item() == pytest.approx(
        0.0, abs=1e-6
    )
    # differentiable in the logits
    logits = torch.randn(2, 3, 4, 5, requires_grad=True)
    soft_dice_loss(logits, torch.randint(0, 3, (2, 4, 5))).backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


def test_imitation_target_and_soft_cross_entropy():
    anchors = torch.zeros(1, 2, 8, 3)
    anchors[0, 1, :, 0] = 0.5  # distance sqrt(8 * 0.25) = sqrt(2)
    q = imitation_target(anchors, torch.zeros(1, 8, 3))
    e = math.exp(-math.sqrt(2))
    torch.testing.assert_close(q, torch.tensor([[1 / (1 + e), e / (1 + e)]]))
    logits = torch.tensor([[0.0, math.log(3.0)]])
    expected = -(q[0, 0] * math.log(0.25) + q[0, 1] * math.log(0.75))
    assert soft_cross_entropy(logits, q).item() == pytest.approx(float(expected), rel=1e-6)


def test_sim_bce_soft_targets():
    logits = torch.zeros(1, 2, 5)  # p = 0.5 everywhere: BCE = log 2 for any target
    target = torch.tensor([[[0.5, 1, 0, 1, 1], [0, 1, 0.3, 0, 1]]])
    assert sim_reward_bce(logits, target).item() == pytest.approx(5 * math.log(2), rel=1e-6)
    logits = torch.tensor([[[math.log(3.0)] * 5]])  # p = 0.75, target 0.5 (NC half score)
    got = sim_reward_bce(logits, torch.full((1, 1, 5), 0.5))
    assert got.item() == pytest.approx(-5 * (0.5 * math.log(0.75) + 0.5 * math.log(0.25)), rel=1e-6)


def test_wta_l1_supervises_only_the_winner():
    anchors = torch.zeros(1, 3, 8, 3)
    anchors[0, 0, :, 0] = 10.0
    anchors[0, 2, :, 0] = -10.0
    refined = anchors.clone()
    refined[0, 1, :, 1] = 0.3  # the winner (anchor 1 at the expert) is off by 0.3 m in y
    refined[0, 0] += 100.0  # losers do not count
    expert = torch.zeros(1, 8, 3)
    assert wta_l1(refined, anchors, expert).item() == pytest.approx(0.3 / 3, rel=1e-6)
    pred = torch.zeros(1, 8, 3)
    pred[..., 2] = math.pi - 0.1
    exp_ = torch.zeros(1, 8, 3)
    exp_[..., 2] = -math.pi + 0.1  # 0.2 rad apart across the wrap
    assert trajectory_l1(pred, exp_).item() == pytest.approx(0.2 / 3, rel=1e-5)


def test_future_focal_last_step_only_and_mismatch():
    logits = torch.randn(2, 1, 3, 4, 5, 6)
    target = torch.randint(0, 4, (2, 1, 1, 5, 6))
    torch.testing.assert_close(
        focal_loss(*supervised_future_maps(logits, target), 0.5, 2.0),
        focal_loss(logits[:, 0, 2], target[:, 0, 0], 0.5, 2.0),
    )
    with pytest.raises(ValueError, match="frames"):
        supervised_future_maps(logits, torch.randint(0, 4, (2, 1, 2, 5, 6)))


def test_wote_loss_future_dice_on_the_supervised_step():
    b, m, k = 2, 2, 3
    out = zero_output(b, m, future_bev_logits=torch.randn(b, 1, k, 4, 5, 6))
    target = torch.randint(0, 4, (b, 1, 1, 5, 6))
    targets = {"trajectory": torch.zeros(b, 8, 3), "future_bev_semantic": target}
    terms = wote_loss(out, targets, WoTELossConfig(bev_dice_weight=0.5))
    # only the last step is supervised by a single 4-s target
    expected = soft_dice_loss(out.future_bev_logits[:, 0, -1], target[:, 0, 0])
    torch.testing.assert_close(terms["future_bev_dice"], expected)
    assert "bev_dice" not in terms  # no current map predicted


def test_wote_loss_weights_and_keys():
    b, m, n = 1, 2, 3
    out = zero_output(
        b,
        m,
        refined_offset=0.1,
        anchor_index=torch.tensor([[0, 2]]),
        bev_logits=torch.zeros(b, 8, 4, 4),
    )
    targets = {
        "trajectory": torch.zeros(b, 8, 3),
        "sim_rewards": torch.rand(b, n, 5),
        "bev_semantic": torch.zeros(b, 4, 4, dtype=torch.long),
    }
    cfg = WoTELossConfig()
    terms = wote_loss(out, targets, cfg)
    assert set(terms) == {"traj", "offset_im", "im", "sim", "bev", "total"}
    assert terms["traj"].item() == pytest.approx(0.1)
    assert terms["im"].item() == pytest.approx(math.log(2))
    assert terms["sim"].item() == pytest.approx(5 * math.log(2))
    assert terms["bev"].item() == pytest.approx(0.5 * (7 / 8) ** 2 * math.log(8))
    expected = 0.1 + 0.1 * math.log(2) + math.log(2) + 5 * math.log(2) + 10 * terms["bev"].item()
    assert terms["total"].item() == pytest.approx(expected, rel=1e-6)
    # the Dice term, weighted by bev_weight x bev_dice_weight
    dice_cfg = WoTELossConfig(bev_dice_weight=0.5)
    with_dice = wote_loss(out, targets, dice_cfg)
    assert set(with_dice) == set(terms) | {"bev_dice"}
    assert with_dice["total"].item() == pytest.approx(
        expected + 10 * 0.5 * with_dice["bev_dice"].item(), rel=1e-6
    )


def test_flow_loss_weighs_agents_as_much_as_the_map():
    classes = torch.ones(1, 2, 4, dtype=torch.long)  # road
    classes[0, 0, 0] = int(BevClass.VEHICLE)
    classes[0, 1, 3] = int(BevClass.EGO)
    target = torch.zeros(1, 2, 2, 4)
    target[0, :, 0, 0] = torch.tensor([-4.0, 0.0])  # the car came from 4 rows back
    target[0, :, 0, 1] = float("nan")  # unknown (an object that entered the scene)
    flow = torch.zeros(1, 2, 2, 4, requires_grad=True)
    # the car's pixel: Huber(4) = 3.5; the five known road pixels (ego and NaN left out): 0
    assert flow_loss(flow, target, classes).item() == pytest.approx(3.5)
    moved = flow.detach().clone()
    moved[0, 0, 0, 2] = 0.5  # one road pixel moves half a pixel: 0.125 over 5 pixels
    moved[0, 0, 1, 3] = 10.0  # the ego's pixel does not count
    assert flow_loss(moved, target, classes).item() == pytest.approx(3.5 + 0.125 / 5)
    assert flow_loss(moved, target, classes, map_weight=0.0).item() == pytest.approx(3.5)
    flow_loss(flow, target, classes).backward()
    assert torch.isfinite(flow.grad).all() and flow.grad[0, 0, 0, 0] > 0  # towards -4


def test_wote_loss_future_flow_term():
    b, m, k, h, w = 2, 3, 2, 4, 5
    flow = torch.randn(b, 2, k, 2, h, w)
    out = zero_output(b, m, future_bev_logits=torch.randn(b, 2, k, 8, h, w), future_flow=flow)
    targets = {
        "trajectory": torch.zeros(b, 8, 3),
        "future_bev_semantic": torch.randint(0, 8, (b, 2, k, h, w)),
        "future_flow": torch.randn(b, k, 2, h, w),
    }
    assert "future_flow" not in wote_loss(out, targets)  # weight 0: left out
    terms = wote_loss(out, targets, WoTELossConfig(future_flow_weight=0.5))
    expected_flow = flow.flatten(0, 2)
    expected_target = targets["future_flow"][:, None].expand(-1, 2, -1, -1, -1, -1).flatten(0, 2)
    expected = flow_loss(
        expected_flow, expected_target, targets["future_bev_semantic"].flatten(0, 2)
    )
    torch.testing.assert_close(terms["future_flow"], expected)
    last = {**targets, "future_flow": targets["future_flow"][:, -1:]}
    last["future_bev_semantic"] = targets["future_bev_semantic"][:, :, -1:]
    got = wote_loss(out, last, WoTELossConfig(future_flow_weight=0.5))["future_flow"]
    expected = flow_loss(
        flow[:, :, -1].flatten(0, 1),
        last["future_flow"].expand(-1, 2, -1, -1, -1).flatten(0, 1),
        last["future_bev_semantic"].flatten(0, 2),
    )
    torch.testing.assert_close(got, expected)
    forward = replace(out, future_flow_motion="forward")  # the flow on the current pixels
    current = {**targets, "bev_semantic": torch.randint(0, 8, (b, h, w))}
    got = wote_loss(forward, current, WoTELossConfig(future_flow_weight=0.5))["future_flow"]
    classes = current["bev_semantic"][:, None, None].expand(-1, 2, k, -1, -1).flatten(0, 2)
    torch.testing.assert_close(got, flow_loss(expected_flow, expected_target, classes))
    small = {**targets, "future_flow": targets["future_flow"][..., :3, :]}
    with pytest.raises(ValueError, match="does not match"):
        wote_loss(out, small, WoTELossConfig(future_flow_weight=0.5))
    no_flow = zero_output(b, m, future_bev_logits=out.future_bev_logits)
    with pytest.raises(ValueError, match="future_flow_weight"):
        wote_loss(no_flow, targets, WoTELossConfig(future_flow_weight=0.5))
    own = {**current, "future_flow": torch.randn(b, 2, k, 2, h, w)}  # each anchor's (reactive)
    got = wote_loss(forward, own, WoTELossConfig(future_flow_weight=0.5))["future_flow"]
    torch.testing.assert_close(
        got, flow_loss(expected_flow, own["future_flow"].flatten(0, 2), classes)
    )
    wrong = {**own, "future_flow": own["future_flow"][:, :1]}  # one anchor's for two
    with pytest.raises(ValueError, match="does not match"):
        wote_loss(forward, wrong, WoTELossConfig(future_flow_weight=0.5))


def test_transfuser_baseline_loss():
    terms = transfuser_baseline_loss(
        torch.ones(1, 8, 3),
        torch.zeros(1, 8, 2, 2),
        {
            "trajectory": torch.zeros(1, 8, 3),
            "bev_semantic": torch.zeros(1, 2, 2, dtype=torch.long),
        },
    )
    assert terms["traj"].item() == pytest.approx(1.0)
    assert terms["total"].item() == pytest.approx(10 + 10 * math.log(8), rel=1e-6)


def test_decode_tau_per_class_shifts_each_class_by_its_own_share():
    lg = torch.randn(3, 4, 5, 6)
    weights = (1.0, 2.0, 5.0, 20.0)
    taus = (0.0, 0.5, 0.0, 1.0)
    cfg = WoTELossConfig(bev_class_weights=weights, bev_decode_tau=taus)
    shift = (torch.tensor(taus) * torch.tensor(weights).log())[:, None, None]
    assert torch.equal(decode_bev(lg, cfg), (lg - shift).argmax(1))
    same = WoTELossConfig(bev_class_weights=weights, bev_decode_tau=(0.5,) * 4)
    assert torch.equal(decode_bev(lg, same), decode_bev(lg, replace(same, bev_decode_tau=0.5)))
    with pytest.raises(ValueError, match="3 entries for 4 class weights"):
        WoTELossConfig(bev_class_weights=weights, bev_decode_tau=(0.5, 0.5, 0.5))


def test_decode_tau_per_class_reads_from_yaml_overrides():
    from wote.core.config import apply_overrides, from_dict, to_dict

    data = apply_overrides(
        to_dict(WoTELossConfig(bev_class_weights=(1.0, 10.0))),
        ["bev_decode_tau=[0.5, 0]"],
    )
    assert from_dict(WoTELossConfig, data).bev_decode_tau == (0.5, 0.0)
    data = apply_overrides(data, ["bev_decode_tau=0.25"])
    assert from_dict(WoTELossConfig, data).bev_decode_tau == 0.25
