"""Path following."""

from hetnav.control.pure_pursuit import PurePursuit, PurePursuitConfig

__all__ = ["PurePursuit", "PurePursuitConfig"]
