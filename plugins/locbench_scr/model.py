"""The scene-coordinate network: a residual 2D CNN over the BEV planes (torch).

Input: features [B, C, H, W] (bev.project) and cell_offsets [B, 3, H/4, W/4]. Output
[B, 4, H/4, W/4]: world xyz of each output cell's mean point in normalised units
((xyz - centre) / scale, see SceneNormalizer) and a reliability logit (sigmoid: the predicted
chance that the cell is within the inlier threshold of its true position). Encoder strides 2/4/8/16, a dilated context block at 1/16,
a decoder back to 1/4 with skip connections.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


def _conv_bn(cin: int, cout: int, stride: int = 1, dilation: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, padding=dilation, dilation=dilation,
                                   bias=False), nn.BatchNorm2d(cout))


class ResidualBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int = 1, dilation: int = 1):
        super().__init__()
        self.conv1 = _conv_bn(cin, cout, stride, dilation)
        self.conv2 = _conv_bn(cout, cout, 1, dilation)
        self.skip = (nn.Identity() if stride == 1 and cin == cout else
                     nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.conv2(F.relu(self.conv1(x))) + self.skip(x))


class SceneCoordinateNet(nn.Module):
    def __init__(self, in_channels: int, widths: tuple[int, int, int, int] = (32, 64, 128, 192),
                 head_width: int = 96):
        super().__init__()
        w1, w2, w3, w4 = widths
        self.stem = nn.Sequential(_conv_bn(in_channels, w1, stride=2), nn.ReLU(inplace=True))  # 1/2
        self.enc2 = ResidualBlock(w1, w2, stride=2)                                           # 1/4
        self.enc3 = ResidualBlock(w2, w3, stride=2)                                           # 1/8
        self.enc4 = ResidualBlock(w3, w4, stride=2)                                           # 1/16
        self.context = ResidualBlock(w4, w4, dilation=2)
        self.up3 = nn.Sequential(nn.Conv2d(w4 + w3, w3, 1, bias=False), nn.BatchNorm2d(w3),
                                 nn.ReLU(inplace=True), ResidualBlock(w3, w3))
        self.up2 = nn.Sequential(nn.Conv2d(w3 + w2 + 3, head_width, 1, bias=False),
                                 nn.BatchNorm2d(head_width), nn.ReLU(inplace=True),
                                 ResidualBlock(head_width, head_width))
        self.head = nn.Sequential(nn.Conv2d(head_width, head_width, 1), nn.ReLU(inplace=True),
                                  nn.Conv2d(head_width, 4, 1))

    def forward(self, features: torch.Tensor, cell_offsets: torch.Tensor) -> torch.Tensor:
        x2 = self.enc2(self.stem(features))
        x3 = self.enc3(x2)
        x4 = self.context(self.enc4(x3))
        y3 = self.up3(torch.cat([F.interpolate(x4, size=x3.shape[-2:], mode="nearest"), x3], 1))
        y2 = self.up2(torch.cat([F.interpolate(y3, size=x2.shape[-2:], mode="nearest"), x2,
                                 cell_offsets], 1))
        return self.head(y2)
