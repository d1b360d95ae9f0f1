"""Shapes and small exact cases of the WoTE building blocks."""

from __future__ import annotations

import math

import pytest
import torch

from wote.model.backbones import (
    BEVEncoderConfig,
    BEVRasterEncoderConfig,
    BEVStateEncoder,
    LiDAREncoderConfig,
)
from wote.model.bev_decoder import (
    BEVDecoderConfig,
    BEVSemanticDecoder,
    crop_slices,
    token_window,
    upsample_stages,
)
from wote.model.reward import RewardConfig, RewardModel, final_reward
from wote.model.trajectory import TrajectoryConfig, TrajectoryEncoder, TrajectoryRefinement
from wote.model.world_model import BEVWorldModel, WorldModelConfig, splat_weights


def test_encoders_produce_bev_tokens(kit):
    cfg = kit.config()
    f = kit.features(batch=2)
    tf = BEVStateEncoder(cfg.encoder, 32, (2, 2))
    assert tf.encoder(f).shape == (2, 64, 2, 2)  # LiDAR layer4 after fusion: 8 * width
    assert tf(f).shape == (2, 4, 32)
    lidar = BEVStateEncoder(
        BEVEncoderConfig(
            kind="lidar", lidar=LiDAREncoderConfig(layers=(1, 1, 1, 1), width=4, lidar_channels=2)
        ),
        32,
        (2, 2),
    )
    assert lidar(f).shape == (2, 4, 32)
    raster = BEVStateEncoder(
        BEVEncoderConfig(
            kind="bev_raster", bev_raster=BEVRasterEncoderConfig(in_channels=8, channels=(8, 16))
        ),
        32,
        (4, 4),
    )
    assert raster.encoder(f).shape == (2, 16, 4, 8)
    assert raster(f).shape == (2, 16, 32)
    assert raster.extent_m == (0.0, 32.0, -32.0, 32.0)
    with pytest.raises(KeyError, match="camera"):
        tf({"lidar": f["lidar"]})
    with pytest.raises(ValueError, match="unknown BEV encoder"):
        BEVStateEncoder(BEVEncoderConfig(kind="radar"), 32, (2, 2))


def test_trajectory_encoder_and_refinement_shapes():
    cfg = TrajectoryConfig(
        te_hidden=16,
        te_layers=1,
        te_heads=2,
        te_ffn=32,
        refine_layers=1,
        refine_heads=2,
        refine_ffn=32,
        offset_hidden=32,
        score_hidden=8,
    )
    te, refine = TrajectoryEncoder(cfg, 16), TrajectoryRefinement(cfg, 16)
    action = te(torch.randn(3, 5, 8, 3), torch.randn(3, 16))
    assert action.shape == (3, 5, 16)
    offset, score = refine(action, torch.randn(3, 4, 16))
    assert offset.shape == (3, 5, 8, 3) and score.shape == (3, 5)
    assert offset[..., 2].abs().max() <= math.pi


def test_splat_weights():
    extent = (-32.0, 32.0, -32.0, 32.0)
    xy = torch.tensor([[0.0, 0.0], [-28.0, -28.0], [31.9, 0.0], [40.0, 0.0], [4.0, -4.0]])
    w = splat_weights(xy, (8, 8), extent).view(5, 8, 8)
    assert torch.allclose(w[0, 3:5, 3:5], torch.full((2, 2), 0.25))  # ego at the 4-cell corner
    assert w[1, 0, 0] == 1.0  # centre of cell (0, 0)
    assert torch.isclose(w[2, 7].sum(), torch.tensor(1.0))  # edge: clamped to the last row
    assert w[3].sum() == 0  # outside the extent: dropped
    assert w[4, 4, 3] == 1.0  # (4, -4) is the centre of row 4, column 3
    front = splat_weights(torch.zeros(1, 2), (4, 8), (0.0, 32.0, -32.0, 32.0)).view(4, 8)
    assert torch.allclose(front[0, 3:5], torch.tensor([0.5, 0.5]))  # front-only raster grid


@pytest.mark.parametrize("steps", [1, 2, 4])
def test_world_model_recurrence(steps):
    cfg = WorldModelConfig(num_steps=steps, n_layer=1, n_head=2, d_ffn=32)
    wm = BEVWorldModel(cfg, 16, (2, 2), (-32.0, 32.0, -32.0, 32.0))
    states, actions = wm(torch.randn(6, 4, 16), torch.randn(6, 16), torch.randn(6, 8, 3))
    assert len(states) == len(actions) == steps + 1
    assert all(s.shape == (6, 4, 16) for s in states)
    assert all(a.shape == (6, 16) for a in actions)
    with pytest.raises(ValueError, match="divide"):
        BEVWorldModel(WorldModelConfig(num_steps=3), 16, (2, 2), (-32.0, 32.0, -32.0, 32.0))(
            torch.randn(1, 4, 16), torch.randn(1, 16), torch.randn(1, 8, 3)
        )


def test_reward_model_shapes():
    rm = RewardModel(RewardConfig(head_hidden=8), 16, 3, (2, 2))
    im, sim = rm([torch.randn(6, 4, 16)] * 3, [torch.randn(6, 16)] * 3)
    assert im.shape == (6,) and sim.shape == (6, 5)
    assert rm.conv[0].in_channels == 48  # (K + 1) c


@pytest.mark.parametrize("dilation, reaches", [(1, False), (2, True)])
def test_reward_conv_dilation_sets_the_receptive_field(dilation, reaches):
    torch.manual_seed(0)
    rm = RewardModel(RewardConfig(head_hidden=8, conv_dilation=dilation), 4, 1, (8, 8)).eval()
    convs = rm.conv[:-1]  # without the global pooling
    x = torch.randn(1, 4, 8, 8)
    y = x.clone()
    y[..., 0, 0] += 10.0  # a corner cell, 4 cells (diagonally) from the ego cell (4, 4)
    changed = (convs(x) - convs(y)).abs()[0, :, 4, 4].max() > 0
    assert bool(changed) == reaches
    with pytest.raises(ValueError, match="conv_dilation"):
        RewardModel(RewardConfig(conv_dilation=0), 4, 1, (8, 8))


def test_final_reward_hand_computed():
    im = torch.tensor([[0.0, math.log(3.0)]])  # softmax -> (0.25, 0.75)
    p = torch.tensor([0.9, 0.8, 0.7, 0.6, 0.5])  # NC, DAC, EP, TTC, comfort
    sim = torch.log(p / (1 - p)).expand(1, 2, 5)
    r = final_reward(im, sim, (0.1, 0.5, 0.5, 1.0))
    weighted = 5 * 0.6 + 2 * 0.5 + 5 * 0.7
    base = 0.5 * math.log(0.9) + 0.5 * math.log(0.8) + math.log(weighted)
    expected = torch.tensor([[0.1 * math.log(0.25) + base, 0.1 * math.log(0.75) + base]])
    torch.testing.assert_close(r, expected)
    assert final_reward(im, torch.full((1, 2, 5), -200.0), (0.1, 0.5, 0.5, 1.0)).isfinite().all()


def test_bev_decoder_shapes_and_crop():
    cfg = BEVDecoderConfig(output_size=(16, 32), hidden=8, intermediate_size=(8, 8))
    dec = BEVSemanticDecoder(cfg, 16, (2, 2), (-32.0, 32.0, -32.0, 32.0))
    assert dec(torch.randn(3, 4, 16)).shape == (3, 8, 16, 32)
    assert crop_slices((64, 64), (-32, 32, -32, 32), (0, 32, -32, 32)) == (
        slice(32, 64),
        slice(0, 64),
    )
    with pytest.raises(ValueError, match="not inside"):
        BEVSemanticDecoder(cfg, 16, (2, 2), (0.0, 16.0, -32.0, 32.0))


def test_learned_decoder_window_stages_and_shape():
    extent, target = (-32.0, 32.0, -32.0, 32.0), (0.0, 32.0, -32.0, 32.0)
    # rows 4..7 cover x in [0, 32); one token of context behind: rows 3..7
    assert token_window((8, 8), extent, target) == (
        (slice(3, 8), slice(0, 8)),
        (-8.0, 32.0, -32.0, 32.0),
    )
    assert upsample_stages(8.0, 0.5) == 4
    assert upsample_stages(8.0, 0.3) == 5
    assert upsample_stages(0.5, 0.5) == 0
    cfg = BEVDecoderConfig(output_size=(64, 128), hidden=8, upsample="learned")
    dec = BEVSemanticDecoder(cfg, 16, (8, 8), extent)
    assert dec(torch.randn(2, 64, 16)).shape == (2, 8, 64, 128)
    with pytest.raises(ValueError, match="upsample"):
        BEVDecoderConfig(upsample="nearest")


def test_learned_decoder_is_local():
    """A token decodes its own patch: changing it changes pixels within the receptive field
    (8 m beyond its 8 m cell here) and nowhere else; a token behind the window changes nothing."""
    torch.manual_seed(0)
    cfg = BEVDecoderConfig(output_size=(64, 128), hidden=8, upsample="learned")
    dec = BEVSemanticDecoder(cfg, 16, (8, 8), (-32.0, 32.0, -32.0, 32.0)).eval()
    tokens = torch.randn(1, 64, 16)
    base = dec(tokens)
    bumped = tokens.clone()
    bumped[0, 6 * 8 + 3] += 5.0  # token row 6, col 3: x in [16, 24), y in [-8, 0) m
    changed = (dec(bumped) - base).abs().amax(dim=(0, 1)) > 1e-6  # (64, 128), 0.5 m pixels
    rows, cols = changed.nonzero(as_tuple=True)
    assert changed[32:48, 48:64].any()  # inside the cell
    assert rows.min() >= (16 - 8) * 2 and rows.max() < (24 + 8) * 2
    assert cols.min() >= (-8 - 8 + 32) * 2 and cols.max() < (0 + 8 + 32) * 2
    behind = tokens.clone()
    behind[0, 0:8] += 5.0  # token row 0: x in [-32, -24) m, outside the window
    assert torch.equal(dec(behind), base)


def test_learned_decoder_can_draw_a_car():
    """Fitted to one map, the learned decoder draws a 2 m x 4.5 m box from a single 8 m token."""
    torch.manual_seed(0)
    cfg = BEVDecoderConfig(
        output_size=(16, 32), hidden=8, upsample="learned", target_extent_m=(0.0, 8.0, -8.0, 8.0)
    )
    dec = BEVSemanticDecoder(cfg, 16, (2, 2), (-8.0, 8.0, -8.0, 8.0))
    tokens = torch.randn(1, 4, 16, requires_grad=True)
    target = torch.zeros(1, 16, 32, dtype=torch.long)
    target[0, 3:12, 20:24] = 5  # a vehicle: 4.5 m x 2 m at 0.5 m pixels
    opt = torch.optim.Adam([*dec.parameters(), tokens], lr=1e-2)
    for _ in range(300):
        opt.zero_grad()
        torch.nn.functional.cross_entropy(dec(tokens), target).backward()
        opt.step()
    pred = dec(tokens).argmax(1)
    car, hit = target == 5, pred == 5
    assert (car & hit).sum() / (car | hit).sum() > 0.8


def test_transfuser_with_different_branch_widths(kit):
    from wote.model.transfuser import TransFuserConfig, TransFuserEncoder

    cfg = TransFuserConfig(
        image_layers=(1, 1, 1, 1),
        lidar_layers=(1, 1, 1, 1),
        image_width=8,
        lidar_width=4,
        lidar_channels=2,
        image_anchors=(1, 4),
        lidar_anchors=(2, 2),
        n_layer=1,
        n_head=2,
        block_exp=2,
    )
    enc = TransFuserEncoder(cfg)
    out = enc(kit.features())
    assert out.shape == (2, 32, 2, 2) and enc.out_channels == 32
