"""Simulation: PyBullet client, scene building, the robot, its sensors and ``NavEnv``."""

from hetnav.sim.env import NavEnv

__all__ = ["NavEnv"]
