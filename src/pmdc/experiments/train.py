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
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

import pmdc
from pmdc.delays import parse_delay
from pmdc.envs.base import substeps_for
from pmdc.experiments.evaluation import episode_seed, evaluate
from pmdc.experiments.parallel import EnvProcess, check_can_start, on_env
from pmdc.experiments.rundir import (
    CHECKPOINT,
    CONFIG,
    EVALUATION,
    LOCK,
    METRICS,
    SUMMARY,
    atomic_path,
    atomic_write_json,
    atomic_write_text,
    checked_directory,
    exclusive,
    read_json,
    remove_temporaries,
)
from pmdc.experiments.settings import (
    PMDCConfig,
    SystemConfig,
    override,
    parse_assignment,
    setting_keys,
)
from pmdc.learning.dynamics import EnsembleDivergence, EnsembleDynamics
from pmdc.learning.sac import SAC, SAC_PRESETS, SACConfig
from pmdc.make import METHODS, make_env
from pmdc.numbers_csv import is_number
from pmdc.validation import check_integer, check_seed

#: Settings a resumed run may change: they do not alter what is learnt.
RESUMABLE_CHANGES = ("steps", "checkpoint_every", "eval_episodes")

METRIC_COLUMNS = [
    "episode",
    "env_steps",
    "episode_reward",
    "mean_tracking_error",
    "wall_time",
    "model_evaluations",
    "ensemble_variance",
]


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
        action, _ = spec.distributions(self.env.control_period_ms)
        if self.method.startswith("pmdc") and (
            action.min_steps != action.max_steps or spec.action_loss > 0
        ):
            raise ValueError(
                f"method {self.method!r} needs a constant, lossless action delay (its predictor "
                f"looks a fixed alpha steps ahead), got delay {spec.text!r}"
            )
        object.__setattr__(self, "delay", spec.text)
        if not isinstance(self.parallel_env, bool):
            raise TypeError(f"parallel_env must be True or False, got {self.parallel_env!r}")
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


class _Progress:
    """A tqdm bar with steps/s, the latest episode reward and the ETA; silent off a terminal."""

    def __init__(self, total: int, initial: int, enabled: bool | None) -> None:
        from tqdm import tqdm

        enabled = sys.stderr.isatty() if enabled is None else enabled
        self.bar = tqdm(total=total, initial=initial, unit="step", disable=not enabled)

    def update(self, steps: int, reward: float | None = None) -> None:
        self.bar.update(steps)
        if reward is not None:
            self.bar.set_postfix(reward=f"{reward:.2f}", refresh=False)

    def close(self) -> None:
        self.bar.close()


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
    out = checked_directory("out", out)
    if config.parallel_env:
        check_can_start()
    _prepare(config, out, resume=resume, load=False)  # every check before the first write
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with exclusive(out):
            return _train_held(config, out, resume, progress)
    except BaseException:
        if created and [path.name for path in out.iterdir()] == [LOCK]:
            shutil.rmtree(out)  # refused before its first file: leave nothing behind
        raise


def _train_held(
    config: RunConfig, out: Path, resume: bool, progress: bool | None
) -> dict[str, Any]:
    """:func:`train`'s work, in a run directory this process holds."""
    remove_temporaries(out)  # left by a write killed outright; nobody else writes now
    checkpoint = _prepare(config, out, resume=resume, load=True)
    _check_metrics(out / METRICS, checkpoint)
    finished = _finished_summary(out, config, checkpoint)
    if finished is not None:
        return finished
    torch.set_num_threads(1)  # measured here: 2 intra-op threads are ~6x slower on these nets
    torch.set_flush_denormal(True)  # tiny Adam moments turn denormal: ~20% of an update's time
    build = EnvProcess if config.parallel_env else make_env
    env = build(  # before the first write: a system or view that cannot be built writes nothing
        config.env_id,
        delay=config.delay,
        method=config.method,
        seed=config.seed,
        pmdc_kwargs=config.pmdc.kwargs(),
        **config.env.kwargs(),
    )
    try:
        (out / SUMMARY).unlink(missing_ok=True)  # a finished run extended is unfinished again
        atomic_write_json(out / CONFIG, config.as_dict())  # first: the directory is now a run's
        (out / CHECKPOINT).parent.mkdir(exist_ok=True)
        return _train(config, out, checkpoint, env, progress)
    finally:
        env.close()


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


def _train(
    config: RunConfig,
    out: Path,
    checkpoint: dict[str, Any] | None,
    env: Any,
    progress: bool | None,
) -> dict[str, Any]:
    obs_dim, action_dim = env.observation_space.shape[0], env.action_space.shape[0]
    agent = SAC(obs_dim, action_dim, config.sac, seed=config.seed)
    steps, episode, wall_offset = 0, 0, 0.0
    if checkpoint is not None:
        agent.load_state_dict(checkpoint["agent"])
        if checkpoint["dynamics"] is not None:
            on_env(env, _load_dynamics_state, checkpoint["dynamics"])
        steps, episode, wall_offset = checkpoint["steps"], checkpoint["episode"], checkpoint["wall"]
    _truncate_metrics(out / METRICS, episode)

    writer = _EventWriter(out / "tensorboard", purge_step=steps)
    bar = _Progress(config.steps, steps, progress)
    start = time.perf_counter() - wall_offset
    next_checkpoint = (steps // config.checkpoint_every + 1) * config.checkpoint_every

    def save() -> None:
        state = {
            "agent": agent.state_dict(),
            "dynamics": on_env(env, _dynamics_state),
            "steps": steps,
            "episode": episode,
            "wall": time.perf_counter() - start,
        }
        try:
            with atomic_path(out / CHECKPOINT) as temporary:
                torch.save(state, temporary)
        except (OSError, RuntimeError) as error:  # torch reports a failed write as RuntimeError
            raise OSError(
                f"could not write the checkpoint {str(out / CHECKPOINT)!r} "
                f"({_first_line(error)}); free disk space or make the folder writable, then "
                "--resume: the run goes on from its previous checkpoint"
            ) from None

    try:
        with (out / METRICS).open("a", newline="") as metrics_file:
            metrics = csv.DictWriter(metrics_file, fieldnames=METRIC_COLUMNS)
            if metrics_file.tell() == 0:
                metrics.writeheader()
            while steps < config.steps:
                try:
                    row, losses = run_episode(env, agent, config.sac, episode, config.seed, steps)
                except EnsembleDivergence as error:
                    raise EnsembleDivergence(
                        f"{error} (episode {episode}, from step {steps})"
                    ) from None
                steps = row["env_steps"]
                row["wall_time"] = round(time.perf_counter() - start, 3)
                metrics.writerow(row)
                metrics_file.flush()
                for name in ("episode_reward", "mean_tracking_error", "model_evaluations"):
                    writer.add_scalar(f"episode/{name}", row[name], steps)
                for name, value in losses.items():
                    writer.add_scalar(f"train/{name}", value, steps)
                bar.update(row["env_steps"] - bar.bar.n, row["episode_reward"])
                episode += 1
                if steps >= next_checkpoint:
                    save()
                    next_checkpoint += config.checkpoint_every
        save()
    finally:
        bar.close()
        writer.close()

    wall_time = time.perf_counter() - start
    evaluation = evaluate(
        env, lambda obs: agent.act(obs, deterministic=True), config.eval_episodes, config.seed
    )
    evaluation.save(out / EVALUATION)
    summary = {"steps": steps, "episodes": episode, "wall_time": wall_time}
    summary.update(evaluation.summary())
    atomic_write_json(out / SUMMARY, summary)
    return summary


def _first_line(error: BaseException) -> str:
    return (str(error).splitlines() or [type(error).__name__])[0]


class _EventWriter:
    """TensorBoard's ``SummaryWriter``, whose failures are one ``OSError`` naming its folder.

    TensorBoard writes from a thread of its own, which on a failure (a full disk, say) prints
    its own traceback and leaves the exception for the next call here; that thread stays quiet,
    and the next call raises the one-line error.
    """

    def __init__(self, folder: Path, purge_step: int) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.folder = folder
        self._writer = self._guarded(SummaryWriter, str(folder), purge_step=purge_step)
        self._hook = threading.excepthook  # after: a writer that fails to start changes nothing
        threading.excepthook = self._quiet

    def _quiet(self, args: threading.ExceptHookArgs) -> None:
        if type(args.thread).__name__ != "_AsyncWriterThread":
            self._hook(args)

    def _guarded(self, call: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        try:
            return call(*args, **kwargs)
        except OSError as error:
            raise OSError(
                f"could not write TensorBoard events in {str(self.folder)!r} "
                f"({_first_line(error)}); free disk space, then --resume"
            ) from None

    def add_scalar(self, tag: str, value: float, step: int) -> None:
        self._guarded(self._writer.add_scalar, tag, value, step)

    def close(self) -> None:
        try:
            self._guarded(self._writer.close)
        finally:
            threading.excepthook = self._hook


def _dynamics_state(env: Any) -> dict[str, Any] | None:
    """The PMDC ensemble's state, for checkpoints; ``None`` for the other methods."""
    model = getattr(env, "model", None)
    return model.state_dict() if isinstance(model, EnsembleDynamics) else None


def _load_dynamics_state(env: Any, state: dict[str, Any]) -> None:
    env.model.load_state_dict(state)


def _truncate_metrics(path: Path, episodes: int) -> None:
    """Keep the header and the first ``episodes`` rows: those the checkpoint covers."""
    if not path.exists():
        return
    with path.open(encoding="utf-8", newline="") as file:  # newline="": the rows' CRLF kept
        lines = file.read().splitlines(keepends=True)
    atomic_write_text(path, "".join(lines[: episodes + 1]))


def run_episode(
    env: Any, agent: SAC, sac: SACConfig, episode: int, seed: int, steps: int
) -> tuple[dict[str, Any], dict[str, float]]:
    """Run episode ``episode`` of a run, learning as SB3's SAC does; its metrics row and losses.

    Uniformly random actions until ``learning_starts`` steps, then the policy's, with
    ``gradient_steps`` updates every ``train_freq`` steps. ``steps`` counts the run's steps
    before this episode. With an :class:`~pmdc.experiments.parallel.EnvProcess`, each step's
    updates run while the environment steps, before its transition is stored.
    """
    overlapped = isinstance(env, EnvProcess)
    observation, info = env.reset(seed=episode_seed(seed, episode))
    total_reward, errors, variances, losses = 0.0, [], [], {}
    done = False
    while not done:
        if steps < sac.learning_starts:
            action = agent.random_action()
        else:
            action = agent.act(observation)
        learning = steps + 1 >= sac.learning_starts and (steps + 1) % sac.train_freq == 0
        if overlapped:
            env.step_async(action)
            if learning and agent.buffer.size:
                losses = _updates(agent, sac)
            next_observation, reward, terminated, truncated, info = env.step_wait()
        else:
            next_observation, reward, terminated, truncated, info = env.step(action)
        agent.buffer.add(observation, action, float(reward), next_observation, terminated)
        if learning and not overlapped:
            losses = _updates(agent, sac)
        observation = next_observation
        steps += 1
        total_reward += float(reward)
        if "environment_info" in info:
            errors.append(info["environment_info"]["tracking_error"])
        if "ensemble_variance" in info:
            variances.append(info["ensemble_variance"])
        done = terminated or truncated
    row = {
        "episode": episode,
        "env_steps": steps,
        "episode_reward": round(total_reward, 6),
        "mean_tracking_error": round(float(np.mean(errors)), 6),
        "model_evaluations": info.get("model_evaluations", 0),
        # Fig. 2: the members' spread over the episode's predictions (PMDC methods only).
        "ensemble_variance": f"{np.mean(variances):.6g}" if variances else "",
    }
    return row, losses


def _updates(agent: SAC, sac: SACConfig) -> dict[str, float]:
    """``gradient_steps`` updates; the last one's losses."""
    losses: dict[str, float] = {}
    for _ in range(sac.gradient_steps):
        losses = agent.update()
    return losses
