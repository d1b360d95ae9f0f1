"""WoTE end to end: shapes, train subsets, determinism, config switches, one-batch overfit."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from wote.core.config import from_dict, to_dict
from wote.model import WoTE, WoTEConfig, cpu_config, model_free_config, paper_config, wote_loss
from wote.model.layers import trajectory_distance
from wote.model.resnet import ResNet, ResNetConfig


def test_train_forward_shapes_and_subset(kit, anchors):
    torch.manual_seed(0)
    model = WoTE(kit.config(), anchors).train()
    targets = kit.targets(anchors)
    out = model(kit.features(), targets)
    b, m, s, k = 2, 8, 2, 2
    assert out.trajectory.shape == (b, 8, 3)
    assert out.refined_trajectories.shape == out.anchors.shape == (b, m, 8, 3)
    assert out.im_logits.shape == out.final_reward.shape == out.offset_im_logits.shape == (b, m)
    assert out.sim_logits.shape == (b, m, 5)
    assert out.bev_logits.shape == (b, 8, *kit.bev)
    assert out.future_bev_logits.shape == (b, s, k, 8, *kit.bev)
    # the subset holds the supervised anchors and the expert's nearest anchor
    winner = trajectory_distance(anchors[None], targets["trajectory"]).argmin(1)
    for i in range(b):
        held = set(out.anchor_index[i].tolist())
        assert set(targets["sampled_index"][i].tolist()) <= held and int(winner[i]) in held
        assert (
            out.anchor_index[i, out.sampled_position[i]].tolist()
            == targets["sampled_index"][i].tolist()
        )
    torch.testing.assert_close(out.anchors, anchors[out.anchor_index])
    torch.testing.assert_close(out.evaluated_trajectories, out.anchors)  # training scores anchors
    wote_loss(out, targets)["total"].backward()
    assert model.trajectory_encoder.mlp[0].weight.grad is not None


def test_eval_uses_all_anchors_and_is_deterministic(kit, anchors):
    outs = []
    for _ in range(2):
        torch.manual_seed(123)
        model = WoTE(kit.config(), anchors).eval()
        with torch.no_grad():
            outs.append(model(kit.features(batch=3)))
    a, b = outs
    assert a.refined_trajectories.shape == (3, kit.n_anchors, 8, 3)
    assert a.bev_logits is None and a.future_bev_logits is None
    torch.testing.assert_close(a.evaluated_trajectories, a.refined_trajectories)
    for name in ("trajectory", "final_reward", "im_logits", "sim_logits"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    chosen = a.refined_trajectories[torch.arange(3), a.final_reward.argmax(1)]
    assert torch.equal(a.trajectory, chosen)


def test_eval_with_targets_decodes_bev_and_new_anchor_count(kit, anchors):
    torch.manual_seed(0)
    model = WoTE(kit.config(eval_trajectories="anchors"), anchors).eval()
    with torch.no_grad():
        out = model(kit.features(), kit.targets(anchors))
        assert torch.equal(out.evaluated_trajectories, out.anchors)
        assert out.future_bev_logits.shape[:3] == (2, 2, 2)
        model.set_anchors(kit.anchors(40))  # unseen anchors at test time (paper Table 6)
        assert model(kit.features()).final_reward.shape == (2, 40)
    with pytest.raises(ValueError, match="anchors"):
        model.set_anchors(torch.zeros(4, 6, 3))


def test_world_model_off_is_model_free(kit, anchors):
    torch.manual_seed(0)
    cfg = model_free_config(kit.config())
    model = WoTE(cfg, anchors).train()
    assert model.world_model is None
    assert model.reward_model.conv[0].in_channels == cfg.d_model  # only B_t
    targets = kit.targets(anchors)
    out = model(kit.features(), targets)
    assert out.future_bev_logits is None
    terms = wote_loss(out, targets)
    assert "future_bev" not in terms and "sim" in terms
    with_wm = WoTE(kit.config(), anchors)
    assert with_wm.num_parameters() > model.num_parameters()


def test_other_encoders_and_steps(kit, anchors):
    from wote.model import BEVEncoderConfig, BEVRasterEncoderConfig

    cfg = kit.config(
        encoder=BEVEncoderConfig(
            kind="bev_raster", bev_raster=BEVRasterEncoderConfig(channels=(8, 16))
        ),
        tokens_hw=(4, 4),
    )
    cfg = replace(cfg, world_model=replace(cfg.world_model, num_steps=4))
    model = WoTE(cfg, anchors).train()
    out = model(kit.features(), kit.targets(anchors, steps=1))  # authors: only the 4-s target
    assert out.future_bev_logits.shape[2] == 4
    assert torch.isfinite(wote_loss(out, kit.targets(anchors, steps=1))["total"])


def test_learned_decoder_decodes_current_and_futures(kit, anchors):
    torch.manual_seed(0)
    cfg = kit.config()
    cfg = replace(cfg, bev_decoder=replace(cfg.bev_decoder, upsample="learned"))
    model = WoTE(cfg, anchors).train()
    targets = kit.targets(anchors)
    out = model(kit.features(), targets)
    assert out.bev_logits.shape[-2:] == targets["bev_semantic"].shape[-2:]
    assert out.future_bev_logits.shape[-2:] == targets["bev_semantic"].shape[-2:]
    terms = wote_loss(out, targets)
    terms["total"].backward()
    assert model.bev_decoder.learned.layers[0].weight.grad is not None
    assert model.world_model.transformer.layers[0].linear1.weight.grad.abs().sum() > 0


def test_separate_future_decoder(kit, anchors):
    torch.manual_seed(0)
    shared = WoTE(kit.config(), anchors)
    model = WoTE(kit.config(future_decoder="separate"), anchors).train()
    assert shared.future_bev_decoder is None  # the authors' state dict, unchanged
    assert set(shared.state_dict()) < set(model.state_dict())
    targets = kit.targets(anchors)
    out = model(kit.features(), targets)
    terms = wote_loss(out, targets)
    terms["future_bev"].backward()  # the futures train their own decoder only
    assert model.future_bev_decoder.head[-1].weight.grad.abs().sum() > 0
    assert model.bev_decoder.head[-1].weight.grad is None
    with pytest.raises(ValueError, match="future_decoder"):
        WoTE(kit.config(future_decoder="both"), anchors)


def test_one_batch_overfit(kit, anchors):
    torch.manual_seed(0)
    model = WoTE(kit.config(train_num_anchors=0), anchors).train()
    features, targets = kit.features(), kit.targets(anchors)
    opt = torch.optim.Adam(model.parameters(), lr=2e-3)
    losses = []
    for _ in range(50):
        terms = wote_loss(model(features, targets), targets)
        opt.zero_grad()
        terms["total"].backward()
        opt.step()
        losses.append(terms["total"].item())
    assert losses[-1] < 0.35 * losses[0], losses[::10]


def test_config_round_trip_and_image_weights(kit, anchors):
    for cfg in (paper_config(), cpu_config(), kit.config()):
        assert from_dict(WoTEConfig, to_dict(cfg)) == cfg
    model = WoTE(kit.config(), anchors.numpy())  # anchors may be a numpy array
    tf = model.cfg.encoder.transfuser
    src = ResNet(ResNetConfig(tf.image_layers, tf.image_width, num_classes=3))
    report = model.load_image_encoder_weights(src.state_dict())
    assert set(report.ignored) == {"fc.weight", "fc.bias"}
    image = model.bev_encoder.encoder.image_encoder
    assert torch.equal(image.conv1.weight, src.conv1.weight)
