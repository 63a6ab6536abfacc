"""Copy-on-write tiled particle maps."""

from __future__ import annotations

import numpy as np
import pytest

from hetnav.mapping.raycast import bresenham
from hetnav.mapping.synthetic import room_segments, scan_at
from hetnav.mapping.tilemap import TiledMaps

SEGS = room_segments(8.0, 6.0, boxes=((3.0, 2.0, 4.0, 3.5),))


def _ends(maps: TiledMaps, pose: np.ndarray, beams: int = 180) -> tuple:
    scan = scan_at(SEGS, pose, beams=beams)
    ok = np.isfinite(scan.ranges)
    a = scan.angles[ok] + pose[2]
    r = scan.ranges[ok].astype(np.float64)
    ends = np.stack([pose[0] + r * np.cos(a), pose[1] + r * np.sin(a)], -1)
    return maps.to_cells(pose[:2]), maps.to_cells(ends), np.ones(ok.sum(), dtype=bool)


def test_counts_follow_the_bresenham_lines() -> None:
    maps = TiledMaps(2, 0.05, np.array([4.0, 3.0]), half_size_m=6.0, tile=16)
    pose = np.array([1.5, 1.2, 0.4])
    s, e, h = _ends(maps, pose, beams=90)
    maps.register(0, s, e, h)
    visits, hits = maps.counts(0)
    ev = np.zeros_like(visits)
    eh = np.zeros_like(hits)
    s_cell = np.floor(s).astype(int)
    for end in np.floor(e).astype(int):
        line = bresenham(s_cell, end)
        np.add.at(ev, (line[:, 1], line[:, 0]), 1.0)
        eh[end[1], end[0]] += 1.0
    np.testing.assert_array_equal(visits, ev)
    np.testing.assert_array_equal(hits, eh)
    assert not maps.counts(1)[0].any()  # the other particle saw nothing


def test_shared_maps_are_copied_on_write() -> None:
    maps = TiledMaps(3, 0.05, np.array([4.0, 3.0]), half_size_m=6.0, tile=16)
    s, e, h = _ends(maps, np.array([2.0, 1.0, 0.0]))
    maps.register(0, s, e, h)
    used = maps.tiles_used()
    maps.share(0, np.array([1, 2]))
    assert maps.tiles_used() == used  # sharing copies no cell
    before0 = [a.copy() for a in maps.counts(0)]
    s, e, h = _ends(maps, np.array([6.0, 4.5, 2.0]))
    maps.register(1, s, e, h)
    after0 = maps.counts(0)
    for a, b in zip(before0, after0, strict=True):
        np.testing.assert_array_equal(a, b)  # particle 0 unchanged
    np.testing.assert_array_equal(maps.counts(2)[0], before0[0])
    assert (maps.counts(1)[0] >= before0[0]).all() and (maps.counts(1)[0] > before0[0]).any()
    # the only new tiles are particle 1's copies (or new tiles) where its scan wrote
    assert maps.tiles_used() == used + int((maps.table[1] != maps.table[0]).sum())
    # particles 0 and 2 still share every tile
    np.testing.assert_array_equal(maps.table[0], maps.table[2])


def test_resampling_frees_tiles_no_one_holds() -> None:
    maps = TiledMaps(3, 0.05, np.array([4.0, 3.0]), half_size_m=6.0, tile=16)
    for p, pose in enumerate(([1.0, 1.0, 0.0], [7.0, 5.0, 3.0], [4.0, 1.0, 1.5])):
        s, e, h = _ends(maps, np.array(pose))
        maps.register(p, s, e, h)
    t1 = set(maps.table[1][maps.table[1] >= 0])
    maps.resample(np.array([0, 0, 2]))
    assert maps.ref[list(t1 - set(maps.table[0].ravel()) - set(maps.table[2].ravel()))].sum() == 0
    np.testing.assert_array_equal(maps.table[0], maps.table[1])
    assert int(maps.n_free[0]) == int((maps.ref == 0).sum())


def test_tables_grow_without_moving_the_map() -> None:
    maps = TiledMaps(1, 0.05, np.array([0.0, 0.0]), half_size_m=2.0, tile=16)
    s, e, h = _ends(maps, np.array([1.0, 1.0, 0.0]))
    maps.cover(np.array([-0.5, -0.5]), np.array([9.0, 7.0]))
    s, e, h = _ends(maps, np.array([1.0, 1.0, 0.0]))
    maps.register(0, s, e, h)
    v0, _ = maps.counts(0)
    world_hits_before = maps.origin
    maps.cover(np.array([-20.0, -15.0]), np.array([9.0, 7.0]))
    v1, _ = maps.counts(0)
    dx = round((world_hits_before.x - maps.origin.x) / 0.05)
    dy = round((world_hits_before.y - maps.origin.y) / 0.05)
    np.testing.assert_array_equal(v1[dy : dy + v0.shape[0], dx : dx + v0.shape[1]], v0)
    assert v1.sum() == v0.sum()


def test_thirty_particles_over_40_m_share_memory() -> None:
    """30 particles mapping a 40 m x 40 m area at 5 cm: after resampling they share all but
    the tiles their last scan touched (far below 2 GB, and far below 30 copies)."""
    segs = room_segments(40.0, 40.0, boxes=((10, 10, 12, 30), (25, 5, 27, 25), (15, 33, 35, 35)))
    maps = TiledMaps(30, 0.05, np.array([20.0, 20.0]), half_size_m=22.0)
    rng = np.random.default_rng(0)
    for x in np.linspace(3, 37, 6):
        for y in np.linspace(3, 37, 6):
            pose = np.array([x, y, 0.0])
            scan = scan_at(segs, pose, beams=360, range_max=15.0)
            ok = np.isfinite(scan.ranges)
            a, r = scan.angles[ok], scan.ranges[ok].astype(np.float64)
            ends = np.stack([x + r * np.cos(a), y + r * np.sin(a)], -1)
            maps.register(0, maps.to_cells(pose[:2]), maps.to_cells(ends), np.ones(ok.sum(), bool))
    one_map = maps.bytes_used()
    maps.resample(np.zeros(30, dtype=np.int64))
    for p in range(30):
        pose = np.array([*rng.uniform(5, 35, 2), 0.0])
        scan = scan_at(segs, pose, beams=360, range_max=15.0)
        ok = np.isfinite(scan.ranges)
        a, r = scan.angles[ok], scan.ranges[ok].astype(np.float64)
        ends = np.stack([pose[0] + r * np.cos(a), pose[1] + r * np.sin(a)], -1)
        maps.register(p, maps.to_cells(pose[:2]), maps.to_cells(ends), np.ones(ok.sum(), bool))
    assert maps.bytes_used() < 2 * 2**30
    assert maps.bytes_used() < 0.5 * 30 * one_map  # well under half of 30 full copies


def test_tiles_must_be_a_power_of_two() -> None:
    with pytest.raises(ValueError, match="power of two"):
        TiledMaps(1, 0.05, np.zeros(2), tile=24)
