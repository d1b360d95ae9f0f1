"""ResNet: shapes, torchvision naming, state-dict round trip through a file, conv1 adaptation."""

from __future__ import annotations

import pytest
import torch

from wote.model.resnet import (
    RESNET18_LAYERS,
    RESNET34_LAYERS,
    ResNet,
    ResNetConfig,
    adapt_conv1_weight,
    load_torchvision_state_dict,
    read_state_dict,
)


def torchvision_keys(layers: tuple[int, ...], with_fc: bool) -> set[str]:
    """Parameter/buffer names of torchvision's ResNet with BasicBlocks (from its naming rules)."""
    bn = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")
    keys = {"conv1.weight", *(f"bn1.{k}" for k in bn)}
    for i, n in enumerate(layers):
        for j in range(n):
            p = f"layer{i + 1}.{j}"
            keys |= {f"{p}.conv1.weight", f"{p}.conv2.weight"}
            keys |= {f"{p}.bn1.{k}" for k in bn} | {f"{p}.bn2.{k}" for k in bn}
            if j == 0 and i > 0:
                keys |= {f"{p}.downsample.0.weight", *(f"{p}.downsample.1.{k}" for k in bn)}
    if with_fc:
        keys |= {"fc.weight", "fc.bias"}
    return keys


@pytest.mark.parametrize("layers", [RESNET18_LAYERS, RESNET34_LAYERS])
def test_names_match_torchvision(layers):
    model = ResNet(ResNetConfig(layers=layers, width=8, num_classes=10))
    assert set(model.state_dict()) == torchvision_keys(layers, with_fc=True)


def test_resnet34_size_and_stage_shapes():
    model = ResNet(ResNetConfig(layers=RESNET34_LAYERS))
    assert sum(p.numel() for p in model.parameters()) == 21_284_672  # torchvision resnet34 - fc
    small = ResNet(ResNetConfig(layers=(1, 1, 1, 1), width=4, in_channels=2))
    feats = small(torch.rand(1, 2, 64, 96))
    assert [tuple(f.shape) for f in feats] == [
        (1, 4, 16, 24),
        (1, 8, 8, 12),
        (1, 16, 4, 6),
        (1, 32, 2, 3),
    ]


def test_last_stride_one_keeps_stage_three_resolution_and_weight_names():
    torch.manual_seed(0)
    strided = ResNet(ResNetConfig(layers=(1, 1, 1, 1), width=4, in_channels=2)).eval()
    dense = ResNet(ResNetConfig(layers=(1, 1, 1, 1), width=4, in_channels=2, last_stride=1))
    dense.load_state_dict(strided.state_dict())  # same parameters, only the stride differs
    x = torch.rand(1, 2, 128, 128)
    feats = dense.eval()(x)
    assert [tuple(f.shape[-2:]) for f in feats] == [(32, 32), (16, 16), (8, 8), (8, 8)]
    torch.testing.assert_close(feats[2], strided(x)[2])  # stages 1-3 are untouched


def test_state_dict_round_trip_through_file(tmp_path):
    torch.manual_seed(0)
    src = ResNet(ResNetConfig(layers=RESNET18_LAYERS, width=8, num_classes=5)).eval()
    for m in src.modules():  # non-trivial BN statistics
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.1, 0.1)
            m.running_var.uniform_(0.5, 1.5)
    path = tmp_path / "resnet18.pth"
    torch.save({f"module.{k}": v for k, v in src.state_dict().items()}, path)  # DDP-style prefix

    dst = ResNet(ResNetConfig(layers=RESNET18_LAYERS, width=8, num_classes=5)).eval()
    report = load_torchvision_state_dict(dst, read_state_dict(path))
    assert report.ignored == () and not report.conv1_adapted
    x = torch.rand(2, 3, 32, 32)
    torch.testing.assert_close(dst(x), src(x))

    features_only = ResNet(ResNetConfig(layers=RESNET18_LAYERS, width=8)).eval()
    report = load_torchvision_state_dict(features_only, read_state_dict(path))
    assert set(report.ignored) == {"fc.weight", "fc.bias"}
    torch.testing.assert_close(
        features_only(x)[-1], dst.layer4(dst.layer3(dst.layer2(dst.layer1(dst.stem(x)))))
    )


def test_in_channels_adaptation_keeps_the_response():
    torch.manual_seed(0)
    rgb = ResNet(ResNetConfig(layers=(1, 1, 1, 1), width=8)).eval()
    gray = torch.rand(1, 1, 32, 32)
    ref = rgb(gray.expand(1, 3, 32, 32))[-1]
    for c_in in (1, 2, 6):
        model = ResNet(ResNetConfig(layers=(1, 1, 1, 1), width=8, in_channels=c_in)).eval()
        report = load_torchvision_state_dict(model, rgb.state_dict())
        assert report.conv1_adapted
        torch.testing.assert_close(model(gray.expand(1, c_in, 32, 32))[-1], ref)
    w = torch.randn(4, 3, 7, 7)
    torch.testing.assert_close(adapt_conv1_weight(w, 6)[:, 3:], w / 2)  # tiled RGB, halved
    torch.testing.assert_close(adapt_conv1_weight(w, 1), w.sum(1, keepdim=True))


def test_strict_load_names_the_problem(tmp_path):
    small = ResNet(ResNetConfig(layers=(1, 1, 1, 1), width=8))
    other = ResNet(ResNetConfig(layers=(1, 1, 1, 1), width=16))
    with pytest.raises(ValueError, match="shape mismatch"):
        load_torchvision_state_dict(small, other.state_dict())
    deeper = ResNet(ResNetConfig(layers=(2, 1, 1, 1), width=8))
    with pytest.raises(ValueError, match="unexpected"):
        load_torchvision_state_dict(small, deeper.state_dict())
    (tmp_path / "bad.pth").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match=r"bad\.pth"):
        read_state_dict(tmp_path / "bad.pth")
