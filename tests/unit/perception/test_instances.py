"""Obstacle instances: morphology and connected components on hand-made label images."""

import numpy as np

from hetnav.config import SegPostConfig
from hetnav.perception.segmentation import obstacle_instances, split_by_colour
from hetnav.types import Label

OBS = int(Label.OBSTACLE)


def _canvas():
    lab = np.full((60, 100), int(Label.ROAD), np.uint8)
    lab[:20] = int(Label.WALL)
    return lab


def test_two_separated_obstacles_are_two_instances():
    lab = _canvas()
    lab[10:30, 10:30] = OBS
    lab[15:45, 60:80] = OBS
    before = lab.copy()
    objs = obstacle_instances(lab)
    assert np.array_equal(lab, before)  # input not modified
    assert len(objs) == 2
    big, small = objs
    assert big.bbox == (15, 60, 45, 80) and big.area_px == 600
    assert small.bbox == (10, 10, 30, 30) and small.area_px == 400
    assert not (big.mask & small.mask).any()
    assert big.mask.sum() == big.area_px


def test_touching_parts_of_one_obstacle_are_one_instance():
    lab = _canvas()
    lab[10:20, 20:60] = OBS  # a table top...
    lab[20:50, 22:26] = OBS  # ...and its legs, touching it
    lab[20:50, 54:58] = OBS
    objs = obstacle_instances(lab)
    assert len(objs) == 1
    assert objs[0].bbox == (10, 20, 50, 60)


def test_the_closing_bridges_a_small_gap_and_the_opening_drops_specks():
    lab = _canvas()
    lab[10:30, 10:30] = OBS
    lab[32:50, 10:30] = OBS  # 2 px below the first part: the same chair, its base
    lab[5, 90] = OBS  # a one-pixel speck
    objs = obstacle_instances(lab)
    assert len(objs) == 1
    assert objs[0].bbox == (10, 10, 50, 30)
    # without closing, the two parts stay apart; without opening, the speck is still dropped
    # by the minimum area
    raw = obstacle_instances(lab, SegPostConfig(open_px=1, close_px=1, min_area_px=1))
    assert len(raw) == 3
    apart = obstacle_instances(lab, SegPostConfig(close_px=1))
    assert len(apart) == 2


def test_an_obstacle_at_the_image_border_keeps_its_extent():
    lab = _canvas()
    lab[40:60, 0:15] = OBS
    (obj,) = obstacle_instances(lab)
    assert obj.bbox == (40, 0, 60, 15) and obj.area_px == 300


def test_scores_are_mean_obstacle_probabilities():
    lab = _canvas()
    lab[10:30, 10:30] = OBS
    prob = np.zeros(lab.shape, np.float32)
    prob[10:30, 10:30] = 0.8
    (obj,) = obstacle_instances(lab, obstacle_prob=prob)
    assert abs(obj.score - 0.8) < 1e-6


def test_no_obstacle_no_instance():
    assert obstacle_instances(_canvas()) == []


def _shaded(rgb, shade):
    return np.clip(np.asarray(rgb, float) * shade, 0, 255).astype(np.uint8)


def _two_boxes():
    """A brown crate and, touching it, a blue box, each with a lit and a shaded face (the
    renderer's diffuse light), on a grey wall, and their segmentation: one obstacle."""
    img = np.full((60, 100, 3), 128, np.uint8)
    img[20:50, 10:30] = _shaded([150, 110, 40], 1.0)
    img[20:50, 30:45] = _shaded([150, 110, 40], 0.55)  # the crate's side in shade
    img[25:50, 45:60] = _shaded([40, 60, 170], 0.9)
    img[25:50, 60:75] = _shaded([40, 60, 170], 0.5)
    lab = _canvas()
    lab[20:50, 10:45] = OBS
    lab[25:50, 45:75] = OBS
    return img, lab


def test_touching_obstacles_of_two_colours_are_split_and_faces_stay_together():
    img, lab = _two_boxes()
    (merged,) = obstacle_instances(lab)
    parts = split_by_colour([merged], img, min_area_px=50)
    assert len(parts) == 2
    crate, box = parts  # largest first
    assert crate.area_px == 30 * 35 and crate.bbox == (20, 10, 50, 45)
    assert box.area_px == 25 * 30 and box.bbox == (25, 45, 50, 75)
    assert not (crate.mask & box.mask).any()
    assert (crate.mask | box.mask).sum() == merged.area_px
    assert crate.score == box.score == merged.score


def test_one_colour_stays_one_instance_and_stray_parts_go():
    img, lab = _two_boxes()
    img[25:50, 45:75] = img[25, 10]  # the box now the crate's colour: no step between them
    (merged,) = obstacle_instances(lab)
    (same,) = split_by_colour([merged], img, min_area_px=50)
    assert same is merged
    # a few pixels of wall inside the segment are a part too small to stand alone
    img, lab = _two_boxes()
    lab[45:50, 75:80] = OBS
    img[45:50, 75:80] = [90, 140, 90]
    (merged,) = obstacle_instances(lab)
    parts = split_by_colour([merged], img, min_area_px=50)
    assert len(parts) == 2 and not any(p.mask[45:50, 77].any() for p in parts)


def test_dark_pixels_part_nothing():
    """Below SPLIT_MIN_BRIGHTNESS chromaticity is noise: a black chair base under a grey
    seat does not split it."""
    img = np.full((60, 100, 3), 200, np.uint8)
    img[20:40, 20:60] = [120, 120, 125]
    img[40:50, 20:60] = [8, 4, 12]  # nearly black, its chromaticity far from the seat's
    lab = _canvas()
    lab[20:50, 20:60] = OBS
    (merged,) = obstacle_instances(lab)
    assert split_by_colour([merged], img, min_area_px=50) == [merged]
    assert split_by_colour([], img, min_area_px=50) == []
