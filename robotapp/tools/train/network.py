"""GoogLeNet-xxs Fast R-CNN (paper III-B; backbone from Mees et al. 2016), plain torch.

Backbone, 21 convolutional and 6 max-pooling layers (every convolution is followed by
batch normalisation and ReLU; at export the normalisation is folded into the
convolution, so the ONNX graph has exactly these 21 convolutions)::

    conv1  7x7/2, 3 -> 16          pool1 3x3/2            stride 4
    conv2  1x1, 16 -> 16
    conv3  3x3, 16 -> 48           pool2 3x3/2            stride 8
    inception 3a (48 -> 64)        6 conv + 1 pool (its pool branch)
    inception 3b (64 -> 96)        6 conv + 1 pool
    pool3 3x3/2                                           stride 16
    inception 4a (96 -> 64)        6 conv + 1 pool

    3 + 3 x 6 = 21 convolutions, 3 + 3 = 6 max-poolings.

Options (``robotapp train --feature-stride 8 --width 1.5``): stride 8 puts pool3 at
stride 1 (still 6 max-poolings; RoI Align at 1/8), ``width`` multiplies every
channel count. The defaults are the shipped model's.

An inception module (Szegedy et al. 2015) concatenates four branches: 1x1; 1x1 -> 3x3;
1x1 -> 5x5; 3x3/1 max-pool -> 1x1. Widths are GoogLeNet's divided by ~8 ("xxs"), sized
so that 450 ROIs run within the laptop's time budget on two cores.

Head, per ROI (x1, y1, x2, y2 in input pixels)::

    RoIAlign 6x6 (1/16, 2x2 samples, avg) -> flatten (64 * 36) -> fc 256 + ReLU
        -> cls 6 (background + 5 classes; softmax at inference)
        -> bbox 24 (normalised deltas per class)

Batch normalisation, where the paper fine-tuned a pre-trained net: we train from
scratch (no ImageNet weights for a depth-jet network of this shape exist here), and
with the paper's SGD learning rate 0.001 a plain network from scratch would need far
more iterations than a CPU affords. Weights: He-normal for convolutions and fc,
N(0, 0.01) for the class head, N(0, 0.001) for the box head (Fast R-CNN), biases 0.
"""

from __future__ import annotations

import torch
from torch import nn

from robotapp.tools.train.roi_align import RoIAlign

STRIDE = 16
POOL = 6
HIDDEN = 256
N_CLASSES = 6


class ConvBN(nn.Sequential):
    """Conv2d (no bias) -> BatchNorm2d -> ReLU; folded into one Conv + Relu at export."""

    def __init__(self, cin: int, cout: int, kernel: int, stride: int = 1) -> None:
        super().__init__(
            nn.Conv2d(cin, cout, kernel, stride=stride, padding=kernel // 2, bias=False),
            nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True),
        )


def max_pool(stride: int) -> nn.MaxPool2d:
    """3x3 max-pooling, padding 1 (pads with -inf, as ONNX MaxPool)."""
    return nn.MaxPool2d(3, stride=stride, padding=1)


class Inception(nn.Module):
    """Four branches, concatenated on channels: b1 1x1; b2 1x1 -> 3x3; b3 1x1 -> 5x5;
    b4 3x3/1 max-pool -> 1x1. Output channels c1 + c3 + c5 + cp."""

    def __init__(self, cin: int, c1: int, r3: int, c3: int, r5: int, c5: int, cp: int):
        super().__init__()
        self.b1 = ConvBN(cin, c1, 1)
        self.b2 = nn.Sequential(ConvBN(cin, r3, 1), ConvBN(r3, c3, 3))
        self.b3 = nn.Sequential(ConvBN(cin, r5, 1), ConvBN(r5, c5, 5))
        self.b4 = nn.Sequential(max_pool(1), ConvBN(cin, cp, 1))
        self.out_channels = c1 + c3 + c5 + cp

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.b1(x), self.b2(x), self.b3(x), self.b4(x)], dim=1)


class Backbone(nn.Sequential):
    """GoogLeNet-xxs up to inception 4a (module docstring); output stride
    ``feature_stride`` (16, or 8 with pool3 at stride 1); channel widths times
    ``width``."""

    def __init__(self, feature_stride: int = 16, width: float = 1.0) -> None:
        if feature_stride not in (8, 16):
            raise ValueError(f"feature_stride must be 8 or 16, got {feature_stride}")

        def c(n: int) -> int:
            return max(4, round(n * width))

        a = Inception(c(48), c(16), c(16), c(24), c(8), c(12), c(12))
        b = Inception(a.out_channels, c(24), c(24), c(40), c(8), c(16), c(16))
        d = Inception(b.out_channels, c(16), c(16), c(24), c(8), c(12), c(12))
        super().__init__(
            ConvBN(3, c(16), 7, stride=2),
            max_pool(2),
            ConvBN(c(16), c(16), 1),
            ConvBN(c(16), c(48), 3),
            max_pool(2),
            a,
            b,
            max_pool(2 if feature_stride == 16 else 1),
            d,
        )
        self.out_channels = d.out_channels
        self.stride = feature_stride


class FastRCNN(nn.Module):
    """image (N, 3, H, W) normalised, rois (R, 5) -> logits (R, 6), deltas (R, 24)."""

    def __init__(self, feature_stride: int = 16, width: float = 1.0) -> None:
        super().__init__()
        self.backbone = Backbone(feature_stride, width)
        self.roi_align = RoIAlign((POOL, POOL), 1.0 / feature_stride, 2)
        self.fc = nn.Linear(self.backbone.out_channels * POOL * POOL, HIDDEN)
        self.cls = nn.Linear(HIDDEN, N_CLASSES)
        self.bbox = nn.Linear(HIDDEN, 4 * N_CLASSES)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_in", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)
        nn.init.kaiming_normal_(self.fc.weight, mode="fan_in", nonlinearity="relu")
        nn.init.zeros_(self.fc.bias)
        nn.init.normal_(self.cls.weight, std=0.01)
        nn.init.zeros_(self.cls.bias)
        nn.init.normal_(self.bbox.weight, std=0.001)
        nn.init.zeros_(self.bbox.bias)

    def forward(self, image: torch.Tensor, rois: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features = self.backbone(image)
        pooled = self.roi_align(features, rois).flatten(1)
        hidden = torch.relu(self.fc(pooled))
        return self.cls(hidden), self.bbox(hidden)


def count_layers(model: nn.Module) -> tuple[int, int]:
    """(convolutions, max-poolings) in ``model``."""
    convs = sum(isinstance(m, nn.Conv2d) for m in model.modules())
    pools = sum(isinstance(m, nn.MaxPool2d) for m in model.modules())
    return convs, pools
