"""U-Net-like decoder from the fused bottleneck back to full input resolution.

Five stages, each ``upsample x2 (bilinear) -> concat encoder skip -> 3x3 conv, BN, ReLU``,
from stride 32 to stride 1 (no skip at full resolution), then a 1x1 head.  Bilinear
upsampling followed by a convolution instead of the paper's transposed convolutions:
same receptive field, no checkerboard artefacts.  Widths stay small (the default
(96, 48, 32, 24, 16)) so that training runs on a 2-core CPU.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def conv_bn_relu(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


class UNetDecoder(nn.Module):
    """Decoder with skip connections.

    in_channels   : channels of the bottleneck map (stride 32)
    skip_channels : channels of the encoder skips at strides 2, 4, 8, 16 (that order)
    widths        : output channels at strides 16, 8, 4, 2, 1
    out_channels  : channels of the head (1 for depth, n_classes for segmentation)

    forward(x (M, in_channels, H/32, W/32), skips [(M, C_s, H/s, W/s) for s = 2, 4, 8, 16])
        -> (M, out_channels, H, W), raw (no activation)
    """

    def __init__(self, in_channels: int, skip_channels: tuple[int, ...], out_channels: int,
                 widths: tuple[int, ...] = (96, 48, 32, 24, 16)) -> None:
        super().__init__()
        if len(widths) != len(skip_channels) + 1:
            raise ValueError(f"decoder needs {len(skip_channels) + 1} widths, got {len(widths)}")
        skips = tuple(reversed(skip_channels)) + (0,)
        stages, cin = [], in_channels
        for w, s in zip(widths, skips):
            stages.append(conv_bn_relu(cin + s, w))
            cin = w
        self.stages = nn.ModuleList(stages)
        self.head = nn.Conv2d(cin, out_channels, 1)

    def forward(self, x: torch.Tensor, skips: list[torch.Tensor]) -> torch.Tensor:
        for k, stage in enumerate(self.stages):
            x = F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
            if k < len(skips):
                s = skips[-1 - k]
                x = torch.cat([x, s.to(x.dtype)], dim=1)
            x = stage(x)
        return self.head(x)
