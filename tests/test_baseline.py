import pytest

from pmdc.baseline import evaluate_fixed_gains, tune_fixed_gains

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def test_evaluation_reports_the_per_step_tracking_error() -> None:
    result = evaluate_fixed_gains(POINT_MASS, 20.0, 0.0, episodes=3)
    assert result.episodes == 3
    assert 0.0 < result.mean_error < 0.05
    assert result.std_error > 0.0
    assert result.operator_success == 1.0


def test_tuning_ranks_the_gains_and_beats_a_sluggish_controller() -> None:
    results = tune_fixed_gains(POINT_MASS, [2.0, 20.0, 40.0], [0.0, 5.0], episodes=2)
    errors = [result.mean_error for result in results]
    assert errors == sorted(errors)
    assert len(results) == 6
    assert results[0].kp > 2.0


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: evaluate_fixed_gains("CartPole-v1", 1, 0), "env must be one of"),
        (lambda: evaluate_fixed_gains(POINT_MASS, 61, 0), r"kp must be in \[0, 60\], got 61"),
        (lambda: evaluate_fixed_gains(POINT_MASS, 5, 0, episodes=0), "episodes must be"),
        (lambda: tune_fixed_gains(POINT_MASS, [], [0.0]), "must be non-empty"),
        (lambda: tune_fixed_gains(POINT_MASS, [5, 20], [0, -1]), r"kd must be in \[0, 5\]"),
    ],
)
def test_bad_input_is_rejected(call, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=message):
        call()
