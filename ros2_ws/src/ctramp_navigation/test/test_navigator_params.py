"""navigator_params: waypoint sampling from a ground-truth map refuses malformed geometry by name."""
import numpy as np
import pytest

from ctramp_navigation.navigator_params import sample_waypoints


def test_sample_waypoints_rejects_a_zero_or_nan_resolution():
    """A malformed ground truth (the fuzzer's 'zero resolution' case) is a ValueError the node
    warns about, not a ZeroDivisionError that kills the process."""
    h = np.zeros((32, 32), np.float32)
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="resolution"):
            sample_waypoints(h, bad, (0.0, 0.0), 3, 1.0, seed=0)
    assert sample_waypoints(h, 0.5, (0.0, 0.0), 3, 1.0, seed=0).shape == (3, 2)
