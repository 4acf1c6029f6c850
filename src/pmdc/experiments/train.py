"""One training run: a resolved configuration in, a run directory out.

A run directory holds:

* ``config.json``: the resolved :class:`RunConfig` and SAC hyper-parameters;
* ``metrics.csv``: one row per episode, appended and flushed as it ends;
* ``tensorboard/``: the same figures and the losses, as TensorBoard event files;
* ``checkpoints/latest.pt``: everything needed to continue (networks, optimisers, replay, the
  PMDC dynamics model and its buffer, random generators), written at the first episode end
  after every ``checkpoint_every`` steps and at the end, to a temporary file then renamed;
* ``evaluation.npz``: the positions of both arms over those evaluation episodes
  (:class:`pmdc.experiments.evaluation.Evaluation`);
* ``summary.json``: once finished, a deterministic evaluation over ``eval_episodes`` episodes.
  It is written last, so a run directory with a ``summary.json`` is a finished run.

Runs are deterministic on the CPU for a given seed: episode ``k`` resets the environment and the
channel with a seed drawn from ``(seed, k)``, and the learner's generator is checkpointed, so a
run of N steps resumed to 2N gives the same metrics as 2N steps straight (wall times aside).
``steps`` is a lower bound: a run stops at the end of the episode in which it reaches it, since
checkpoints are taken between episodes.

:func:`train_seeds` trains several seeds of one configuration in one process, in lockstep
(:mod:`pmdc.experiments.lockstep`); each writes its run directory as :func:`train` does, and
learns what it learns alone (the same arithmetic: ``tests/experiments/test_lockstep.py``).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

import pmdc
from pmdc.correction.residual import RESIDUAL_CRITICS, check_residual_scale
from pmdc.delays import parse_delay
from pmdc.envs.base import substeps_for
from pmdc.envs.teleop import HISTORIES
from pmdc.experiments.lockstep import METRIC_COLUMNS, SeedFailures, SeedRun, run_lockstep
from pmdc.experiments.parallel import EnvProcess, check_can_start
from pmdc.experiments.residual import residual_base, save_residual_base
from pmdc.experiments.rundir import (
    CHECKPOINT,
    CONFIG,
    LOCK,
    METRICS,
    SUMMARY,
    atomic_write_json,
    checked_directory,
    exclusive,
    read_json,
    remove_temporaries,
    set_aside_finished,
)
from pmdc.experiments.settings import (
    PMDCConfig,
    SystemConfig,
    override,
    parse_assignment,
    setting_keys,
)
from pmdc.learning.nets import fast_cpu_settings
from pmdc.learning.sac import SAC_PRESETS, SACConfig
from pmdc.make import METHODS, check_action_history, check_method_delay, make_env
from pmdc.numbers_csv import is_number
from pmdc.validation import check_choice, check_integer, check_seed

#: Settings a resumed run may change: they do not alter what is learnt.
RESUMABLE_CHANGES = ("steps", "checkpoint_every", "eval_episodes")


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """What one run trains.

    Attributes:
        method: one of :data:`pmdc.make.METHODS`.
        delay: a delay specification (:mod:`pmdc.delays.spec`), kept in its canonical text.
        steps: agent steps to train for (at least; the last episode is finished).
        seed: the one seed every random stream of the run derives from.
        env_id: the local-remote system.
        preset: SAC hyper-parameters, ``paper`` or ``quick``.
        checkpoint_every: steps between checkpoints.
        eval_episodes: deterministic evaluation episodes at the end.
        parallel_env: step the environment (with PMDC's predictor and model training) in a
            second process while SAC updates (:class:`pmdc.experiments.parallel.EnvProcess`): it
            uses two
            cores, and each update samples the replay before the step it overlaps has been
            stored, so a transition is first drawn one update later than otherwise.
        residual_scale: how far a ``forecast-residual`` agent may move its forecast PD's packet
            (:class:`~pmdc.correction.residual.ForecastResidual`; that method only).
        residual_packets: a ``forecast-residual`` agent sees the packets in flight and the
            observation's age, as A-SAC does (that method only).
        residual_critic: what a ``forecast-residual`` agent's critics read
            (:data:`~pmdc.correction.residual.RESIDUAL_CRITICS`): ``view``, its own view, or
            ``hindsight``, BPQL's critic on the true state at the step its packet is applied
            (that method only).
        action_history: what A-SAC's, BPQL's and the conservative agent's views hold of the
            round trip's commands, ``actions`` or (teleop layout) ``packets``
            (:func:`pmdc.make_env`).
        env: the system's keyword arguments.
        sac: SAC's hyper-parameters; ``preset``'s unless given.
        pmdc: the PMDC wrapper's and its ensemble's settings (PMDC methods only).

    :meth:`overridden` applies ``--set`` overrides (:mod:`pmdc.experiments.settings`).
    """

    method: str = "pmdc"
    delay: str = "paper-250-290"
    steps: int = 80_000
    seed: int = 0
    env_id: str = "pmdc/LocalRemotePush-v0"
    preset: str = "paper"
    checkpoint_every: int = 10_000
    eval_episodes: int = 10
    parallel_env: bool = False
    residual_scale: float = 0.5
    residual_packets: bool = True
    residual_critic: str = "view"
    action_history: str = "actions"
    env: SystemConfig = field(default_factory=SystemConfig)
    sac: SACConfig = None  # type: ignore[assignment]  # preset's, resolved in __post_init__
    pmdc: PMDCConfig = field(default_factory=PMDCConfig)

    def __post_init__(self) -> None:
        choices = {"method": METHODS, "env_id": pmdc.ENV_IDS, "preset": tuple(SAC_PRESETS)}
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"{name} must be one of {list(allowed)}, got {getattr(self, name)!r}"
                )
        for name in ("steps", "checkpoint_every", "eval_episodes"):
            check_integer(name, getattr(self, name), minimum=1)
        check_seed("seed", self.seed)
        # Stored in its canonical text; checked at the system's period before any work.
        substeps_for(self.env.control_period_ms)
        spec = parse_delay(self.delay)
        check_method_delay(self.method, spec, self.env.control_period_ms, self.env.controller)
        object.__setattr__(self, "delay", spec.text)
        if not isinstance(self.parallel_env, bool):
            raise TypeError(f"parallel_env must be True or False, got {self.parallel_env!r}")
        check_residual_scale(self.residual_scale)
        if not isinstance(self.residual_packets, bool):
            raise TypeError(
                f"residual_packets must be True or False, got {self.residual_packets!r}"
            )
        check_choice("action_history", self.action_history, HISTORIES)
        check_choice("residual_critic", self.residual_critic, RESIDUAL_CRITICS)
        if self.residual_critic != "view" and self.method != "forecast-residual":
            raise ValueError(
                f"residual_critic {self.residual_critic!r} is for method 'forecast-residual' "
                f"(the others' critics are their method's), got method {self.method!r}"
            )
        if self.sac is None:
            object.__setattr__(self, "sac", SAC_PRESETS[self.preset])

    def overridden(self, assignments: Sequence[str]) -> RunConfig:
        """This configuration with ``key=value`` overrides applied, in order.

        Keys are ``run.<field>`` for this class's own fields and ``env.``, ``sac.`` and
        ``pmdc.`` paths into its sections (:mod:`pmdc.experiments.settings`).

        Raises:
            ValueError: for an unknown key (listing the valid ones) or a badly typed value.
        """
        own = [f.name for f in dataclasses.fields(self) if f.name not in ("env", "sac", "pmdc")]
        valid = [f"run.{name}" for name in own] + [
            key for key in setting_keys(self) if key.split(".")[0] in ("env", "sac", "pmdc")
        ]
        config = self
        parsed = [parse_assignment(assignment) for assignment in assignments]
        # A preset brings its own SAC settings: it goes first, so sac.* overrides stay.
        parsed.sort(key=lambda pair: pair[0] != "run.preset")
        for key, text in parsed:
            path = key.removeprefix("run.") if key.startswith("run.") else key
            if (key.startswith("run.") and path not in own) or (
                not key.startswith("run.") and key.split(".")[0] not in ("env", "sac", "pmdc")
            ):
                raise ValueError(f"unknown setting {key!r}; valid ones: {', '.join(valid)}")
            if path == "preset":  # a new preset brings its own SAC settings
                config = dataclasses.replace(config, preset=text, sac=None)  # type: ignore[arg-type]
                continue
            config = override(config, path, text, valid=valid, name=key)
        return config

    def as_dict(self) -> dict[str, Any]:
        """The resolved configuration, as ``config.json`` stores it."""
        return dataclasses.asdict(self)


def _check_residual(config: RunConfig) -> None:
    """Refuse a ``forecast-residual`` run its forecast PD cannot be fitted for, before any work.

    Checked when the run starts, not in :class:`RunConfig`, whose overrides pass through
    configurations that set the delay and the system one at a time.
    """
    if parse_delay(config.delay).layout != "teleop":
        raise ValueError(
            f"delay must be a teleop one for method 'forecast-residual' (its forecast PD sends "
            f"setpoints), got {config.delay!r}"
        )
    for name, needed in (("command", "gains+setpoint"), ("observation", "scene")):
        if (actual := getattr(config.env, name)) != needed:
            raise ValueError(
                f"env.{name} must be {needed!r} for method 'forecast-residual' (its forecast "
                f"PD's), got {actual!r}"
            )
    if config.parallel_env:
        raise ValueError(
            "parallel_env must be False for method 'forecast-residual' (its forecast PD is "
            "fitted in the training process)"
        )


def _check_view(config: RunConfig) -> None:
    """Refuse a view the run's method, layout or process cannot have, before any work.

    The action history must fit the method and the layout (:func:`pmdc.make.
    check_action_history`); BPQL's critic reads the true transitions, which the environment's
    own process (``parallel_env``) does not send back.
    """
    check_action_history(config.action_history, config.method, parse_delay(config.delay))
    if config.parallel_env and config.method in ("bpql", "conservative-bpql"):
        raise ValueError(
            f"parallel_env must be False for method {config.method!r} (its critic learns from "
            "the true transitions, which the environment's own process does not return)"
        )


def _check_setpoint_frame(config: RunConfig) -> None:
    """Refuse ``pmdc.setpoint_frame="forecast"`` where there is no forecast to frame.

    Before any work, like :func:`_check_residual`, when the run starts.
    """
    if config.pmdc.setpoint_frame == "local":
        return
    if config.method not in ("pmdc", "pmdc-absp"):
        raise ValueError(
            f"pmdc.setpoint_frame={config.pmdc.setpoint_frame!r} is for methods 'pmdc' and "
            f"'pmdc-absp' (their ensemble forecasts the operator), got method {config.method!r}"
        )
    if parse_delay(config.delay).layout != "teleop" or config.env.command != "gains+setpoint":
        raise ValueError(
            f"pmdc.setpoint_frame={config.pmdc.setpoint_frame!r} needs a teleop delay and "
            f"env.command='gains+setpoint', got delay {config.delay!r} and command "
            f"{config.env.command!r}"
        )


def _prepare(config: RunConfig, out: Path, *, resume: bool, load: bool) -> dict[str, Any] | None:
    """Check the run directory before any work; the checkpoint to resume from, if ``load``."""
    config_path, checkpoint_path = out / CONFIG, out / CHECKPOINT
    if out.exists() and not out.is_dir():
        raise ValueError(f"out {str(out)!r} is a file, not a run directory")
    if config_path.exists():
        saved = read_json(config_path)
        if not resume:
            raise ValueError(
                f"out {str(out)!r} already holds a run; pass resume=True (--resume) to continue it"
            )
        if not isinstance(saved, dict):
            raise ValueError(f"{str(config_path)!r} is not a run's configuration (a JSON object)")
        current = _flat(json.loads(json.dumps(config.as_dict())))  # tuples as JSON lists
        # A setting added since the run began has its default there.
        defaults = _flat(json.loads(json.dumps(RunConfig().as_dict())))
        saved = _flat(saved)
        saved = {**{key: defaults[key] for key in current if key not in saved}, **saved}
        mismatched = {
            key: (saved[key], value)
            for key, value in current.items()
            if key not in RESUMABLE_CHANGES and saved[key] != value
        }
        if mismatched:
            raise ValueError(
                f"the run in {str(out)!r} has an incompatible configuration: "
                + ", ".join(
                    f"{key} was {old!r}, now {new!r}" for key, (old, new) in mismatched.items()
                )
            )
    elif out.exists() and any(path.name != LOCK for path in out.iterdir()):
        raise ValueError(f"out {str(out)!r} exists and is not a pmdc run directory")
    if load and resume and checkpoint_path.exists():
        return _load_checkpoint(checkpoint_path)
    return None


def _flat(config: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested configuration as dotted keys: ``{"sac.tau": 0.005, ...}``."""
    flat: dict[str, Any] = {}
    for key, value in config.items():
        if isinstance(value, dict):
            flat.update(_flat(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


#: What every checkpoint holds.
CHECKPOINT_KEYS = ("agent", "dynamics", "steps", "episode", "wall")


def _load_checkpoint(path: Path) -> dict[str, Any]:
    """The checkpoint in ``path``, or a one-line ``ValueError`` saying what is wrong with it."""
    advice = f"start the run over in a new --out, or delete {str(path)!r} to retrain from step 0"
    try:
        checkpoint = torch.load(path, weights_only=False)
    except Exception as error:  # torch raises many kinds for a damaged zip or pickle
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ValueError(
            f"checkpoint {str(path)!r} cannot be read ({type(error).__name__}: {reason}): it is "
            f"truncated or not a pmdc checkpoint; {advice}"
        ) from None
    missing = [
        key for key in CHECKPOINT_KEYS if not isinstance(checkpoint, dict) or key not in checkpoint
    ]
    if missing:
        raise ValueError(
            f"checkpoint {str(path)!r} is not a pmdc checkpoint (it lacks {', '.join(missing)}); "
            f"{advice}"
        )
    return checkpoint


def _check_metrics(path: Path, checkpoint: dict[str, Any] | None) -> None:
    """Refuse to continue a ``metrics.csv`` that disagrees with the checkpoint it resumes.

    The file must start with the columns' header and hold, whole and numeric, at least the
    checkpoint's episodes, the last of them ending at the checkpoint's step; rows after it
    (episodes the checkpoint does not cover) are cut off by the resume.

    Raises:
        ValueError: naming the file and the mismatch.
    """
    if checkpoint is None or not path.exists():
        if checkpoint is not None and checkpoint["episode"] > 0:
            raise ValueError(_metrics_mismatch(path, "is missing", checkpoint))
        return
    try:
        with path.open(encoding="utf-8", newline="") as file:
            rows = list(csv.reader(file))
    except (UnicodeDecodeError, csv.Error) as error:
        raise ValueError(_metrics_mismatch(path, f"cannot be read ({error})", checkpoint)) from None
    if not rows or rows[0] != METRIC_COLUMNS:
        raise ValueError(_metrics_mismatch(path, "does not start with its header", checkpoint))
    episodes = checkpoint["episode"]
    covered = rows[1 : episodes + 1]
    for number, row in enumerate(covered, start=2):
        if len(row) != len(METRIC_COLUMNS) or not all(is_number(field) for field in row[:5]):
            raise ValueError(_metrics_mismatch(path, f"line {number} is damaged", checkpoint))
    if len(covered) < episodes:
        raise ValueError(_metrics_mismatch(path, f"holds {len(covered)} episodes", checkpoint))
    if episodes and int(float(covered[-1][1])) != checkpoint["steps"]:
        raise ValueError(
            _metrics_mismatch(
                path, f"has episode {episodes - 1} end at step {covered[-1][1]}", checkpoint
            )
        )


def _metrics_mismatch(path: Path, problem: str, checkpoint: dict[str, Any]) -> str:
    return (
        f"{str(path)!r} {problem}, where the checkpoint covers {checkpoint['episode']} episodes "
        f"and {checkpoint['steps']} steps: the run's records are damaged; start it over in a "
        "new --out"
    )


def train(
    config: RunConfig,
    out: str | os.PathLike[str],
    *,
    resume: bool = False,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Train ``config`` into the run directory ``out``; returns the summary.

    Raises:
        ValueError: for a directory that holds another run (unless ``resume``), a checkpoint
            of an incompatible configuration, or ``parallel_env`` in a daemonic process,
            before any work starts.
    """
    try:
        return train_seeds([config], [out], resume=resume, progress=progress)[0]
    except SeedFailures as failures:
        raise next(iter(failures.failures.values())) from None


def train_seeds(
    configs: Sequence[RunConfig],
    outs: Sequence[str | os.PathLike[str]],
    *,
    resume: bool = False,
    progress: bool | None = None,
) -> list[dict[str, Any]]:
    """Train several seeds of one configuration together (:mod:`pmdc.experiments.lockstep`).

    Args:
        configs: the seeds' configurations: equal but for ``seed``, each seed once.
        outs: their run directories, one each, written as :func:`train` writes one.
        resume: continue runs already there (each from its own checkpoint).
        progress: show one progress bar for them all (default: on a terminal).

    Returns:
        The seeds' summaries, in order.

    Raises:
        ValueError: for configurations of different cells, a repeated seed or directory, or
            any of :func:`train`'s refusals, before any work starts.
        SeedFailures: if some seeds failed; the others finished.
    """
    configs, paths = list(configs), [checked_directory("out", out) for out in outs]
    _check_one_cell(configs, paths)
    if configs[0].parallel_env:
        check_can_start()
    for config, path in zip(configs, paths, strict=True):
        if config.method == "forecast-residual":
            _check_residual(config)
        _check_setpoint_frame(config)
        _check_view(config)
        _prepare(config, path, resume=resume, load=False)  # every check before the first write
    created = [not path.exists() for path in paths]
    try:
        with ExitStack() as held:
            for path in paths:
                path.mkdir(parents=True, exist_ok=True)
                held.enter_context(exclusive(path))
            return _train_held(configs, paths, resume, progress)
    except BaseException:
        for path, new in zip(paths, created, strict=True):
            if new and path.is_dir() and [p.name for p in path.iterdir()] == [LOCK]:
                shutil.rmtree(path)  # refused before its first file: leave nothing behind
        raise


def _check_one_cell(configs: list[RunConfig], paths: list[Path]) -> None:
    """Refuse seeds that are not of one configuration, or that repeat a seed or a directory."""
    if not configs or len(configs) != len(paths):
        raise ValueError(
            f"configs and outs must be non-empty and of one length, got {len(configs)} "
            f"and {len(paths)}"
        )
    cell = dataclasses.replace(configs[0], seed=0)
    for config in configs[1:]:
        if dataclasses.replace(config, seed=0) != cell:
            differ = [
                key
                for key, value in _flat(config.as_dict()).items()
                if key != "seed" and _flat(configs[0].as_dict())[key] != value
            ]
            raise ValueError(
                "seeds trained together must share their configuration but for the seed; "
                f"seed {config.seed} differs from seed {configs[0].seed} in {', '.join(differ)}"
            )
    named: list[tuple[str, list[object]]] = [
        ("seed", [c.seed for c in configs]),
        ("out", [str(p.resolve()) for p in paths]),
    ]
    for name, values in named:
        repeated = [v for v in dict.fromkeys(values) if values.count(v) > 1]
        if repeated:
            raise ValueError(f"each {name} must appear once, got {repeated[0]} twice")


def _train_held(
    configs: list[RunConfig], paths: list[Path], resume: bool, progress: bool | None
) -> list[dict[str, Any]]:
    """:func:`train_seeds`'s work, in run directories this process holds."""
    summaries: dict[int, dict[str, Any]] = {}
    pending = []
    for index, (config, path) in enumerate(zip(configs, paths, strict=True)):
        remove_temporaries(path)  # left by a write killed outright; nobody else writes now
        checkpoint = _prepare(config, path, resume=resume, load=True)
        _check_metrics(path / METRICS, checkpoint)
        finished = _finished_summary(path, config, checkpoint)
        if finished is None:
            _check_not_past(path, config, checkpoint)
            pending.append((index, config, path, checkpoint))
        else:
            summaries[index] = finished
    failures: dict[int, BaseException] = {}
    if pending:
        fast_cpu_settings()
        envs: list[Any] = []
        bases: list[dict[str, Any] | None] = []
        try:
            for _, config, path, _ in pending:  # before the first write: a failure writes nothing
                bases.append(
                    residual_base(config, path) if config.method == "forecast-residual" else None
                )
                envs.append(_build_env(config, bases[-1]))
            runs = []
            for (_, config, path, checkpoint), env, base in zip(pending, envs, bases, strict=True):
                set_aside_finished(path)  # a finished run extended is unfinished
                atomic_write_json(path / CONFIG, config.as_dict())  # first: now a run's directory
                if base is not None:
                    save_residual_base(path, base)
                (path / CHECKPOINT).parent.mkdir(exist_ok=True)
                runs.append(SeedRun(config, path, checkpoint, env))
            run_lockstep(runs, progress)
        finally:
            for env in envs:
                env.close()
        for (index, config, _, _), run in zip(pending, runs, strict=True):
            if run.error is not None:
                failures[config.seed] = run.error
            else:
                summaries[index] = run.summary  # type: ignore[assignment]
    if failures:
        raise SeedFailures(failures, {configs[i].seed: summary for i, summary in summaries.items()})
    return [summaries[index] for index in range(len(configs))]


def _build_env(config: RunConfig, residual_kwargs: dict[str, Any] | None = None) -> Any:
    """The seed's environment; PMDC's ensemble training deferred to the lockstep loop.

    With ``parallel_env`` the environment steps in a process of its own, where its ensemble
    trains itself. ``residual_kwargs``: a ``forecast-residual`` run's forecast PD
    (:func:`pmdc.experiments.residual.residual_base`).
    """
    pmdc_kwargs = config.pmdc.kwargs()
    if config.method.startswith("pmdc") and not config.parallel_env:
        pmdc_kwargs["defer_training"] = True
    build = EnvProcess if config.parallel_env else make_env
    return build(
        config.env_id,
        delay=config.delay,
        method=config.method,
        seed=config.seed,
        pmdc_kwargs=pmdc_kwargs,
        residual_kwargs=residual_kwargs,
        action_history=config.action_history,
        **config.env.kwargs(),
    )


def _check_not_past(out: Path, config: RunConfig, checkpoint: dict[str, Any] | None) -> None:
    """Refuse an unfinished run whose checkpoint is past the episode that ends its steps.

    A run's final checkpoint ends the first episode to reach ``config.steps``; one further on
    was being trained on to more steps (given them by a ``run.steps`` override or the extension
    rule) and stopped before it finished them.
    """
    if checkpoint is None or checkpoint["steps"] < config.steps or checkpoint["episode"] < 2:
        return
    with (out / METRICS).open(newline="") as file:  # whole up to the checkpoint: _check_metrics
        rows = list(csv.reader(file))[1 : checkpoint["episode"] + 1]
    if float(rows[-2][1]) >= config.steps:
        raise ValueError(
            f"the run in {str(out)!r} has trained {checkpoint['steps']} steps, past the "
            f"{config.steps} asked for, and has not finished: it was being trained on to more "
            "steps; ask for those again (the grid's extend_steps or run.steps), or train it "
            "into a new --out"
        )


def _finished_summary(
    out: Path, config: RunConfig, checkpoint: dict[str, Any] | None
) -> dict[str, Any] | None:
    """The summary of a run already finished with at least ``config.steps``; else ``None``.

    Resuming such a run changes nothing: no re-evaluation, no new ``config.json``. A finished
    run resumed with more steps goes on training from its final checkpoint.

    Raises:
        ValueError: for a damaged summary, or a finished run to extend without its checkpoint.
    """
    if not (out / SUMMARY).is_file():
        return None
    summary = read_json(out / SUMMARY)
    if not isinstance(summary, dict) or not isinstance(summary.get("steps"), int):
        raise ValueError(
            f"{str(out / SUMMARY)!r} is damaged (no step count); delete it and resume to "
            "re-evaluate the run"
        )
    if summary["steps"] >= config.steps:
        return summary
    if checkpoint is None:
        raise ValueError(
            f"the run in {str(out)!r} finished at {summary['steps']} steps and has no checkpoint "
            f"to go on from to {config.steps} (`make results` leaves checkpoints out); train "
            "it into a new --out"
        )
    return None
