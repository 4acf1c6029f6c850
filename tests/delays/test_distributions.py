from pathlib import Path

import numpy as np
import pytest

from pmdc.delays import (
    WIFI_LATENCIES_MS,
    WIFI_PROBABILITIES,
    ConstantDelay,
    EmpiricalDelay,
    TraceDelay,
    UniformDelay,
)


def test_uniform_covers_its_inclusive_range() -> None:
    rng = np.random.default_rng(0)
    draws = {UniformDelay(1, 5).sample(rng) for _ in range(500)}
    assert draws == {1, 2, 3, 4, 5}
    assert ConstantDelay(7).sample(rng) == 7


def test_empirical_follows_its_probabilities() -> None:
    delay = EmpiricalDelay([1, 2, 6], [0.2, 0.8, 0.0])
    assert (delay.min_steps, delay.max_steps) == (1, 2)  # zero-probability steps never occur
    rng = np.random.default_rng(0)
    draws = np.array([delay.sample(rng) for _ in range(5000)])
    assert abs(np.mean(draws == 1) - 0.2) < 0.02


def test_the_wifi_distribution_at_a_dividing_control_period() -> None:
    wifi = EmpiricalDelay.from_milliseconds(WIFI_LATENCIES_MS, WIFI_PROBABILITIES, 20)
    np.testing.assert_array_equal(wifi.steps, [1, 2, 3, 4, 5, 6])
    with pytest.raises(ValueError, match="latency must be a whole number of 40 ms"):
        EmpiricalDelay.from_milliseconds(WIFI_LATENCIES_MS, WIFI_PROBABILITIES, 40)


@pytest.mark.parametrize(
    ("steps", "probabilities", "message"),
    [
        ([1, 2], [0.5, 0.6], "probabilities must sum to 1"),
        ([1, 2], [1.2, -0.2], "probabilities must be >= 0"),
        ([], [], "must be non-empty and of equal length"),
        ([1], [0.5, 0.5], "must be non-empty and of equal length"),
        ([-1, 2], [0.5, 0.5], r"steps must be a whole number of steps in \[0, 10000\]"),
    ],
)
def test_bad_empirical_distributions_are_rejected(
    steps: list[int], probabilities: list[float], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        EmpiricalDelay(steps, probabilities)


def test_uniform_and_constant_reject_bad_ranges() -> None:
    with pytest.raises(ValueError, match="low must be <= high"):
        UniformDelay(4, 2)
    with pytest.raises(ValueError, match=r"steps must be a whole number of steps in \[0, 10000\]"):
        ConstantDelay(-3)


def test_a_trace_replays_its_latencies_rounded_up_to_control_steps(tmp_path: Path) -> None:
    path = tmp_path / "trace.csv"
    path.write_text("latency_ms\n40\n41\n79.9\n0\n120\n")
    trace = TraceDelay.from_csv(path, control_period_ms=40)
    np.testing.assert_array_equal(trace.steps, [1, 2, 2, 0, 3])
    rng = np.random.default_rng(0)
    trace.start_episode(np.random.default_rng(1))
    first = [trace.sample(rng) for _ in range(7)]
    trace.start_episode(np.random.default_rng(1))
    assert [trace.sample(rng) for _ in range(7)] == first  # same seed, same stretch
    assert set(first) <= {0, 1, 2, 3}


@pytest.mark.parametrize(
    ("content", "error", "message"),
    [
        ("40\nfast\n", ValueError, "line 2: 'fast' is not a number"),
        ("40\n-5\n", ValueError, r"latencies_ms must be in \[0, 400000\] ms \(10000 steps"),
        ("1e300\n", ValueError, r"latencies_ms must be in \[0, 400000\] ms"),
        ("nan\n", ValueError, r"latencies_ms must be in \[0, 400000\] ms"),
        ("ms,40,80\n", ValueError, "line 1: 'ms' is not a number"),  # not half a header
        ("", ValueError, "latencies_ms must hold at least one value"),
    ],
)
def test_bad_trace_files_are_rejected(
    tmp_path: Path, content: str, error: type, message: str
) -> None:
    path = tmp_path / "trace.csv"
    path.write_text(content)
    with pytest.raises(error, match=message):
        TraceDelay.from_csv(path, control_period_ms=40)


def test_a_trace_that_is_not_text_is_reported(tmp_path: Path) -> None:
    path = tmp_path / "trace.csv"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match="is not a text"):
        TraceDelay.from_csv(path, control_period_ms=40)


def test_a_missing_trace_file_is_reported(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="does not exist"):
        TraceDelay.from_csv(tmp_path / "nope.csv", control_period_ms=40)


@pytest.mark.parametrize("period", [0.0, -20.0])
def test_the_control_period_must_be_positive(period: float) -> None:
    with pytest.raises(ValueError, match="control_period_ms must be a number > 0"):
        TraceDelay([20.0], period)
    with pytest.raises(ValueError, match="control_period_ms must be a number > 0"):
        EmpiricalDelay.from_milliseconds([20.0], [1.0], period)
