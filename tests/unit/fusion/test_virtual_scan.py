"""The numba per-beam kernel of ``virtual_scan`` against the definition written in numpy."""

import numpy as np

from hetnav.config import LidarConfig
from hetnav.fusion import fuser as F
from hetnav.fusion.measurements import polar_from


def reference(points, origin, heading, lidar):
    p = np.asarray(points, float)
    dz = np.abs(p[:, 2] - lidar.height_m)
    pol = polar_from(origin, heading, p[:, :2])
    bins = F.beam_bins(lidar, pol[:, 1])
    order = np.lexsort((pol[:, 0], bins))
    bins, pol, dz = bins[order], pol[order], dz[order]
    starts = np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])
    ends = np.r_[starts[1:], len(bins)]
    ranges, best = np.empty(len(starts)), np.empty(len(starts))
    for k, (a, b) in enumerate(zip(starts, ends, strict=True)):
        best[k] = dz[a:b].min()
        layer = dz[a:b] <= best[k] + F.PLANE_LAYER_M
        r = pol[a:b, 0][layer]  # sorted by range within the bin
        ranges[k] = np.median(r[r <= r[0] + F.FIRST_SURFACE_M])
    keep = best <= best.min() + F.PLANE_LAYER_M
    return bins[starts][keep], ranges[keep]


def test_kernel_equals_the_numpy_definition_bit_for_bit():
    lidar = LidarConfig()
    rng = np.random.default_rng(1)
    for t in range(40):
        n = int(rng.integers(1, 3000))
        rho, phi = rng.uniform(0.5, 6, n), rng.uniform(-1, 1, n)
        pts = np.c_[rho * np.cos(phi), rho * np.sin(phi), rng.uniform(0.1, 0.5, n)]
        if t % 3 == 0:
            pts = np.round(pts, 2)  # ties in range and height
        origin, heading = rng.normal(0, 0.2, 2), float(rng.uniform(-3, 3))
        beams, _, ranges = F.virtual_scan(pts, origin, heading, lidar)
        want_beams, want_ranges = reference(pts, origin, heading, lidar)
        np.testing.assert_array_equal(beams, want_beams)
        np.testing.assert_array_equal(ranges, want_ranges)


def test_parts_resolved_follows_the_beam_spacing():
    """A 4 cm table leg spans two 1-degree beams to about 1.1 m; a 50 cm box at any range."""
    from hetnav.fusion.evaluate import parts_resolved
    from hetnav.worldgen.obstacles import obstacle_primitives
    from hetnav.worldgen.spec import Obstacle

    lidar, origin = LidarConfig(), np.zeros(2)

    def cut(kind, d, size, height=0.8):
        ob = Obstacle(kind, d + size / 2, 0.0, 0.0, size, size, height, 0.0)
        return obstacle_primitives(ob, 0).band(lidar.height_m, lidar.height_m)

    assert parts_resolved(cut("table", 0.6, 0.6), origin, lidar)
    assert not parts_resolved(cut("table", 2.0, 0.6), origin, lidar)
    assert parts_resolved(cut("box", 6.0, 0.5), origin, lidar)
    assert not parts_resolved(cut("low", 2.0, 0.5, 0.15), origin, lidar)  # nothing at the plane
