"""Network modules of the perception models (``nn.Module`` only: no data, no losses)."""

from hetnav.perception.nets.fasterseg import FasterSegNet, fuse_batchnorm

__all__ = ["FasterSegNet", "fuse_batchnorm"]
