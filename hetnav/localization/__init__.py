"""Localization: the odometry motion model, the likelihood-field sensor model and adaptive
Monte Carlo localization (AMCL) on an :class:`~hetnav.types.OccupancyGrid`."""

from hetnav.localization.amcl import Amcl
from hetnav.localization.estimate import PoseEstimate, estimate_pose
from hetnav.localization.likelihood import BeamSet, LikelihoodField, select_beams
from hetnav.localization.motion import diff_motion_sigmas, sample_diff_motion

__all__ = [
    "Amcl",
    "BeamSet",
    "LikelihoodField",
    "PoseEstimate",
    "diff_motion_sigmas",
    "estimate_pose",
    "sample_diff_motion",
    "select_beams",
]
