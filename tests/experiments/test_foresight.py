"""The foresight floor: the best forecast of the operator a controller's information allows."""

from __future__ import annotations

import numpy as np
import pytest

from pmdc.experiments.foresight import foresight_floor, geometric_median, no_link_errors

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


def test_a_remote_that_ignores_the_link_tracks_an_operator_who_repeats_himself_on_his_path():
    steps = np.linspace(0.0, 1.0, 6)
    path = np.stack([steps, steps**2, np.zeros_like(steps)], axis=-1)  # the same every episode
    positions = np.broadcast_to(path, (3, 2, 6, 3)).copy()
    operating = np.ones((3, 2, 6), dtype=bool)
    errors = no_link_errors(positions, operating)
    np.testing.assert_allclose(errors["path"], 0.0, atol=1e-6)
    assert np.all(errors["point"] > 0.1)  # a point cannot follow a moving operator


def test_a_group_is_scored_on_a_remote_fitted_to_the_others_and_on_its_operating_steps():
    positions = np.zeros((2, 1, 3, 3))
    positions[1] += [1.0, 0.0, 0.0]  # group 1 sits 1 m from group 0
    positions[1, 0, 2] = [50.0, 0.0, 0.0]  # on a step that is not scored
    operating = np.array([[[True, True, True]], [[True, True, False]]])
    errors = no_link_errors(positions, operating)
    np.testing.assert_allclose(errors["point"], [1.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(errors["path"], [1.0, 1.0], atol=1e-6)


@pytest.mark.parametrize(
    ("positions", "operating", "expected"),
    [
        (np.zeros((1, 2, 4, 3)), np.ones((1, 2, 4), bool), r"positions must be \(groups >= 2"),
        (np.zeros((2, 2, 4)), np.ones((2, 2), bool), "positions must be"),
        (
            np.zeros((2, 2, 4, 3)),
            np.ones((2, 2, 5), bool),
            r"operating must have shape \(2, 2, 4\)",
        ),
    ],
)
def test_no_link_errors_refuse_shapes_that_do_not_fit(positions, operating, expected):
    with pytest.raises(ValueError, match=expected):
        no_link_errors(positions, operating)
