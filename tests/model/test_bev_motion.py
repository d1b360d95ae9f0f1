"""Moving a BEV map along a flow: blurred copies, backward warp, forward splat, flow units, and
the moved map the residual head adds."""

from __future__ import annotations

import math

import torch

from wote.features.bev import BevClass
from wote.model.bev_motion import (
    flow_pixels,
    moved_log_prior,
    normalised_flow,
    splat,
    warp,
    with_blurred,
)


def test_blurred_copies_keep_the_map_and_the_size():
    fine, pools = torch.rand(2, 3, 16, 32), (4, 16, 5)
    out = with_blurred(fine, pools)
    assert out.shape == (2, 3 * (1 + len(pools)), 16, 32)
    torch.testing.assert_close(out[:, :3], fine)
    const = with_blurred(torch.full((1, 1, 16, 32), 0.7), pools)
    torch.testing.assert_close(const, torch.full_like(const, 0.7))  # replicate padding
    dot = torch.zeros(1, 1, 16, 32)
    dot[0, 0, 8, 8] = 1.0
    blurred = with_blurred(dot, pools)
    for i, p in enumerate(pools, start=1):  # each copy spreads the dot over p x p pixels
        assert int((blurred[0, i] > 0).sum()) == p * p
        torch.testing.assert_close(blurred[0, i].sum(), torch.tensor(1.0))


def test_warp_zero_flow_is_identity_and_one_pixel_shifts():
    fine = torch.rand(2, 4, 8, 16)
    torch.testing.assert_close(warp(fine, torch.zeros(2, 2, 8, 16)), fine)
    flow = torch.zeros(2, 2, 8, 16)
    flow[:, 1] = 2.0 / 8  # y (rows): one pixel on
    shifted = warp(fine, flow)
    torch.testing.assert_close(shifted[:, :, :-1], fine[:, :, 1:])  # pixel r reads row r + 1
    assert torch.all(shifted[:, :, -1] == 0)  # read from outside the map
    flow = torch.zeros(2, 2, 8, 16)
    flow[:, 0] = -2.0 / 16  # x (columns): one pixel back
    torch.testing.assert_close(warp(fine, flow)[..., 1:], fine[..., :-1])


def test_splat_moves_pixels_forward_and_leaves_holes():
    source = torch.zeros(1, 1, 6, 8)
    source[0, 0, 1, 2] = 1.0  # one "car" pixel
    flow = torch.zeros(1, 2, 6, 8)
    flow[0, 1, 1, 2] = 3.0 * 2 / 6  # its rows: 3 on (normalised: 2 / H a pixel)
    flow[0, 0, 1, 2] = 2.0 * 2 / 8  # columns: 2 on
    moved = splat(source, flow)
    expected = torch.zeros_like(source)
    expected[0, 0, 4, 4] = 1.0  # where it went; where it was is empty
    torch.testing.assert_close(moved, expected)
    half = torch.zeros_like(flow)
    half[0, 1, 1, 2] = 0.5 * 2 / 6  # half a row: shared by two pixels
    torch.testing.assert_close(splat(source, half)[0, 0, 1:3, 2], torch.tensor([0.5, 0.5]))
    still = torch.rand(2, 3, 6, 8)  # no flow: the identity; where several land: their sum
    torch.testing.assert_close(splat(still, torch.zeros(2, 2, 6, 8)), still)
    both = torch.zeros(1, 1, 6, 8)
    both[0, 0, 0, 0], both[0, 0, 0, 1] = 2.0, 4.0
    onto = torch.zeros(1, 2, 6, 8)
    onto[0, 0, 0, 0] = 2.0 / 8  # the first lands on the second
    assert splat(both, onto)[0, 0, 0, 1].item() == 6.0
    flow.requires_grad_(True)
    (splat(source, flow) * torch.rand(1, 1, 6, 8)).sum().backward()
    assert flow.grad.abs().sum() > 0  # the motion learns from where things land


def test_flow_pixels_match_the_warp():
    fine = torch.rand(1, 1, 8, 16)
    flow = torch.zeros(1, 2, 8, 16)
    flow[:, 0], flow[:, 1] = -2.0 / 16, 2.0 / 8  # one column back, one row on
    px = flow_pixels(flow)
    torch.testing.assert_close(px[0, :, 0, 0], torch.tensor([1.0, -1.0]))  # (d_row, d_col)
    torch.testing.assert_close(warp(fine, flow)[..., :-1, 1:], fine[..., 1:, :-1])


def test_normalised_flow_inverts_flow_pixels():
    px = torch.randn(3, 2, 8, 16)
    torch.testing.assert_close(flow_pixels(normalised_flow(px)), px)


def test_moved_log_prior_hides_the_road_under_a_landed_car_and_leaves_the_ego_out():
    moved = torch.zeros(1, len(BevClass), 1, 4)
    moved[0, BevClass.ROAD] = 1.0  # road everywhere, as the current map left it
    moved[0, BevClass.VEHICLE, 0, 0] = 1.0  # a car landed fully on the first pixel
    moved[0, BevClass.VEHICLE, 0, 1] = 0.25  # a quarter of one on the second
    moved[0, :, 0, 2] = 0.0  # nothing landed on the third
    moved[0, BevClass.EGO, 0, 3] = 1.0  # the t0 ego over the road on the fourth
    q = moved_log_prior(moved, eps=0.01).exp() - 0.01
    assert q[0, BevClass.VEHICLE, 0, 0] > 0.99 and q[0, BevClass.ROAD, 0, 0].abs() < 1e-6
    torch.testing.assert_close(
        q[0, [BevClass.ROAD, BevClass.VEHICLE], 0, 1], torch.tensor([0.75, 0.25])
    )
    log_q = moved_log_prior(moved, eps=0.01)
    torch.testing.assert_close(log_q[0, :, 0, 2], torch.full((len(BevClass),), math.log(0.01)))
    assert q[0, BevClass.ROAD, 0, 3] > 0.99  # the ego moves by its box, not by the flow
    assert (log_q[0, BevClass.EGO] == math.log(0.01)).all()
