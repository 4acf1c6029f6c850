import numpy as np
import pytest

from pmdc.envs.pd import GainBounds, pd_action


def test_pd_law_on_known_errors() -> None:
    error = np.array([0.01, -0.02, 0.0])
    previous = np.array([0.02, -0.02, 0.01])
    # a = Kp e + Kd (e - e_prev) = 20 * e + 5 * [-0.01, 0, -0.01]
    expected = np.array([0.2 - 0.05, -0.4, -0.05])
    np.testing.assert_allclose(pd_action(error, previous, kp=20.0, kd=5.0), expected)


def test_pd_law_clips_to_the_fetch_action_range() -> None:
    action = pd_action(np.array([0.5, -0.5, 0.01]), np.zeros(3), kp=40.0, kd=0.0)
    np.testing.assert_allclose(action, [1.0, -1.0, 0.4])


def test_gain_mapping_hits_its_bounds_exactly() -> None:
    bounds = GainBounds(kp_max=40.0, kd_max=10.0)
    np.testing.assert_array_equal(bounds.gains_from_action(np.array([-1.0, -1.0])), [0.0, 0.0])
    np.testing.assert_array_equal(bounds.gains_from_action(np.array([1.0, 1.0])), [40.0, 10.0])
    np.testing.assert_array_equal(bounds.gains_from_action(np.array([0.0, 0.0])), [20.0, 5.0])
    np.testing.assert_array_equal(bounds.gains_from_action(np.array([3.0, -7.0])), [40.0, 0.0])


def test_action_from_gains_inverts_the_mapping() -> None:
    bounds = GainBounds()
    action = bounds.action_from_gains(12.5, 3.0)
    np.testing.assert_allclose(bounds.gains_from_action(action), [12.5, 3.0], rtol=1e-6)


@pytest.mark.parametrize(("kp", "kd", "name"), [(-1.0, 0.0, "kp"), (10.0, 11.0, "kd")])
def test_gains_outside_the_bounds_are_rejected(kp: float, kd: float, name: str) -> None:
    with pytest.raises(ValueError, match=rf"{name} must be in \[0, "):
        GainBounds().action_from_gains(kp, kd)


@pytest.mark.parametrize("value", [0.0, -5.0, float("nan"), float("inf")])
def test_gain_bounds_must_be_positive_and_finite(value: float) -> None:
    with pytest.raises(ValueError, match="kp_max must be a finite number > 0"):
        GainBounds(kp_max=value)


@pytest.mark.parametrize("kp_fraction", [0.1, 1.0])
@pytest.mark.parametrize("kd_fraction", [0.0, 1.0])
def test_every_corner_of_the_default_box_settles_on_the_point_mass(
    kp_fraction: float, kd_fraction: float
) -> None:
    import gymnasium as gym

    from pmdc.envs.operators import TrajectoryOperator

    step_then_hold = TrajectoryOperator(np.array([[0.4, 0.0, 0.6], [0.4, 0.0, 0.6]]))
    env = gym.make(
        "pmdc/LocalRemotePointMass-v0", operator=step_then_hold, episode_steps=100
    ).unwrapped
    bounds = env.gain_bounds
    action = bounds.action_from_gains(kp_fraction * bounds.kp_max, kd_fraction * bounds.kd_max)
    env.reset(seed=0)
    errors = [env.step(action)[4]["tracking_error"] for _ in range(100)]
    assert max(errors) > 0.02 and np.mean(errors[-20:]) < 0.003
