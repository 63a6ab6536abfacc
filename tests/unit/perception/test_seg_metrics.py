"""Segmentation metrics on hand-made label images."""

import numpy as np
import pytest

from hetnav.perception.evaluate_seg import confusion_matrix, instance_hits, scores

VALUES = (0, 1, 2)


def test_confusion_precision_recall_iou():
    truth = np.array([[0, 0, 1, 1], [2, 2, 2, 255]], np.uint8)
    pred = np.array([[0, 1, 1, 1], [2, 2, 0, 2]], np.uint8)
    c = confusion_matrix(pred, truth, VALUES)
    assert c.tolist() == [[1, 1, 0], [0, 2, 0], [1, 0, 2]]  # the void pixel is ignored
    s = scores(c, ("road", "wall", "obstacle"))
    assert s.precision.tolist() == pytest.approx([0.5, 2 / 3, 1.0])
    assert s.recall.tolist() == pytest.approx([0.5, 1.0, 2 / 3])
    assert s.iou.tolist() == pytest.approx([1 / 3, 2 / 3, 2 / 3])
    assert s.pixel_accuracy == pytest.approx(5 / 7)
    f = s.figures("ood_")
    assert f["ood_precision_obstacle"] == 1.0 and f["ood_iou_road"] == pytest.approx(1 / 3)


def test_instance_hits_count_big_instances_half_covered():
    inst = np.full((40, 40), -1)
    inst[0:20, 0:20] = 0  # 400 px, covered fully
    inst[20:40, 0:20] = 1  # 400 px, covered 40 %
    inst[0:10, 30:40] = 2  # 100 px: too small to count
    pred = np.zeros((40, 40), bool)
    pred[0:20, 0:20] = True
    pred[20:28, 0:20] = True
    pred[0:10, 30:40] = True
    assert instance_hits(inst, pred) == (1, 2)
    assert instance_hits(inst, pred, coverage=0.4) == (2, 2)
    assert instance_hits(np.full((4, 4), -1), np.ones((4, 4), bool)) == (0, 0)
