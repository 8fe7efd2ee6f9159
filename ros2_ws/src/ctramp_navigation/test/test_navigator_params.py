"""navigator_params: waypoint sampling refuses malformed geometry by name; unknown_cost follows the task."""
import numpy as np
import pytest

from ctramp_navigation.navigator_params import (PARAMETERS, TASK_UNKNOWN_COST, navigator_config, sample_waypoints,
                                               task_unknown_cost)


def test_sample_waypoints_rejects_a_zero_or_nan_resolution():
    """A malformed ground truth (the fuzzer's 'zero resolution' case) is a ValueError the node
    warns about, not a ZeroDivisionError that kills the process."""
    h = np.zeros((32, 32), np.float32)
    for bad in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="resolution"):
            sample_waypoints(h, bad, (0.0, 0.0), 3, 1.0, seed=0)
    assert sample_waypoints(h, 0.5, (0.0, 0.0), 3, 1.0, seed=0).shape == (3, 2)


def _params(**over):
    p = {name: default for name, (default, _) in PARAMETERS.items()}
    p.update(over)
    return p


def test_unknown_cost_defaults_to_the_tasks_measured_value():
    """Left at its default (< 0), unknown_cost is 2 for goal tasks and 0 for exploration
    (results/navigation); a value >= 0 is taken as given in every task."""
    assert PARAMETERS["unknown_cost"][0] < 0.0
    for task, expected in (("waypoints", 2.0), ("patrol", 2.0), ("explore", 0.0)):
        assert navigator_config(_params(task=task)).costmap.unknown_cost == expected
        assert navigator_config(_params(task=task, unknown_cost=0.5)).costmap.unknown_cost == 0.5
    assert TASK_UNKNOWN_COST == {"waypoints": 2.0, "patrol": 2.0, "explore": 0.0}


def test_unknown_cost_rejects_nan_and_an_unknown_task_by_name():
    with pytest.raises(ValueError, match="unknown_cost"):
        navigator_config(_params(unknown_cost=float("nan")))
    with pytest.raises(ValueError, match="task"):
        task_unknown_cost("wander", -1.0)
    assert task_unknown_cost("wander", 1.5) == 1.5   # explicit: the task is checked by explorer_config
