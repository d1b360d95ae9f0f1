"""The decoder's fine path: perception, head (ego box, moved classes, residual), WoTE wiring."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from wote.model import WoTE, wote_loss
from wote.model.bev_decoder import BEVDecoderConfig, BEVSemanticDecoder
from wote.model.bev_motion import flow_pixels
from wote.model.fine_bev import (
    FineBEVConfig,
    FineHead,
    FinePerception,
    zero_flow,
)
from wote.model.layers import box_masks

TARGET = (0.0, 32.0, -32.0, 32.0)
BOX = torch.tensor([[2.25, 1.0], [-2.25, 1.0], [-2.25, -1.0], [2.25, -1.0]])  # FL, RL, RR, FR


def test_fine_head_ego_channel_only_under_futures():
    cfg = FineBEVConfig(channels=3)
    head = FineHead(cfg, hid=5, target_m=TARGET, num_classes=4)
    x, fine = torch.rand(2, 5, 16, 32), torch.rand(2, 3, 16, 32)
    corners = BOX[None].expand(2, -1, -1) + torch.tensor([10.0, 0.0])
    current, no_flow = head(x, fine, None, future=False)
    future, flow = head(x, fine, corners, future=True)
    assert no_flow is None and flow.shape == (2, 2, 16, 32)
    assert current.shape == future.shape == (2, cfg.head_channels(4), 16, 32)
    assert cfg.head_channels(4) == 3 * (1 + len(cfg.pools)) + 1
    assert torch.all(current[:, -1] == 0)
    expected = box_masks(corners, (16, 32), TARGET).float()
    assert expected.sum() > 0
    torch.testing.assert_close(future[:, -1], expected)
    # a fresh flow head is zero: the future reads the current scene where it is
    torch.testing.assert_close(future[:, :-1], current[:, :-1])
    # one fine map per scene serves its futures (scene-major): as if each had its own copy
    torch.nn.init.normal_(head.flow.weight)
    x4, boxes4 = torch.rand(4, 5, 16, 32), corners.repeat_interleave(2, dim=0)
    shared = head(x4, fine, boxes4, future=True)[0]
    copied = head(x4, fine.repeat_interleave(2, dim=0), boxes4, True)[0]
    torch.testing.assert_close(shared, copied)
    with pytest.raises(ValueError, match="3 maps for 2 scenes"):
        head(x4[:3], fine, boxes4[:3], future=True)
    plain = FineHead(FineBEVConfig(channels=3, flow=False, ego_box=False), 5, TARGET, 4)
    assert plain.flow is None and plain(x, fine, corners, True)[0].shape[1] == 3
    assert plain(x, fine, corners, True)[1] is None


@pytest.mark.parametrize("motion", ["forward", "backward"])
def test_moved_classes_follow_the_flow_and_are_empty_for_the_current_map(motion):
    prior = "constant_velocity" if motion == "forward" else "none"
    cfg = FineBEVConfig(channels=1, pools=(2,), motion=motion, flow_prior=prior, move_classes=True)
    head = FineHead(cfg, hid=3, target_m=TARGET, num_classes=4)
    assert cfg.head_channels(4) == 1 * 2 + 1 + 4  # the map, one blurred copy, ego box, classes
    x, fine = torch.rand(2, 3, 8, 16), torch.rand(1, 1, 8, 16)
    current = torch.zeros(1, 4, 8, 16)
    current[0, 2, 2, 4] = 0.9  # the one scene's current map: a "car" pixel, two futures of it
    flow_px = torch.zeros(2, 2, 8, 16)
    flow_px[0, :, 2, 4] = torch.tensor([3.0, 2.0])  # the first future: 3 rows, 2 columns on
    if motion == "forward":
        extra, _ = head(x, fine, None, future=True, prior=flow_px, current=current)
        moved = extra[:, 2:6].detach()
        assert moved[0, 2, 5, 6] == pytest.approx(0.9) and moved[0, 2, 2, 4] == 0.0
        assert moved[1, 2, 2, 4] == pytest.approx(0.9)  # no motion: it stays
    else:  # the backward warp (zero-initialised: the identity) moves the classes as the map
        extra, _ = head(x, fine, None, future=True, current=current)
        torch.testing.assert_close(extra[:, 2:6], current.expand(2, -1, -1, -1))
    now, _ = head(x[:1], fine, None, future=False)  # the current map is being drawn: zeros
    assert now.shape[1] == cfg.head_channels(4) and now[:, 2:6].abs().sum() == 0
    with pytest.raises(ValueError, match="current map"):
        head(x, fine, None, future=True, prior=flow_px)
    with pytest.raises(ValueError, match="needs fine.flow"):
        FineBEVConfig(channels=1, flow=False, move_classes=True)


def test_flow_prior_moves_the_scene_before_anything_is_learned():
    cfg = FineBEVConfig(channels=1, pools=(2,), motion="forward", flow_prior="constant_velocity")
    head = FineHead(cfg, hid=3, target_m=TARGET, num_classes=4)  # flow head zero-initialised
    x, fine = torch.rand(2, 3, 8, 16), torch.zeros(1, 1, 8, 16)
    fine[0, 0, 2, 4] = 1.0  # a "car" pixel of the one scene, two futures of it
    prior = torch.zeros(2, 2, 8, 16)
    prior[0, :, 2, 4] = torch.tensor([3.0, 2.0])  # the first future: 3 rows, 2 columns on
    extra, flow = head(x, fine, None, future=True, prior=prior)
    torch.testing.assert_close(flow_pixels(flow), prior)  # the flow is the prior plus zero
    assert extra[0, 0, 5, 6] == 1.0 and extra[0, 0, 2, 4] == 0.0  # moved, not copied
    assert extra[1, 0, 2, 4] == 1.0  # the second future's prior is zero: it stays
    with pytest.raises(ValueError, match="analytic_flow"):
        head(x, fine, None, future=True)  # the prior is an input, not optional
    current, none = head(x, fine, None, future=False)  # the current map: no flow, no prior
    assert none is None and current[0, 0, 2, 4] == 1.0
    with pytest.raises(ValueError, match="motion=forward"):
        FineBEVConfig(channels=1, flow_prior="constant_velocity")  # backward flow: no prior
    with pytest.raises(ValueError, match="flow_prior"):
        FineBEVConfig(channels=1, motion="forward", flow_prior="learned")


def test_fine_perception_reads_only_the_target_extent():
    torch.manual_seed(0)
    cfg = FineBEVConfig(channels=4)
    source = (-32.0, 32.0, -32.0, 32.0)  # LiDAR grid, rows along x from -32 m
    path = FinePerception(cfg, "lidar", 2, source, TARGET, (16, 32)).eval()
    lidar = torch.rand(1, 2, 32, 32)
    out = path({"lidar": lidar})
    assert out.shape == (1, 4, 16, 32)
    behind = lidar.clone()
    behind[:, :, :16] = torch.rand(1, 2, 16, 32)  # x < 0: outside the front-only target
    torch.testing.assert_close(path({"lidar": behind}), out)
    ahead = lidar.clone()
    ahead[:, :, 16:] = 0.0
    assert not torch.allclose(path({"lidar": ahead}), out)


def test_a_wider_fine_map_moves_a_car_from_the_margin_onto_the_target():
    margin = (4, 0, 2, 1)  # 4 rows behind the target, 2 columns right, 1 left
    cfg = FineBEVConfig(
        channels=1, pools=(2,), motion="forward", flow_prior="constant_velocity", margin_px=margin
    )
    head = FineHead(cfg, hid=3, target_m=TARGET, num_classes=4)
    x, fine = torch.rand(1, 3, 8, 16), torch.zeros(1, 1, 12, 19)  # the target is 8 x 16
    fine[0, 0, 1, 5] = 1.0  # a car 3 rows behind the target
    prior = torch.zeros(1, 2, 12, 19)
    prior[0, :, 1, 5] = torch.tensor([5.0, 1.0])  # onto the target's row 2, column 4
    extra, flow = head(x, fine, None, future=True, prior=prior)
    assert extra.shape == (1, cfg.head_channels(4), 8, 16)
    assert extra[0, 0, 2, 4] == 1.0  # it came from the margin
    torch.testing.assert_close(flow_pixels(flow), prior[..., 4:, 2:18])  # the target's pixels
    now, _ = head(x, fine, None, future=False)
    assert now.shape == extra.shape and now[0, 0].sum() == 0  # the current map: target only
    with pytest.raises(ValueError, match="motion=forward"):
        FineBEVConfig(channels=1, margin_px=(4, 0, 0, 0))  # a backward flow has no margin


def test_fine_perception_reads_the_margin_where_its_input_has_it():
    lidar = (-32.0, 32.0, -32.0, 32.0)  # 32 m behind the target
    cfg = FineBEVConfig(channels=2, motion="forward", margin_px=(8, 0, 0, 0))  # 16 m at 2 m/px
    path = FinePerception(cfg, "lidar", 2, lidar, TARGET, (16, 32)).eval()
    assert path.output_size == (24, 32) and path.target_m == (-16.0, 32.0, -32.0, 32.0)
    x = torch.rand(1, 2, 32, 32)
    out = path({"lidar": x})
    moved = x.clone()
    moved[:, :, 8:16] = 0.0  # 16 m to 0 m behind: now on the map
    assert out.shape == (1, 2, 24, 32) and not torch.allclose(path({"lidar": moved}), out)
    wide = FineBEVConfig(channels=2, motion="forward", margin_px=(0, 1, 0, 0))  # past 32 m
    with pytest.raises(ValueError, match="margin_px"):
        FinePerception(wide, "lidar", 2, lidar, TARGET, (16, 32))


def anchor_corners(anchors: torch.Tensor, batch: int = 2) -> torch.Tensor:
    """Axis-aligned ego boxes at each anchor's pose of steps 1 and 2 -> (B, N, K, 4, 2)."""
    centre = anchors[:, [3, 7], :2]  # (N, K, 2)
    return (centre[:, :, None] + BOX)[None].expand(batch, -1, -1, -1, -1).clone()


def fine_config(kit, upsample: str = "learned", **fine):
    cfg = kit.config()
    decoder = replace(cfg.bev_decoder, upsample=upsample, fine=FineBEVConfig(channels=4, **fine))
    wm = replace(cfg.world_model, ego_pose="simulated")
    return replace(cfg, bev_decoder=decoder, world_model=wm)


@pytest.mark.parametrize(
    ("kind", "upsample", "motion"),
    [
        ("transfuser", "learned", "backward"),
        ("bev_raster", "learned", "backward"),
        ("transfuser", "bilinear", "backward"),
        ("transfuser", "learned", "forward"),
    ],
)
def test_wote_with_fine_path_trains_and_evaluates(kit, anchors, kind, upsample, motion):
    torch.manual_seed(0)
    cfg = fine_config(kit, upsample, motion=motion)
    cfg = replace(cfg, encoder=replace(cfg.encoder, kind=kind))
    model = WoTE(cfg, anchors).train()
    features, targets = kit.features(), kit.targets(anchors)
    features["anchor_ego_corners"] = anchor_corners(anchors)
    out = model(features, targets)
    assert out.bev_logits.shape == (2, 8, *kit.bev)
    assert out.future_bev_logits.shape == (2, 2, 2, 8, *kit.bev)
    assert out.future_flow.shape == (2, 2, 2, 2, *kit.bev)  # pixels (d_row, d_col)
    wote_loss(out, targets)["total"].backward()
    assert model.bev_decoder.fine.flow.weight.grad.abs().sum() > 0  # imagined motion learns
    assert model.fine_perception.net[0].weight.grad.abs().sum() > 0

    model.eval()
    calls = []

    def simulate(trajectories: torch.Tensor) -> torch.Tensor:  # (B, M, T, 3) -> boxes
        calls.append(trajectories.shape)
        return trajectories[:, :, [3, 7], None, :2] + BOX

    with torch.no_grad():
        out = model(features, {"sampled_index": targets["sampled_index"]}, simulate_ego=simulate)
    assert calls and out.future_bev_logits.shape == (2, 2, 2, 8, *kit.bev)


def test_wote_reads_a_wider_raster_inside_its_margins(kit, anchors):
    torch.manual_seed(0)
    margin = (4, 2, 0, 2)
    cfg = fine_config(kit, motion="forward", flow_prior="constant_velocity", margin_px=margin)
    cfg = replace(cfg, encoder=replace(cfg.encoder, kind="bev_raster"))
    model = WoTE(cfg, anchors).eval()
    h, w = kit.bev[0] + 6, kit.bev[1] + 2
    features, targets = kit.features(), kit.targets(anchors)
    features["bev_raster"] = torch.nn.functional.pad(features["bev_raster"], (0, 2, 4, 2))
    features["anchor_ego_corners"] = anchor_corners(anchors)
    features["analytic_flow"] = torch.zeros(2, 2, 2, h, w)

    def simulate(trajectories: torch.Tensor) -> torch.Tensor:  # (B, M, T, 3) -> boxes
        return trajectories[:, :, [3, 7], None, :2] + BOX

    with torch.no_grad():
        out = model(features, targets, simulate_ego=simulate)
        bev = model.encode_scene(features)
        margin_car = {**features, "bev_raster": features["bev_raster"].clone()}
        margin_car["bev_raster"][:, 5, :4, 10:14] = 1.0  # a "car" behind the target
        still = model(margin_car, targets, simulate_ego=simulate)
        margin_car["analytic_flow"][:, :, 0, :4, 10:14] = 6.0  # that drives onto it
        moved = model(margin_car, targets, simulate_ego=simulate)
        torch.testing.assert_close(model.encode_scene(margin_car), bev)  # tokens: target only
    assert out.future_bev_logits.shape == (2, 2, 2, 8, *kit.bev)
    assert out.future_flow.shape == (2, 2, 2, 2, *kit.bev)
    assert not torch.allclose(moved.future_bev_logits, still.future_bev_logits)  # moved in


def test_fine_ego_box_needs_the_simulated_pose(kit, anchors):
    cfg = fine_config(kit)
    planned = replace(cfg, world_model=replace(cfg.world_model, ego_pose="planned"))
    with pytest.raises(ValueError, match="ego_box"):
        WoTE(planned, anchors)
    no_box = fine_config(kit, ego_box=False)
    no_box = replace(no_box, world_model=replace(no_box.world_model, ego_pose="planned"))
    assert WoTE(no_box, anchors).fine_perception is not None


def test_decoder_without_its_fine_map_is_an_error(kit, anchors):
    model = WoTE(fine_config(kit), anchors)
    with pytest.raises(ValueError, match="fine map"):
        model.bev_decoder(torch.zeros(1, 4, 32))


def test_zero_flow_resets_trained_heads(kit, anchors):
    model = WoTE(fine_config(kit), anchors)
    torch.nn.init.normal_(model.bev_decoder.fine.flow.weight)
    assert zero_flow(model) == 1
    assert torch.all(model.bev_decoder.fine.flow.weight == 0)
    assert zero_flow(WoTE(kit.config(), anchors)) == 0


def test_blockwise_flow_is_constant_per_cell():
    head = FineHead(
        FineBEVConfig(channels=2, flow_cell_px=4), hid=3, target_m=TARGET, num_classes=4
    )
    torch.nn.init.normal_(head.flow.weight)
    flow = head.flow_field(torch.rand(1, 3, 16, 30))
    assert flow.shape == (1, 2, 16, 30)
    block = flow[0, :, 4:8, 8:12]
    torch.testing.assert_close(block, block[:, :1, :1].expand_as(block))
    assert not torch.allclose(flow[0, :, 0, 0], flow[0, :, 4, 8])
    with pytest.raises(ValueError, match="flow_cell_px"):
        FineBEVConfig(channels=2, flow_cell_px=0)


def test_residual_futures_start_from_the_moved_current_map():
    """With the head's last layer at zero, a future is the moved map: the class that landed wins,
    the ego class is left out (it moves by its box), a pixel nothing landed on is undecided, and
    the current map is the head's alone."""
    fine_cfg = FineBEVConfig(
        channels=1,
        pools=(2,),
        motion="forward",
        flow_prior="constant_velocity",
        move_classes=True,
        residual=True,
    )
    cfg = BEVDecoderConfig(output_size=(8, 16), hidden=4, intermediate_size=(8, 8), fine=fine_cfg)
    dec = BEVSemanticDecoder(cfg, 16, (2, 2), (-32.0, 32.0, -32.0, 32.0))
    torch.nn.init.zeros_(dec.head[-1].weight)
    torch.nn.init.zeros_(dec.head[-1].bias)
    current = torch.zeros(1, 8, 8, 16)
    current[0, 1] = 1.0  # road everywhere
    current[0, :, 2, 4] = 0.0
    current[0, 5, 2, 4] = 1.0  # a car at (2, 4)
    current[0, :, 0, 8] = 0.0
    current[0, 7, 0, 8] = 1.0  # the ego at (0, 8)
    prior = torch.zeros(1, 2, 8, 16)
    prior[0, :, 2, 4] = torch.tensor([3.0, 2.0])  # the car goes 3 rows, 2 columns on
    tokens, fine = torch.randn(1, 4, 16), torch.rand(1, 1, 8, 16)
    logits, _ = dec.decode(tokens, fine, None, True, prior, current)
    drawn = logits.argmax(dim=1)[0]
    assert drawn[5, 6] == 5 and drawn[3, 3] == 1  # the car where it went, road elsewhere
    assert (drawn != 7).all()  # the ego class is not moved
    for row, col in ((2, 4), (0, 8)):  # the car left, the ego left out: nothing landed
        torch.testing.assert_close(logits[0, :, row, col], logits[0, :1, row, col].expand(8))
    assert dec.decode(tokens, fine)[0].abs().max() == 0  # the current map: the head alone
    (logits[0, 5, 5, 6]).backward()
    assert dec.fine.residual_scale.grad is not None
    with pytest.raises(ValueError, match="needs move_classes"):
        FineBEVConfig(channels=1, motion="forward", residual=True)
    with pytest.raises(ValueError, match="BEV classes"):
        FineHead(fine_cfg, hid=3, target_m=TARGET, num_classes=4)
