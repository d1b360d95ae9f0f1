"""A small ResNet (BasicBlock) with torchvision parameter names, and a strict weight loader.

The layout follows He et al. (2016), "Deep Residual Learning": a 7x7/2 stem convolution, a 3x3/2
max-pool, four stages of BasicBlocks (strides 1, 2, 2, 2) and an optional classifier. Parameter
names are those of torchvision's (and timm's) ResNets: ``conv1``, ``bn1``, ``layer1.0.conv1``,
``layer1.0.bn1``, ``layer2.0.downsample.0`` (1x1 conv), ``layer2.0.downsample.1`` (BN), ..., ``fc``,
so a state dict saved from torchvision's ``resnet18`` / ``resnet34`` loads unchanged.

Width and input channels are configurable, so the same class gives the paper's ResNet-34 (width 64,
stage channels 64/128/256/512) and a tiny CPU network. Pretrained weights only fit width 64.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import Tensor, nn

RESNET18_LAYERS = (2, 2, 2, 2)
RESNET34_LAYERS = (3, 4, 6, 3)


@dataclass(frozen=True)
class ResNetConfig:
    layers: tuple[int, int, int, int] = RESNET34_LAYERS  # BasicBlocks per stage
    width: int = 64  # channels of stage 1; stage i has width * 2**i
    in_channels: int = 3
    num_classes: int = 0  # 0: no classifier (``fc``), the model is a feature extractor
    # stride of stage 4: 1 keeps stage 3's resolution (output stride 16 instead of 32), e.g. an
    # 8 x 8 BEV map from a 128 x 128 LiDAR grid; the weights are the same either way
    last_stride: int = 2


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with a residual connection (1x1 projection when the shape changes)."""

    def __init__(self, c_in: int, c_out: int, stride: int):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.downsample: nn.Module | None = None
        if stride != 1 or c_in != c_out:
            self.downsample = nn.Sequential(
                nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out)
            )

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class ResNet(nn.Module):
    """ResNet with BasicBlocks. ``forward`` returns the four stage outputs (strides 4, 8, 16, 32;
    the last 16 with ``last_stride=1``),
    or class logits when ``num_classes > 0``; ``stem`` and ``stages`` allow stepping stage by stage
    (the TransFuser backbone fuses between stages)."""

    def __init__(self, config: ResNetConfig):
        super().__init__()
        self.config = config
        w = config.width
        self.conv1 = nn.Conv2d(config.in_channels, w, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(w)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.channels = tuple(w * 2**i for i in range(4))  # (w, 2w, 4w, 8w)
        c_prev = w
        for i, (n_blocks, c) in enumerate(zip(config.layers, self.channels)):
            stride = 1 if i == 0 else (config.last_stride if i == 3 else 2)
            blocks = [
                BasicBlock(c_prev if j == 0 else c, c, stride if j == 0 else 1)
                for j in range(n_blocks)
            ]
            setattr(self, f"layer{i + 1}", nn.Sequential(*blocks))
            c_prev = c
        if config.num_classes > 0:
            self.avgpool = nn.AdaptiveAvgPool2d(1)
            self.fc = nn.Linear(self.channels[-1], config.num_classes)
        self._init_weights()

    def _init_weights(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    @property
    def stages(self) -> list[nn.Sequential]:
        return [self.layer1, self.layer2, self.layer3, self.layer4]

    def stem(self, x: Tensor) -> Tensor:
        """(B, C_in, H, W) -> (B, w, H/4, W/4)."""
        return self.maxpool(self.relu(self.bn1(self.conv1(x))))

    def forward(self, x: Tensor) -> list[Tensor] | Tensor:
        x = self.stem(x)
        feats = []
        for stage in self.stages:
            x = stage(x)
            feats.append(x)  # (B, w*2**i, H/2**(i+2), W/2**(i+2))
        if self.config.num_classes > 0:
            return self.fc(torch.flatten(self.avgpool(x), 1))  # (B, num_classes)
        return feats


def adapt_conv1_weight(weight: Tensor, in_channels: int) -> Tensor:
    """Adapt a (C_out, C_src, k, k) first-layer kernel to ``in_channels`` input channels.

    - ``in_channels`` a multiple of ``C_src`` (e.g. 6 for two stacked RGB frames): tile the kernel
      and scale by C_src / in_channels;
    - otherwise (e.g. 1 or 2 LiDAR channels): average over the source channels, repeat, and scale
      by C_src / in_channels.
    Either way an input whose channels are all equal to the same image gives the same response as
    the source kernel on that image replicated over its C_src channels.
    """
    c_src = weight.shape[1]
    if in_channels == c_src:
        return weight
    if in_channels % c_src == 0:
        tiled = weight.repeat(1, in_channels // c_src, 1, 1)
    else:
        tiled = weight.mean(1, keepdim=True).repeat(1, in_channels, 1, 1)
    return tiled * (c_src / in_channels)


@dataclass(frozen=True)
class LoadReport:
    """What ``load_torchvision_state_dict`` did: keys ignored and whether conv1 was adapted."""

    ignored: tuple[str, ...]
    conv1_adapted: bool


def load_torchvision_state_dict(model: ResNet, state_dict: Mapping[str, Tensor]) -> LoadReport:
    """Strictly load a torchvision-format ResNet state dict into ``model``.

    Accepted differences (anything else raises ``ValueError`` naming the keys): a ``module.`` or
    ``model.`` prefix; ``fc.*`` when the model has no classifier (ignored); ``num_batches_tracked``
    missing; a first conv with a different number of input channels (``adapt_conv1_weight``).
    Unlike the authors' ``strict=False`` load (wote_spec.md §12.1 item 13), a wrong file cannot
    silently leave random weights.
    """
    sd = {_strip_prefix(k): v for k, v in state_dict.items()}
    own = model.state_dict()
    ignored = [k for k in sd if k.startswith("fc.") and "fc.weight" not in own]
    sd = {k: v for k, v in sd.items() if k not in ignored}
    adapted = False
    w = sd.get("conv1.weight")
    if w is not None and w.shape[1] != model.config.in_channels:
        sd["conv1.weight"] = adapt_conv1_weight(w, model.config.in_channels)
        adapted = True
    missing = [k for k in own if k not in sd and not k.endswith("num_batches_tracked")]
    unexpected = [k for k in sd if k not in own]
    bad_shape = [
        f"{k}: file {tuple(sd[k].shape)} vs model {tuple(own[k].shape)}"
        for k in own
        if k in sd and sd[k].shape != own[k].shape
    ]
    if missing or unexpected or bad_shape:
        raise ValueError(
            f"ResNet state dict does not fit (width {model.config.width}, layers "
            f"{model.config.layers}): missing {missing[:5]}{'...' if len(missing) > 5 else ''}, "
            f"unexpected {unexpected[:5]}{'...' if len(unexpected) > 5 else ''}, "
            f"shape mismatch {bad_shape[:5]}"
        )
    model.load_state_dict(sd, strict=False)  # only num_batches_tracked may be absent
    return LoadReport(ignored=tuple(ignored), conv1_adapted=adapted)


def read_state_dict(path: str | Path) -> dict[str, Tensor]:
    """Read a state dict saved with ``torch.save`` (tensors only; a ``state_dict`` entry of a
    checkpoint dict is unwrapped). For the user side: the model itself never opens files."""
    path = Path(path)
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise ValueError(f"{path}: cannot read a torch state dict: {e}") from e
    if isinstance(obj, dict) and isinstance(obj.get("state_dict"), dict):
        obj = obj["state_dict"]
    if not isinstance(obj, dict) or not all(isinstance(v, Tensor) for v in obj.values()):
        raise ValueError(f"{path}: expected a dict of tensors (a state dict)")
    return obj


def _strip_prefix(key: str) -> str:
    for prefix in ("module.", "model."):
        if key.startswith(prefix):
            return key[len(prefix) :]
    return key
