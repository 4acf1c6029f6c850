import numpy as np
import pytest

from pmdc.envs.point_mass import PointMassDynamics


def euler_substeps(dynamics, position, velocity, action, substeps):  # type: ignore[no-untyped-def]
    h = 0.002
    target = position + 0.05 * np.clip(action, -1.0, 1.0)
    x, v = position.copy(), velocity.copy()
    for _ in range(substeps):
        v = v + h * (dynamics.omega**2 * (target - x) - 2 * dynamics.zeta * dynamics.omega * v)
        x = x + h * v
    return x, v


@pytest.mark.parametrize("substeps", [1, 5, 20])
def test_the_composed_map_equals_stepping_the_substeps(substeps: int) -> None:
    dynamics = PointMassDynamics()
    rng = np.random.default_rng(0)
    position, velocity = rng.normal(size=3), rng.normal(size=3)
    action = rng.uniform(-1.5, 1.5, size=3)
    expected = euler_substeps(dynamics, position, velocity, action, substeps)
    actual = dynamics.step(position, velocity, action, substeps)
    np.testing.assert_allclose(actual, expected, rtol=1e-12, atol=1e-12)


def test_about_sixty_percent_of_a_command_arrives_in_one_forty_ms_step() -> None:
    position, _ = PointMassDynamics().step(np.zeros(3), np.zeros(3), np.ones(3), substeps=20)
    np.testing.assert_allclose(position / 0.05, 0.6, atol=0.03)
