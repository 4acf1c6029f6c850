"""Several seeds of one configuration, trained in lockstep in one process.

Each seed keeps everything of its own, as if it ran alone: its environment and delay channel,
its predictor, its SAC learner's networks, optimiser state, replay buffer and random stream,
its PMDC ensemble, and its run directory (``metrics.csv``, TensorBoard events, checkpoints,
evaluation, summary), written exactly as a one-seed run writes them. What the seeds share is
the arithmetic: each step every seed steps its own environment, then one batched update trains
all their learners (:func:`pmdc.learning.sac.update_batch`) and one more all their PMDC
ensembles (:func:`pmdc.learning.dynamics.train_ensembles`), so the per-operation overhead of
autograd and the optimisers is paid once per step instead of once per seed. A one-seed run is
the same loop with one seed.

A seed that fails (a diverged ensemble, a checkpoint that cannot be written) stops alone: the
others go on, and :class:`SeedFailures` reports it at the end.
"""

from __future__ import annotations

import csv
import resource
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from pmdc.experiments.evaluation import episode_seed, evaluate
from pmdc.experiments.parallel import EnvProcess, on_env
from pmdc.experiments.rundir import (
    CHECKPOINT,
    EVALUATION,
    METRICS,
    SUMMARY,
    atomic_path,
    atomic_write_json,
    atomic_write_text,
    cpu_model,
)
from pmdc.learning.dynamics import EnsembleDivergence, EnsembleDynamics, train_ensembles
from pmdc.learning.sac import SAC, act_batch, update_batch

if TYPE_CHECKING:
    from pmdc.experiments.train import RunConfig

METRIC_COLUMNS = [
    "episode",
    "env_steps",
    "episode_reward",
    "mean_tracking_error",
    "wall_time",
    "model_evaluations",
    "ensemble_variance",
]


class SeedFailures(RuntimeError):
    """Some seeds of a lockstep batch failed; the others finished.

    Attributes:
        failures: each failed seed's error, by seed.
        summaries: each finished seed's summary, by seed.
    """

    def __init__(self, failures: dict[int, BaseException], summaries: dict[int, Any]) -> None:
        self.failures, self.summaries = failures, summaries
        super().__init__(
            "; ".join(f"seed {seed}: {error}" for seed, error in sorted(failures.items()))
        )


class SeedRun:
    """One seed's part of a lockstep batch: its learner, environment and run directory.

    Args:
        config: the seed's configuration.
        out: its run directory (already checked and held).
        checkpoint: the checkpoint it resumes from, or ``None``.
        env: its environment (from :func:`pmdc.make_env`, or an
            :class:`~pmdc.experiments.parallel.EnvProcess`).
    """

    def __init__(
        self, config: RunConfig, out: Path, checkpoint: dict[str, Any] | None, env: Any
    ) -> None:
        self.config, self.out, self.env = config, out, env
        obs_dim, action_dim = env.observation_space.shape[0], env.action_space.shape[0]
        # BPQL's critic reads the true state its view reveals in hindsight.
        critic_dim = getattr(env, "critic_dim", None)
        self.agent = SAC(obs_dim, action_dim, config.sac, seed=config.seed, critic_dim=critic_dim)
        self.steps, self.episode, wall_offset = 0, 0, 0.0
        if checkpoint is not None:
            self.agent.load_state_dict(checkpoint["agent"])
            if checkpoint["dynamics"] is not None:
                on_env(env, _load_dynamics_state, checkpoint["dynamics"])
            self.steps, self.episode = checkpoint["steps"], checkpoint["episode"]
            wall_offset = checkpoint["wall"]
        # This seed's share of its processes' time: a process's time split over the seeds it was
        # stepping (run_lockstep). A checkpoint from before the share was kept has only the wall
        # time, which run_lockstep splits as if it was the pack it resumes into.
        self.core_recorded = checkpoint is None or "core" in checkpoint
        self.core_time = checkpoint["core"] if checkpoint and "core" in checkpoint else wall_offset
        _truncate_metrics(out / METRICS, self.episode)
        self.start = time.perf_counter() - wall_offset
        every = config.checkpoint_every
        self.next_checkpoint = (self.steps // every + 1) * every
        self.summary: dict[str, Any] | None = None
        self.seeds_together = 1  # set by run_lockstep
        self.error: BaseException | None = None
        self.losses: dict[str, float] = {}
        self.observation: np.ndarray | None = None  # None: the next step begins an episode
        self.episode_start = self.steps
        self._ended = False
        self._last_info: dict[str, Any] = {}
        self._errors: list[float] = []
        self._variances: list[float] = []
        self._reward = 0.0
        self._metrics_file = (out / METRICS).open("a", newline="")
        self._metrics = csv.DictWriter(self._metrics_file, fieldnames=METRIC_COLUMNS)
        if self._metrics_file.tell() == 0:
            self._metrics.writeheader()
        self._writer = _EventWriter(out / "tensorboard", purge_step=self.steps)

    @property
    def running(self) -> bool:
        """Neither finished nor failed."""
        return self.summary is None and self.error is None

    def guarded(self, function: Callable[..., Any], *args: Any) -> Any:
        """``function(*args)``; an exception stops this seed alone (recorded, not raised)."""
        try:
            return function(*args)
        except Exception as error:
            if isinstance(error, EnsembleDivergence):
                error = EnsembleDivergence(
                    f"{error} (episode {self.episode}, from step {self.episode_start})"
                )
            self.error = error
            self.close()
            return None

    def begin_episode(self) -> None:
        """Reset the environment with episode ``episode``'s seed."""
        self.episode_start = self.steps
        self.observation, _ = self.env.reset(seed=episode_seed(self.config.seed, self.episode))
        self._reward, self._errors, self._variances = 0.0, [], []  # this episode's

    def record(self, action: np.ndarray, result: tuple[Any, ...]) -> None:
        """Store a step's transition (BPQL: those revealed this step) and account for it."""
        next_observation, reward, terminated, truncated, info = result
        assert self.observation is not None  # begin_episode came first
        if self.agent.critic_dim is None:
            self.agent.buffer.add(
                self.observation, action, float(reward), next_observation, terminated
            )
        else:
            for transition in info["hindsight"]:
                x, a, true_reward, next_x, critic, next_critic = transition
                self.agent.buffer.add(x, a, true_reward, next_x, False, critic, next_critic)
        self.observation = next_observation
        self.steps += 1
        self._reward += float(reward)
        if "environment_info" in info:
            self._errors.append(info["environment_info"]["tracking_error"])
        if "ensemble_variance" in info:
            self._variances.append(info["ensemble_variance"])
        self._ended = terminated or truncated
        self._last_info = info

    def end_episode_if_over(self) -> None:
        """After the step's updates: the ended episode's metrics row and checkpoint.

        A checkpoint is written when one is due, and the final one, with the evaluation, once
        the run has its steps.
        """
        if not self._ended:
            return
        self._ended = False
        info = self._last_info
        row = {
            "episode": self.episode,
            "env_steps": self.steps,
            "episode_reward": round(self._reward, 6),
            "mean_tracking_error": round(float(np.mean(self._errors)), 6),
            "wall_time": round(time.perf_counter() - self.start, 3),
            "model_evaluations": info.get("model_evaluations", 0),
            # Fig. 2: the members' spread over the episode's predictions (PMDC methods only).
            "ensemble_variance": f"{np.mean(self._variances):.6g}" if self._variances else "",
        }
        self._metrics.writerow(row)
        self._metrics_file.flush()
        for name in ("episode_reward", "mean_tracking_error", "model_evaluations"):
            self._writer.add_scalar(f"episode/{name}", row[name], self.steps)
        for name, value in self.losses.items():
            self._writer.add_scalar(f"train/{name}", value, self.steps)
        self.episode += 1
        self.observation = None
        if self.steps >= self.next_checkpoint:
            self.save()
            self.next_checkpoint += self.config.checkpoint_every
        if self.steps >= self.config.steps:
            self.finish()

    def save(self) -> None:
        """Write ``checkpoints/latest.pt`` (to a temporary file, then renamed)."""
        state = {
            "agent": self.agent.state_dict(),
            "dynamics": on_env(self.env, _dynamics_state),
            "steps": self.steps,
            "episode": self.episode,
            "wall": time.perf_counter() - self.start,
            "core": self.core_time,
        }
        path = self.out / CHECKPOINT
        try:
            with atomic_path(path) as temporary:
                torch.save(state, temporary)
        except (OSError, RuntimeError) as error:  # torch reports a failed write as RuntimeError
            raise OSError(
                f"could not write the checkpoint {str(path)!r} ({_first_line(error)}); free "
                "disk space or make the folder writable, then --resume: the run goes on from "
                "its previous checkpoint"
            ) from None

    def finish(self) -> None:
        """The final checkpoint, then the deterministic evaluation and ``summary.json``."""
        self.save()
        wall_time = time.perf_counter() - self.start
        self.close()
        evaluation = evaluate(
            self.env,
            lambda obs: self.agent.act(obs, deterministic=True),
            self.config.eval_episodes,
            self.config.seed,
        )
        evaluation.save(self.out / EVALUATION)
        summary = {
            "steps": self.steps,
            "episodes": self.episode,
            "wall_time": wall_time,
            # The process's, shared with the seeds trained with this one: their number, and its
            # peak resident memory (MiB).
            "seeds_together": self.seeds_together,
            # This seed's share of the wall time of every process it trained in.
            "core_time": self.core_time,
            "cpu": cpu_model(),
            "peak_memory_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        }
        summary.update(evaluation.summary())
        atomic_write_json(self.out / SUMMARY, summary)
        self.summary = summary

    def close(self) -> None:
        """Close the metrics file and the TensorBoard writer (idempotent)."""
        if not self._metrics_file.closed:
            self._metrics_file.close()
            self._writer.close()


def run_lockstep(runs: Sequence[SeedRun], progress: bool | None) -> None:
    """Train every run to its steps, one step of every seed at a time (module docstring).

    Each step follows SB3's SAC for each seed: a uniformly random action before
    ``learning_starts`` steps, then the policy's, and ``gradient_steps`` updates every
    ``train_freq`` steps. With :class:`~pmdc.experiments.parallel.EnvProcess` environments the
    updates run while the environments step, before the transitions are stored.
    """
    sac = runs[0].config.sac
    bar = _Progress(sum(r.config.steps for r in runs), sum(r.steps for r in runs), progress)
    overlapped = isinstance(runs[0].env, EnvProcess)
    deferred = [r for r in runs if getattr(r.env, "defer_training", False)]
    for run in runs:
        run.seeds_together = len(runs)
        if not run.core_recorded:
            run.core_time /= len(runs)
        if run.running and run.steps >= run.config.steps:  # stopped in its final evaluation
            run.guarded(run.finish)
    active = [r for r in runs if r.running]
    clock = time.perf_counter()
    try:
        while active:
            for run in active:
                if run.observation is None:
                    run.guarded(run.begin_episode)
            active = [r for r in active if r.running]
            actions = _actions(active, sac.learning_starts)
            learners = [
                r
                for r in active
                if r.steps + 1 >= sac.learning_starts and (r.steps + 1) % sac.train_freq == 0
            ]
            if overlapped:
                for run in active:
                    run.guarded(run.env.step_async, actions[run])
                _update([r for r in learners if r.running and r.agent.buffer.size], sac)
                results = {r: r.guarded(r.env.step_wait) for r in active if r.running}
            else:
                results = {r: r.guarded(r.env.step, actions[r]) for r in active}
            before = sum(r.steps for r in active)
            for run in active:
                if run.running:
                    run.guarded(run.record, actions[run], results[run])
            if not overlapped:  # (BPQL's buffer fills a delay after its first steps)
                _update([r for r in learners if r.running and r.agent.buffer.size], sac)
            _train_deferred([r for r in deferred if r.running])
            now = time.perf_counter()
            for run in active:  # the step's time, split over the seeds it stepped
                run.core_time += (now - clock) / len(active)
            clock = now
            for run in active:
                if run.running:
                    run.guarded(run.end_episode_if_over)
            bar.update(sum(r.steps for r in active) - before)
            active = [r for r in active if r.running]
    finally:
        bar.close()
        for run in runs:
            run.close()


def _actions(active: Sequence[SeedRun], learning_starts: int) -> dict[SeedRun, np.ndarray]:
    """Each seed's action: random before ``learning_starts``, else its policy's (one batch)."""
    acting = [r for r in active if r.steps >= learning_starts]
    actions = {r: r.agent.random_action() for r in active if r.steps < learning_starts}
    if acting:
        observations = np.stack([np.asarray(r.observation) for r in acting])
        chosen = act_batch([r.agent for r in acting], observations)
        actions.update(zip(acting, chosen, strict=True))
    return actions


def _update(learners: Sequence[SeedRun], sac: Any) -> None:
    """``gradient_steps`` batched updates of these seeds' learners; each keeps its losses."""
    if not learners:
        return
    for _ in range(sac.gradient_steps):
        losses = update_batch([r.agent for r in learners])
    for run, run_losses in zip(learners, losses, strict=True):
        run.losses = run_losses


def _train_deferred(runs: Sequence[SeedRun]) -> None:
    """The PMDC ensembles' gradient steps due this step, every ready ensemble in one batch."""
    due = {run: run.env.take_due_gradient_steps() for run in runs}
    for step in range(max(due.values(), default=0)):
        ready = [r for r in runs if due[r] > step and r.env.model.ready()]
        if ready:
            losses = train_ensembles([r.env.model for r in ready])
            for run, loss in zip(ready, losses, strict=True):
                run.env.last_model_loss = loss


class _Progress:
    """A tqdm bar with steps/s and the ETA; silent off a terminal."""

    def __init__(self, total: int, initial: int, enabled: bool | None) -> None:
        from tqdm import tqdm

        enabled = sys.stderr.isatty() if enabled is None else enabled
        self.bar = tqdm(total=total, initial=initial, unit="step", disable=not enabled)

    def update(self, steps: int) -> None:
        self.bar.update(steps)

    def close(self) -> None:
        self.bar.close()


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
