"""Hypothesis strategies shared by the property suites (one module, DESIGN.md)."""

from __future__ import annotations

from hypothesis import strategies as st

from hetnav.worldgen.spec import Obstacle

__all__ = ["generated_worlds", "obstacles", "seeds"]

seeds = st.integers(min_value=0, max_value=2**31 - 1)

#: (generator, seed) pairs for generated worlds
generated_worlds = st.tuples(
    st.sampled_from(["corridor", "office", "hall"]), st.integers(0, 10_000)
)


@st.composite
def obstacles(draw, *, distance=(0.8, 6.0)) -> Obstacle:
    """An obstacle of any library kind in front of a robot at the origin facing +x."""
    kind = draw(st.sampled_from(["person", "chair", "table", "box", "low", "overhang", "slab"]))
    d = draw(st.floats(*distance))
    y = draw(st.floats(-0.4, 0.4)) * d
    yaw = draw(st.floats(-3.14, 3.14))
    length = draw(st.floats(0.3, 1.0))
    width = draw(st.floats(0.3, 1.0))
    if kind == "low":
        height, z_min = draw(st.floats(0.05, 0.24)), 0.0
    elif kind in ("overhang", "slab"):
        z_min = draw(st.floats(0.05, 1.2))
        height = draw(st.floats(0.03, 0.4))
    else:
        height, z_min = draw(st.floats(0.4, 1.9)), 0.0
    return Obstacle(kind, d, y, yaw, length, width, height, z_min)
