"""Perception: segmentation, monocular depth, point clouds (numpy in, numpy out)."""
