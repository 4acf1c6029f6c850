"""Grids as TOML files: the shipped ones, a user's, and every error a file can make."""

import dataclasses
from pathlib import Path

import pytest

from pmdc.cli import main
from pmdc.experiments.baseline import FixedGainRunConfig, run_fixed_gains
from pmdc.experiments.grids import GRIDS, Grid, load_grid
from pmdc.experiments.report import collect

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def test_the_shipped_grids_are_the_papers() -> None:
    paper, quick = GRIDS["paper"], GRIDS["quick"]
    assert paper.methods == ("sac", "asac", "asac-no-age", "pmdc", "pmdc-absp")
    assert paper.delays == ("paper-90-130", "paper-170-210", "paper-250-290")
    assert (paper.steps, paper.seeds, len(paper.pd_kp_grid)) == (80_000, 5, 12)
    assert len(paper.jobs()) == 5 * (3 + 15 + 1)
    assert (quick.steps, quick.seeds, quick.methods) == (3_000, 2, paper.methods)  # its base
    assert load_grid("paper") is paper


def test_the_teleop_grid_puts_the_constant_delay_methods_behind_the_playout_buffer() -> None:
    teleop = GRIDS["teleop"]
    assert teleop.delays == ("teleop-90-130", "teleop-170-210", "teleop-250-290", "teleop-wifi")
    jobs = {job.name: job.config for job in teleop.jobs(1)}
    assert len(jobs) == 4 * (7 + 6)  # the reference rows and the learners, per delay
    forecasting = ("pd-predictive", "pd-forecast", "pd-forecast-hold")
    for name, config in jobs.items():
        method = name.split("/")[0]
        classical = method.startswith("pd") and method not in forecasting
        assert config.env.command == ("gains" if classical else "gains+setpoint")
        assert config.env.operator == "human"
        if method in ("pmdc", "pmdc-absp", "bpql", "pd-predictive", "pd-forecast"):
            assert config.env.controller == "buffer"
        elif not method.startswith("pd") or method == "pd-forecast-hold":
            assert config.env.controller == "hold"


def test_the_teleop_ablations_change_one_thing_at_teleop_170_210() -> None:
    teleop = GRIDS["teleop"]
    changed = {"teleop-expert": {"operator": "scripted"}}
    changed["teleop-paper-io"] = {"command": "gains", "observation": "paper"}
    for name, settings in changed.items():
        ablation = GRIDS[name]
        assert ablation.delays == ("teleop-170-210",)
        assert ablation.env == {**teleop.env, **settings}
        # The teleop grid's cell overrides name teleop-90-130 cells, which the ablations lack.
        overrides = {
            key: value for key, value in teleop.as_dict()["overrides"].items() if "/" not in key
        }
        expected = {**teleop.as_dict(), "name": name, "delays": ["teleop-170-210"]}
        expected["overrides"] = overrides
        assert {**ablation.as_dict(), "env": None} == {**expected, "env": None}
        assert load_grid(name) is ablation


def test_the_teleop_grids_classical_rows_run(tmp_path: Path) -> None:
    row = next(job for job in GRIDS["teleop"].jobs(1) if job.name.startswith("pd-buffer/"))
    assert isinstance(row.config, FixedGainRunConfig)
    small = dataclasses.replace(
        row.config, env_id=POINT_MASS, kp_grid=(20.0,), kd_grid=(0.0,), tuning_episodes=1,
        eval_episodes=1,
    )  # fmt: skip
    assert run_fixed_gains(small, tmp_path / "pd-buffer")["eval_episodes"] == 1


def test_a_users_grid_runs_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    grid = tmp_path / "lossy.toml"
    grid.write_text(
        'base = "quick"\n'
        f'env_id = "{POINT_MASS}"\n'
        'methods = ["sac", "pmdc"]\n'
        "steps = 300\n"
        "seeds = 1\n"
        "eval_episodes = 1\n"
        "delay_free_reference = false\n"
        "pd_kp_grid = [60.0]\n"
        "pd_kd_grid = [0.0]\n"
        "pd_tuning_episodes = 1\n"
        "[delays]\n"
        'lossy = "preset=paper-90-130 observation_loss=0.1"\n'
        '"paper-90-130" = "paper-90-130"\n'
        "[overrides]\n"
        'pmdc = ["pmdc.train_every=2"]\n'
        '"sac/lossy" = ["sac.learning_starts=100"]\n'
        "[labels]\n"
        'lossy = "90-130, 10% loss"\n'
    )
    out = tmp_path / "sweep"
    assert main(["reproduce", "--grid", str(grid), "--out", str(out), "--workers", "2"]) == 0
    assert "6 of 6 runs finished" in capsys.readouterr().out
    config = (out / "sac/lossy/seed-0/config.json").read_text()
    assert '"delay": "action=8 observation=1-5 observation_loss=0.1"' in config
    assert '"learning_starts": 100' in config
    assert '"train_every": 2' in (out / "pmdc/lossy/seed-0/config.json").read_text()
    report = (out / "REPORT.md").read_text()
    assert "| method | 90-130, 10% loss | 90-130 ms |" in report  # its columns, labels, order
    assert "The paper's Table II, as published" not in report  # only beside the paper's grid
    assert "RTX 3080" not in report
    grid_read, _, runs = collect(out)
    assert grid_read.name == "lossy" and all(run.status == "finished" for run in runs)
    assert {run.alpha for run in runs} == {8}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("steps = [", "is not valid TOML"),
        ("stepz = 3", "stepz is not a grid setting; valid ones: name, env_id, methods"),
        ('methods = ["ppo"]', "methods must be a non-empty subset of"),
        ("[delays]\nslow = 'action=fast'", "action delay must be steps"),
        ('delays = ["my-delay"]', "'my-delay' is neither a preset"),
        ("[delays]\n'a/b' = '8'", "must be a directory name"),
        ("[overrides]\nsac = ['sac.tau=x']", "sac.tau must be a number, got 'x'"),
        ("[overrides]\nppo = ['sac.tau=1']", "overrides key 'ppo' must be a method"),
        ("[env]\ncontrol_period_ms = 3", "control_period_ms must be a multiple of the 2 ms"),
        ('base = "nope.toml"', "grid must be one of"),
    ],
)
def test_a_bad_grid_file_is_one_line_naming_the_file(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    with pytest.raises(ValueError) as caught:
        load_grid(path)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_a_sweep_record_from_before_new_settings_is_the_same_grid(tmp_path: Path) -> None:
    import json

    record = {"grid": GRIDS["paper"].as_dict(), "seeds": 5}
    for key in ("delay_specs", "env", "overrides", "labels"):
        del record["grid"][key]
    (tmp_path / "sweep.json").write_text(json.dumps(record))
    from pmdc.experiments.sweep import prepare

    assert len(prepare(GRIDS["paper"], tmp_path)) == 5 * 19
    assert isinstance(Grid.from_dict(record["grid"]), Grid)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('methods = ["sac", "sac"]', "methods must not repeat, got sac twice"),
        ('delays = ["none"]', "must not hold 'none' while delay_free_reference is on"),
        ("[overrides]\nsac = ['run.delay=none']", "give delays in the grid's delays table"),
    ],
)
def test_a_grid_runs_each_cell_once(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "twice.toml"
    path.write_text('base = "quick"\n' + text + "\n")
    with pytest.raises(ValueError, match=message):
        load_grid(path)


def test_classical_controllers_get_pd_rows_in_teleop_grids_only() -> None:
    teleop = dataclasses.replace(
        GRIDS["quick"],
        methods=("sac", "asac"),
        delays=("teleop-90-130",),
        pd_controllers=("hold", "buffer"),
    )
    names = {job.name.split("/")[0] for job in teleop.jobs(1)}
    assert {"pd", "pd-buffer"} <= names
    buffered = next(job for job in teleop.jobs(1) if job.name.startswith("pd-buffer/"))
    assert buffered.config.env.controller == "buffer"
    with pytest.raises(ValueError, match="pd_controllers buffer need the teleoperation layout"):
        dataclasses.replace(GRIDS["quick"], pd_controllers=("hold", "buffer"))
    with pytest.raises(ValueError, match=r"pd_controllers must be a non-empty subset of \['hold'"):
        dataclasses.replace(GRIDS["quick"], pd_controllers=("smith",))


def test_a_grid_file_turns_its_bases_extension_rule_off_with_zero(tmp_path: Path) -> None:
    path = tmp_path / "trial.toml"
    path.write_text('base = "teleop"\nsteps = 30000\n')
    assert load_grid(path).extend_steps == 160_000  # the base's rule, inherited
    path.write_text('base = "teleop"\nsteps = 30000\nextend_steps = 0\n')
    assert load_grid(path).extend_steps is None
    path.write_text('base = "teleop"\nsteps = 30000\nextend_steps = false\n')
    with pytest.raises(ValueError, match=r"or absent \(0 in a grid file\) for no extension"):
        load_grid(path)
