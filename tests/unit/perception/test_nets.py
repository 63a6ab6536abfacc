"""The FasterSeg-shaped network: output shapes, batch-norm folding, size counting."""

import torch
from torch import nn

from hetnav.config import SegModelConfig
from hetnav.perception.model_io import build_model, count_macs, count_params
from hetnav.perception.nets import FasterSegNet, fuse_batchnorm

TINY = SegModelConfig(stem=(4, 6, 8), widths=(8, 12, 16), depths=(1, 1, 1), head=8)


def test_heads_and_shapes():
    torch.manual_seed(0)
    net = build_model(TINY)
    x = torch.randn(2, 3, 64, 96)
    out = net.train()(x)
    assert set(out) == {"main", "aux16", "aux32"}
    assert all(v.shape == (2, 3, 64, 96) for v in out.values())
    out = net.eval()(x)
    assert set(out) == {"main"}


def test_fused_batchnorm_gives_the_same_outputs():
    torch.manual_seed(0)
    net = FasterSegNet(3, stem=(4, 6, 8), widths=(8, 12, 16), depths=(1, 1, 1), head=8)
    for m in net.modules():  # non-trivial running statistics
        if isinstance(m, nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.2, 0.2)
    net.eval()
    x = torch.randn(1, 3, 64, 64)
    with torch.no_grad():
        ref = net(x)["main"]
        fused = fuse_batchnorm(net)(x)["main"]
    assert not any(isinstance(m, nn.BatchNorm2d) for m in net.modules())
    assert torch.allclose(ref, fused, atol=1e-4, rtol=1e-4)


def test_counts():
    net = build_model(TINY)
    assert count_params(net) == sum(p.numel() for p in net.parameters())
    conv = nn.Sequential(nn.Conv2d(3, 5, 3, padding=1))

    class One(nn.Module):
        def __init__(self):
            super().__init__()
            self.c = conv

        def forward(self, x):
            return {"main": self.c(x)}

    assert count_macs(One(), 8, 4) == 8 * 4 * 5 * 3 * 3 * 3
    # MACs scale with the pixels (up to the rounding of odd sizes at stride 32)
    assert count_macs(net, 512, 256) == 4 * count_macs(net, 256, 128)
