"""The foresight floor: the best forecast of the operator a controller's information allows."""

from __future__ import annotations

import numpy as np
import pytest

from pmdc.experiments.foresight import foresight_floor, geometric_median

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def test_the_geometric_median_of_a_line_is_its_middle_point():
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    np.testing.assert_allclose(geometric_median(points), [1.0, 0.0, 0.0], atol=1e-6)


def test_the_geometric_median_has_the_least_mean_distance():
    points = np.random.default_rng(0).standard_normal((40, 3)) ** 3  # skewed, unlike the mean
    median = geometric_median(points)

    def mean_distance(point):
        return np.linalg.norm(points - point, axis=1).mean()

    nearby = median + 1e-3 * np.random.default_rng(1).standard_normal((20, 3))
    assert mean_distance(median) < mean_distance(points.mean(axis=0))
    assert all(mean_distance(median) <= mean_distance(point) + 1e-12 for point in nearby)


def test_a_deterministic_operator_leaves_no_floor():
    floor = foresight_floor(POINT_MASS, "teleop-90-130", operator="scripted", episodes=2, samples=2)
    assert floor.horizon == 9  # the forward link's shortest delay, 8 steps, and the step itself
    assert floor.errors.shape == (2, 50)
    assert floor.floor == pytest.approx(0.0, abs=1e-12)
    assert floor.held.mean() > 0.01  # while holding the newest position lags


def test_a_human_like_operators_floor_is_above_nothing_and_below_the_lag():
    floor = foresight_floor(POINT_MASS, "teleop-90-130", episodes=2, samples=8)
    assert 0 < floor.floor < floor.held.mean()
    figures = floor.as_dict()
    assert figures["floor_mm"] == pytest.approx(1000 * floor.floor)
    assert len(figures["episode_floors_mm"]) == 2


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"delay": "paper-90-130"}, "teleoperation layout"),
        ({"env_id": "Nope-v0"}, "env_id"),
        ({"samples": 1}, "samples"),
        ({"episodes": 0}, "episodes"),
    ],
)
def test_bad_arguments_are_refused_before_any_step(arguments, message):
    with pytest.raises(ValueError, match=message):
        foresight_floor(**{"env_id": POINT_MASS, **arguments})
