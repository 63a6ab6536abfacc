"""Perception: semantic segmentation (the paper's Step 1, with its data sets and training),
monocular depth, point clouds (numpy in, numpy out)."""
