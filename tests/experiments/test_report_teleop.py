"""The teleop grid's tables: the best classical controller, the comparison and the goal."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pmdc.experiments.evaluation import Evaluation
from pmdc.experiments.grids import GRIDS
from pmdc.experiments.report import Run
from pmdc.experiments.report.collect import Cells
from pmdc.experiments.report.figures import _curve
from pmdc.experiments.report.statistics import iqm
from pmdc.experiments.report.teleop import (
    against,
    best_classical,
    best_learned,
    operator_success,
    setpoint_errors,
    table_against_classical,
    table_goal,
    table_no_link,
    table_predictive,
    table_setpoint,
    table_training,
)

GRID = dataclasses.replace(
    GRIDS["teleop"],
    methods=("sac", "pmdc"),
    delays=("teleop-90-130",),
    overrides={"pmdc": ("env.controller=buffer",)},
)
DELAY = "teleop-90-130"


def _cell(method: str, errors: list[float], remote: float = 0.5, **extra: float) -> list[Run]:
    def summary(error: float) -> dict[str, float]:
        return {"eval_tracking_error": error, "eval_remote_success": remote, **extra}

    return [
        Run(method, DELAY, seed, Path("."), "finished", summary=summary(error))
        for seed, error in enumerate(errors)
    ]


def _cells(
    pmdc_errors: list[float],
    pmdc_remote: float,
    sac_errors: tuple[float, ...] = (0.20,) * 5,
    operator: float = 0.6,
) -> Cells:
    runs = [
        *_cell("pd", [0.10, 0.11, 0.12, 0.13, 0.14]),
        *_cell("pd-extrapolation", [0.08, 0.09, 0.10, 0.11, 0.30]),  # best by IQM, not by mean
        *_cell("sac", list(sac_errors), remote=operator, eval_operator_success=operator),
        *_cell("pmdc", pmdc_errors, remote=pmdc_remote),
    ]
    return Cells(runs, seeds=5)


def test_the_interquartile_mean_is_the_mean_of_the_middle_half() -> None:
    assert iqm([0.0, 1.0, 2.0, 3.0, 100.0, -100.0, 4.0, 5.0]) == pytest.approx(2.5)


def test_the_best_classical_controller_has_the_lowest_interquartile_error() -> None:
    cells = _cells([0.05] * 5, 0.6)
    assert best_classical(GRID, cells, DELAY) == "pd-extrapolation"
    assert best_classical(GRID, Cells([], 5), DELAY) is None


def test_a_method_half_the_error_on_every_seed_is_scored_so() -> None:
    change, probability, p_value = against(
        {seed: 0.05 for seed in range(5)}, {seed: 0.10 + 0.01 * seed for seed in range(5)}
    )
    assert change == pytest.approx(0.05 / 0.12 - 1.0)  # the IQM of 5 drops one at each end
    assert probability == 1.0 and p_value == pytest.approx(2 / 252)  # 5 against 5, exact
    assert "P = 1.00, p = 0.0079" in "\n".join(table_against_classical(GRID, _cells([0.05] * 5, 0)))


def test_the_goal_needs_the_improvement_the_p_value_and_the_remotes_success() -> None:
    assert operator_success(_cells([0.05] * 5, 0.6), DELAY) == pytest.approx(0.6)
    met = table_goal(GRID, _cells([0.05, 0.05, 0.05, 0.05, 0.06], 0.56))[-1]
    assert met.startswith("| teleop-90-130 | PMDC (SBSP) |") and met.endswith("| PMDC (SBSP) |")
    assert table_goal(GRID, _cells([0.05] * 5, 0.54))[-1].endswith("| none |")  # remote 6 below
    assert table_goal(GRID, _cells([0.08] * 5, 0.6))[-1].endswith("| none |")  # 20% better only
    # Exactly 5 points below is within the goal, whatever the floating point makes of 0.88 - 0.83.
    edge = _cells([0.05] * 5, 0.83, operator=0.88)
    assert table_goal(GRID, edge)[-1].endswith("| PMDC (SBSP) |")


def test_every_learned_method_is_checked_against_the_goal_not_only_the_best() -> None:
    # PMDC tracks best but its remote fails its task; SAC, a little behind, meets the goal.
    cells = _cells([0.04] * 5, 0.0, sac_errors=(0.05,) * 5)
    row = table_goal(GRID, cells)[-1]
    assert row.startswith("| teleop-90-130 | PMDC (SBSP) |") and row.endswith("| SAC |")


def test_a_diverged_run_is_not_trimmed_away() -> None:
    assert np.isnan(iqm([0.1, 0.1, 0.1, 0.1, float("nan")]))
    cells = _cells([0.01, 0.01, 0.01, 0.01, float("nan")], 0.6)
    assert best_learned(GRID, cells, DELAY) == "sac"  # not the method with a diverged run


def test_the_tracking_error_is_split_at_the_setpoint(tmp_path: Path) -> None:
    # The operator at 0, the setpoint 1 cm ahead, the remote 2 cm past it; a settling step last.
    setpoints = np.array([[[0.01, 0, 0], [0.01, 0, 0], [0.5, 0, 0]]])
    remote = np.array([[[0.03, 0, 0], [0.03, 0, 0], [0.9, 0, 0]]])
    Evaluation(
        rewards=-np.linalg.norm(remote, axis=-1),
        local_positions=np.zeros((1, 3, 3)),
        remote_positions=remote,
        setpoint_errors=np.linalg.norm(remote - setpoints, axis=-1),
        settling=np.array([[False, False, True]]),
        remote_success=np.array([True]),
        operator_success=np.array([True]),
        setpoints=setpoints,
    ).save(tmp_path / "evaluation.npz")
    run = Run("sac", DELAY, 0, tmp_path, "finished", summary={})
    assert setpoint_errors(run) == pytest.approx((0.01, 0.02))
    cells = Cells([run], seeds=1)
    assert table_setpoint(GRID, cells)[-1] == "| forecast PD (direct forecast, hold) | – |"
    assert "| SAC | 10.0 / 20.0 |" in table_setpoint(GRID, cells)
    assert setpoint_errors(Run("sac", DELAY, 0, tmp_path / "none", "finished")) is None


def test_the_no_link_table_scores_each_row_against_a_remote_that_ignores_the_link(
    tmp_path: Path,
) -> None:
    # Seed 0's operator stays at the origin, seed 1's 1 m away: a remote fitted to the other
    # seed's episodes misses each by 1 m; a settling step, far off, is not scored.
    runs = []
    for seed in (0, 1):
        local = np.zeros((2, 3, 3))
        local[..., 0] = seed
        local[:, 2] = 9.0
        folder = tmp_path / f"seed-{seed}"
        folder.mkdir()
        Evaluation(
            rewards=np.zeros((2, 3)),
            local_positions=local,
            remote_positions=local,
            settling=np.array([[False, False, True]] * 2),
        ).save(folder / "evaluation.npz")
        summary = {"eval_tracking_error": 0.5}
        runs.append(Run("pd", DELAY, seed, folder, "finished", summary=summary))
        runs.append(Run("sac", DELAY, seed, Path("."), "finished", {"eval_tracking_error": 1.2}))
    table = table_no_link(GRID, Cells(runs, seeds=2))
    assert table[2] == "| remote ignoring the link (mm) | 1000.0 |"
    assert "| SAC | -20% |" in table and "| fixed-gain PD, grid-tuned | 50% |" in table
    assert table_no_link(GRID, Cells(runs[:2], seeds=2)) == []  # one seed: nothing to fit to


def _trained(method: str, seed: int, errors: list[float], steps: int = 800) -> Run:
    """A finished run whose training episodes (100 steps each) tracked ``errors`` (m)."""
    metrics = [
        {"env_steps": str(100 * (k + 1)), "mean_tracking_error": str(error)}
        for k, error in enumerate(errors)
    ]
    summary = {"eval_tracking_error": 0.1, "steps": steps}
    return Run(method, DELAY, seed, Path("."), "finished", summary=summary, metrics=metrics)


def test_the_training_table_shows_whether_a_curve_still_falls() -> None:
    falling = [0.16, 0.15, 0.14, 0.13, 0.12, 0.11, 0.10, 0.08]
    learned = [
        *(_trained("sac", seed, falling) for seed in range(5)),
        _trained("pmdc", 0, [0.05] * 7),
    ]
    rows = {
        row.split(" | ")[0].strip("| "): row for row in table_training(GRID, Cells(learned, 5))[2:]
    }
    assert rows["SAC"].endswith("| 160 | 150 | 140 | 130 | 120 | 110 | 100 | 80 | -20 | yes | – |")
    assert rows["PMDC (SBSP) (1/5 seeds)"].endswith("| 50 | 50 | – | – | – | – |")  # no 8th
    # The classical level over every step, settling included (eval_reward_mean), not over the
    # operator's steps (eval_tracking_error) as the tables have it.
    pd = [
        Run(
            "pd",
            DELAY,
            seed,
            Path("."),
            "finished",
            summary={"eval_tracking_error": 0.1, "eval_reward_mean": -0.07},
        )
        for seed in range(5)
    ]
    rows = {
        row.split(" | ")[0].strip("| "): row
        for row in table_training(GRID, Cells([*learned, *pd], 5))[2:]
    }
    assert rows["SAC"].endswith("| -20 | yes | 70 |")
    assert table_training(GRID, Cells([], 5)) == []


def test_a_curve_leaves_out_the_episode_that_ends_past_the_runs_steps() -> None:
    # A run of 800 steps whose last episode ends at 900, in a grid drawn to 1,600 steps: the
    # episode past the end is no bin of its own, and an episode ending on an edge is the bin's
    # before it.
    run = dataclasses.replace(_trained("sac", 0, [0.1] * 8 + [0.5], steps=900), steps=800)
    curve = -_curve(run, np.linspace(0, 1600, 9))
    assert curve[:4] == pytest.approx([0.1] * 4)
    assert np.isnan(curve[4:]).all()


@pytest.mark.parametrize(
    ("last_two", "verdict"),
    [((0.1029, 0.100), "no"), ((0.1031, 0.100), "yes"), ((0.100, 0.110), "no")],
)
def test_a_curve_still_falls_when_its_last_window_drops_over_3_percent(last_two, verdict) -> None:
    curve = [0.2] * 6 + list(last_two)
    learned = [_trained("sac", seed, curve) for seed in range(5)]
    row = table_training(GRID, Cells(learned, 5))[2]
    assert row.split(" | ")[-2] == verdict


def test_the_predictive_table_shows_how_much_its_gains_and_lead_matter() -> None:
    def row(seed: int, scale: float) -> Run:
        summary = {
            "eval_tracking_error": 0.1,
            "gains_tuning": [
                [30.0, 0.0, 0.10 * scale],
                [60.0, 0.0, 0.08 * scale],
                [5.0, 0.0, 0.30],
            ],
            "tuning_error_without_lead": 0.08 * scale,
            "tuning_error": 0.07 * scale,
            "kp": 60.0,
            "kd": 0.0,
            "lead_steps": 4.0,
        }
        return Run("pd-predictive", DELAY, seed, Path("."), "finished", summary=summary)

    grid = dataclasses.replace(GRID, pd_controllers=("hold", "predictive"))
    table = table_predictive(grid, Cells([row(0, 1.0), row(1, 2.0), row(2, 1.0)], seeds=5))
    assert table[-1] == "| teleop-90-130 (3/5 seeds) | 80.0 | 100.0 | 300.0 | 70.0 | 60/0/4 |"
    assert table_predictive(grid, Cells([], seeds=5)) == []
