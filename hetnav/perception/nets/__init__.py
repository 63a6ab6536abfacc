"""Network modules of the perception models (``nn.Module`` only: no data, no losses)."""

from hetnav.perception.nets.fasterseg import FasterSegNet, fuse_batchnorm
from hetnav.perception.nets.monodepth import MonodepthNet

__all__ = ["FasterSegNet", "MonodepthNet", "fuse_batchnorm"]
