"""A NaN angle (a gizmo that reports no rotation) gives NaN angles back, not None."""

import numpy as np

from reference_gen.keyframes.turns import nearest_euler


def test_a_nan_angle_gives_nan_back_not_none():
    out = nearest_euler(np.array([np.nan, 0.2, 0.0]), np.zeros(3))
    assert out is not None and out.shape == (3,) and np.isnan(out[0])
