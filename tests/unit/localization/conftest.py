"""A small line-segment world and its occupancy grid, for the localization unit tests."""

from __future__ import annotations

import numpy as np
import pytest

from hetnav.mapping.synthetic import room_segments
from hetnav.types import OccupancyGrid, Pose2D

#: an 8 x 6 m room with three boxes placed without symmetry
ROOM_W_M, ROOM_H_M = 8.0, 6.0
BOXES = ((1.0, 1.0, 1.6, 1.4), (5.0, 3.5, 5.4, 5.2), (2.5, 4.2, 3.5, 4.6))
RESOLUTION_M = 0.05


def segments_grid(segments: np.ndarray, resolution: float, margin_m: float = 0.5) -> OccupancyGrid:
    """Occupied cells where segments ``(S, 4)`` pass (sampled every 5 mm), free elsewhere."""
    lo = segments.reshape(-1, 2).min(axis=0) - margin_m
    hi = segments.reshape(-1, 2).max(axis=0) + margin_m
    w, h = (int(v) for v in np.ceil((hi - lo) / resolution))
    grid = OccupancyGrid(np.zeros((h, w), np.float32), resolution, Pose2D(lo[0], lo[1]))
    occ = np.zeros((h, w), dtype=bool)
    for x0, y0, x1, y1 in segments:
        n = int(np.ceil(np.hypot(x1 - x0, y1 - y0) / 0.005)) + 1
        t = np.linspace(0.0, 1.0, n)[:, None]
        cells = grid.world_to_cell(np.array([x0, y0]) + t * np.array([x1 - x0, y1 - y0]))
        occ[cells[:, 1], cells[:, 0]] = True
    return OccupancyGrid.from_occupancy(occ, resolution, grid.origin)


@pytest.fixture(scope="session")
def room() -> tuple[np.ndarray, OccupancyGrid]:
    """``(segments (S, 4), grid)`` of the room."""
    seg = room_segments(ROOM_W_M, ROOM_H_M, boxes=BOXES)
    return seg, segments_grid(seg, RESOLUTION_M)
