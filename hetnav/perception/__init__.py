"""Perception: semantic segmentation (the paper's Step 1), its data sets and training."""
