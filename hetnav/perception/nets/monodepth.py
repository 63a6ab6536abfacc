"""A Monodepth-shaped depth network (Godard, Mac Aodha and Brostow, CVPR 2017; the paper's
Step 2).

An encoder of five stride-2 stages (conv-BN-ReLU, then a residual block but in the first)
and a decoder of five upsampling stages with skip connections from the encoder; like
Monodepth, the decoder predicts a pair of disparity maps (channel 0 for the left view,
channel 1 for the right) at four scales, strides 8, 4, 2 and 1, each coarser prediction
upsampled into the next stage.
Disparities are ``max_disparity * sigmoid`` (0.3 in Monodepth), a fraction of the image
width. Modules only: no data, no losses, no numpy.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from hetnav.perception.nets.fasterseg import ConvBNReLU, ResidualBlock

__all__ = ["MonodepthNet"]

_INIT_DISP_LOGIT = -2.6  # sigmoid(-2.6) * 0.3 = 0.021


class MonodepthNet(nn.Module):
    """Image ``(N, 3, H, W)`` (H, W multiples of 32) -> disparities at four scales.

    ``forward`` returns a list ``[d0, d1, d2, d3]``, ``d_s`` of shape
    ``(N, 2, H / 2**s, W / 2**s)``: left- and right-view disparity as a fraction of width.
    """

    def __init__(
        self,
        encoder: Sequence[int] = (16, 24, 40, 64, 96),
        decoder: Sequence[int] = (48, 32, 24, 12, 8),
        max_disparity: float = 0.3,
    ) -> None:
        super().__init__()
        if len(encoder) != 5 or len(decoder) != 5:
            raise ValueError("encoder and decoder: five stages each")
        self.max_disparity = float(max_disparity)
        enc: list[nn.Module] = []
        c_prev = 3
        for i, c in enumerate(encoder):
            # the first stage, at half resolution, is a single convolution (speed)
            extra = [ResidualBlock(c)] if i > 0 else []
            enc.append(nn.Sequential(ConvBNReLU(c_prev, c, 3, 2), *extra))
            c_prev = c
        self.encoder = nn.ModuleList(enc)
        # decoder stage i upsamples to stride 2**(4 - i): 16, 8, 4, 2, 1
        skips = [*encoder[3::-1], 0]
        self.upconv = nn.ModuleList()
        self.iconv = nn.ModuleList()
        self.disp = nn.ModuleDict()
        for i, (c, skip) in enumerate(zip(decoder, skips, strict=True)):
            self.upconv.append(ConvBNReLU(c_prev, c))
            with_disp = i >= 2  # stages at strides 4, 2 and 1 see the coarser disparity
            self.iconv.append(ConvBNReLU(c + skip + (2 if with_disp else 0), c))
            if i >= 1:  # strides 8, 4, 2, 1 predict
                head = nn.Conv2d(c, 2, 3, 1, 1)
                # start near 2 % of the width (about 3 m at the robot camera's geometry)
                nn.init.constant_(head.bias, _INIT_DISP_LOGIT)
                self.disp[str(4 - i)] = head
            c_prev = c

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        feats = []
        for stage in self.encoder:
            x = stage(x)
            feats.append(x)
        skips = [*feats[3::-1], None]
        outs: dict[int, torch.Tensor] = {}
        prev_disp: torch.Tensor | None = None
        for i in range(5):
            x = self.upconv[i](F.interpolate(x, scale_factor=2.0, mode="nearest"))
            parts = [x]
            if skips[i] is not None:
                parts.append(skips[i])
            if prev_disp is not None:
                parts.append(F.interpolate(prev_disp, scale_factor=2.0, mode="nearest"))
            x = self.iconv[i](torch.cat(parts, 1) if len(parts) > 1 else x)
            if i >= 1:
                s = 4 - i
                d = self.max_disparity * torch.sigmoid(self.disp[str(s)](x))
                outs[s] = d
                prev_disp = d
        return [outs[s] for s in range(4)]
