import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import ndimage

from hetnav.planning.edt import distance_to_mask_m


@settings(max_examples=200, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 40), st.integers(1, 40))))
def test_equals_scipys_exact_transform(mask):
    got = distance_to_mask_m(mask, 0.05)
    if mask.any():
        assert np.array_equal(got, ndimage.distance_transform_edt(~mask) * 0.05)
    else:
        assert np.all(np.isinf(got))


def test_single_cell_and_empty():
    m = np.zeros((5, 7), dtype=bool)
    m[2, 3] = True
    d = distance_to_mask_m(m, 1.0)
    assert d[2, 3] == 0.0
    assert d[0, 0] == np.hypot(3, 2)
    assert distance_to_mask_m(np.zeros((0, 4), dtype=bool), 1.0).shape == (0, 4)
