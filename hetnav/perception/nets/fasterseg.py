"""A FasterSeg-shaped segmentation network (Chen et al., ICLR 2020; the paper's Step 1).

FasterSeg's searched space, kept here by hand instead of by architecture search: a stem that
downsamples the image to stride 8, then a multi-resolution trunk with branches at strides 8,
16 and 32; the coarse branches are upsampled and fused into the stride-8 head, whose logits
are upsampled bilinearly to the input size. Auxiliary heads on the stride-16 and stride-32
branches give the deep supervision of FasterSeg's training (weight 0.2 in the loss).

The teacher and the student share this class; the teacher is wider and deeper
(:class:`hetnav.config.SegModelConfig`). Modules only: no data, no losses, no numpy.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["ConvBNReLU", "FasterSegNet", "ResidualBlock", "SegOutput", "fuse_batchnorm"]


class ConvBNReLU(nn.Sequential):
    """``k x k`` convolution, batch norm, ReLU."""

    def __init__(self, c_in: int, c_out: int, k: int = 3, stride: int = 1) -> None:
        super().__init__(
            nn.Conv2d(c_in, c_out, k, stride, padding=k // 2, bias=False),
            nn.BatchNorm2d(c_out),
            nn.ReLU(inplace=True),
        )


class ResidualBlock(nn.Module):
    """FasterSeg's ``conv 3x3 x2`` operator: two 3x3 conv-BN layers with an identity skip."""

    def __init__(self, c: int) -> None:
        super().__init__()
        self.conv1 = ConvBNReLU(c, c)
        self.conv2 = nn.Conv2d(c, c, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(x + self.bn2(self.conv2(self.conv1(x))), inplace=True)


def _stage(c_in: int, c_out: int, depth: int, stride: int) -> nn.Sequential:
    layers: list[nn.Module] = [ConvBNReLU(c_in, c_out, 3, stride)]
    layers += [ResidualBlock(c_out) for _ in range(depth)]
    return nn.Sequential(*layers)


class _Head(nn.Module):
    """3x3 conv-BN-ReLU then a 1x1 classifier."""

    def __init__(self, c_in: int, c_mid: int, n_classes: int) -> None:
        super().__init__()
        self.conv = ConvBNReLU(c_in, c_mid)
        self.cls = nn.Conv2d(c_mid, n_classes, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.cls(self.conv(x))


class SegOutput(dict):
    """Training outputs: ``"main"`` and, in training mode, ``"aux16"`` and ``"aux32"``
    logits, each ``(B, C, H, W)`` at the input size."""


class FasterSegNet(nn.Module):
    """Stem to stride 8, branches at strides 8, 16, 32, fused into the stride-8 head.

    Parameters
    ----------
    n_classes : number of output classes
    stem : channels of the three stride-2 stem convolutions (the third reaches stride 8)
    widths : channels of the stride-8, -16 and -32 branches
    depths : residual blocks in each branch
    head : channels of the fusion head
    refine : channels of an optional stride-4 refinement (0: none, FasterSeg's own head):
        the head's features, upsampled to stride 4 and joined with the stem's stride-4
        features, go through one more 3x3 convolution before the classifier, which sharpens
        boundaries for a few percent more multiply-adds
    """

    def __init__(
        self,
        n_classes: int,
        stem: Sequence[int] = (16, 24, 32),
        widths: Sequence[int] = (32, 64, 96),
        depths: Sequence[int] = (1, 2, 2),
        head: int = 32,
        refine: int = 0,
    ) -> None:
        super().__init__()
        s1, s2, s3 = stem
        w8, w16, w32 = widths
        d8, d16, d32 = depths
        self.stem = nn.Sequential(
            ConvBNReLU(3, s1, 3, 2),
            ConvBNReLU(s1, s2, 3, 2),
            ConvBNReLU(s2, s3, 3, 2),
        )
        self.branch8 = _stage(s3, w8, d8, 1)
        self.branch16 = _stage(w8, w16, d16, 2)
        self.branch32 = _stage(w16, w32, d32, 2)
        # top-down fusion: 32 -> 16 -> 8 (FasterSeg's feature aggregation head)
        self.lat32 = ConvBNReLU(w32, w16, 1)
        self.fuse16 = ConvBNReLU(w16, w16)
        self.lat16 = ConvBNReLU(w16, w8, 1)
        self.head = _Head(2 * w8, head, n_classes)
        self.refine = refine
        if refine:
            self.head.cls = nn.Identity()  # the classifier moves to stride 4
            self.skip4 = ConvBNReLU(s2, refine, 1)
            self.lat8 = ConvBNReLU(head, refine, 1)
            self.head4 = _Head(2 * refine, refine, n_classes)
        self.aux16 = _Head(w16, max(w16 // 2, n_classes), n_classes)
        self.aux32 = _Head(w32, max(w32 // 2, n_classes), n_classes)

    def forward(self, x: torch.Tensor) -> SegOutput:
        """``x (B, 3, H, W)`` normalised image, ``H`` and ``W`` multiples of 32."""
        size = x.shape[-2:]
        f4 = self.stem[1](self.stem[0](x))
        f8 = self.branch8(self.stem[2](f4))
        f16 = self.branch16(f8)
        f32 = self.branch32(f16)
        up32 = F.interpolate(self.lat32(f32), size=f16.shape[-2:], mode="bilinear")
        g16 = self.fuse16(f16 + up32)
        up16 = F.interpolate(self.lat16(g16), size=f8.shape[-2:], mode="bilinear")
        logits = self.head(torch.cat([f8, up16], dim=1))
        if self.refine:
            up8 = F.interpolate(self.lat8(logits), size=f4.shape[-2:], mode="bilinear")
            logits = self.head4(torch.cat([self.skip4(f4), up8], dim=1))
        out = SegOutput(main=F.interpolate(logits, size=size, mode="bilinear"))
        if self.training:
            out["aux16"] = F.interpolate(self.aux16(g16), size=size, mode="bilinear")
            out["aux32"] = F.interpolate(self.aux32(f32), size=size, mode="bilinear")
        return out


def _fold(conv: nn.Conv2d, bn: nn.BatchNorm2d) -> nn.Conv2d:
    """A convolution computing ``bn(conv(x))`` with ``bn``'s running statistics."""
    fused = nn.Conv2d(
        conv.in_channels,
        conv.out_channels,
        conv.kernel_size,
        conv.stride,
        conv.padding,
        conv.dilation,
        conv.groups,
        bias=True,
    )
    scale = bn.weight.detach() / torch.sqrt(bn.running_var + bn.eps)
    fused.weight.data = conv.weight.detach() * scale[:, None, None, None]
    bias = conv.bias.detach() if conv.bias is not None else torch.zeros_like(bn.running_mean)
    fused.bias.data = (bias - bn.running_mean) * scale + bn.bias.detach()
    return fused


@torch.no_grad()
def fuse_batchnorm(model: FasterSegNet) -> FasterSegNet:
    """Fold every batch norm into the convolution before it, in place (inference only: the
    model must be in eval mode). The outputs stay the same to float rounding."""
    if model.training:
        raise ValueError("fuse_batchnorm: put the model in eval mode first")
    for m in model.modules():
        if isinstance(m, ConvBNReLU) and isinstance(m[1], nn.BatchNorm2d):
            m[0] = _fold(m[0], m[1])
            m[1] = nn.Identity()
        elif isinstance(m, ResidualBlock) and isinstance(m.bn2, nn.BatchNorm2d):
            m.conv2 = _fold(m.conv2, m.bn2)
            m.bn2 = nn.Identity()
    return model
