"""Procedural indoor worlds: the spec, generators, obstacle library, textures, ground truth."""

from hetnav.worldgen.generators import GENERATORS, generate
from hetnav.worldgen.spec import Obstacle, Wall, WorldSpec

__all__ = ["GENERATORS", "Obstacle", "Wall", "WorldSpec", "generate"]
