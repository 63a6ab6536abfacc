"""Obstacle instances: morphology and connected components on hand-made label images."""

import numpy as np

from hetnav.config import SegPostConfig
from hetnav.perception.segmentation import obstacle_instances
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
