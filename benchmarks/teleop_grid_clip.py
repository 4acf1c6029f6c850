"""A teleop sweep's clip: its best learned policy beside its best classical controller.

At ``--delay``, the learned cell with the lowest interquartile tracking error and the classical
row with the lowest (the report's "best learned" and "best classical",
:mod:`pmdc.experiments.report.teleop`). Of the learned cell, the seed whose run tracked best;
of the classical row, the run of the same seed (its gains tuned on that seed's tuning
episodes), so that both play that seed's first held-out evaluation episode. Renders the episode
with each (learned above, classical below; in each the local arm left and the remote right, a
yellow sphere at the remote's setpoint), writes an MP4 and a GIF at half size beside it, and
prints each one's tracking error on the episode, the classical controller's last.

    python benchmarks/teleop_grid_clip.py --sweep runs/teleop --delay teleop-90-130 \\
        --out results/teleop-clips/clip-90-130.mp4
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

import pmdc
from pmdc.experiments import forecasting, predictive
from pmdc.experiments.baseline import FixedGainRunConfig
from pmdc.experiments.evaluation import evaluation_seed
from pmdc.experiments.forecasting import ForecastPDRunConfig
from pmdc.experiments.predictive import PredictivePDRunConfig
from pmdc.experiments.report import collect
from pmdc.experiments.report.collect import Cells
from pmdc.experiments.report.tables import method_label
from pmdc.experiments.report.teleop import best_classical, best_learned, tracking_by_seed
from pmdc.experiments.rundir import SUMMARY, read_json
from pmdc.experiments.runs import load_run
from pmdc.experiments.video import check_video_path, episode_frames, labelled, write_stacked

#: Each arm's rendered size on FetchPush (the point mass renders its own).
SIZE = {"width": 240, "height": 240}


def render(env: Any, policy: Any, seed: int, label: str) -> tuple[list[np.ndarray], float]:
    """The labelled frames of the episode of reset seed ``seed``, and its tracking error (mm)."""
    try:
        frames, steps = episode_frames(env, policy, seed)
    finally:
        env.close()
    error = 1000 * float(np.mean([s["tracking_error"] for s in steps if not s["settling"]]))
    return labelled(frames, f"{label}: {error:.0f} mm"), error


def classical_policy(
    config: Any, run: Path, summary: dict[str, Any], extra: dict[str, Any]
) -> tuple[Any, Any]:
    """A classical row's rendering environment and its tuned policy."""
    if isinstance(config, PredictivePDRunConfig):
        return predictive.replay(config, run, render_mode="rgb_array", **extra)
    if isinstance(config, ForecastPDRunConfig):
        return forecasting.replay(config, run, render_mode="rgb_array", **extra)
    assert isinstance(config, FixedGainRunConfig)
    env = pmdc.make_env(
        config.env_id, delay=config.delay, render_mode="rgb_array", **extra, **config.env.kwargs()
    )
    action = env.unwrapped.gain_bounds.action_from_gains(summary["kp"], summary["kd"])
    return env, lambda _: action


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", type=Path, required=True, help="a teleop sweep directory")
    parser.add_argument("--delay", required=True, help="one of the sweep's delays")
    parser.add_argument("--out", type=Path, required=True, help="the clip, an .mp4 file")
    args = parser.parse_args()
    check_video_path(args.out, "--out")
    grid, seeds, runs = collect(args.sweep)
    if args.delay not in grid.delays:
        parser.error(f"--delay must be one of {list(grid.delays)}, got {args.delay!r}")
    cells = Cells(runs, seeds)
    method, classical = (
        best_learned(grid, cells, args.delay),
        best_classical(grid, cells, args.delay),
    )
    if method is None or classical is None:
        parser.error(f"no finished learned and classical runs at {args.delay} in {args.sweep}")
    classical_errors = tracking_by_seed(cells.get(classical, args.delay))
    learned_errors = tracking_by_seed(cells.get(method, args.delay))
    seed = min(set(learned_errors) & set(classical_errors), key=learned_errors.__getitem__)
    episode = evaluation_seed(seed, 0)
    extra = SIZE if grid.env_id == "pmdc/LocalRemotePush-v0" else {}

    run = load_run(args.sweep / method / args.delay / f"seed-{seed}")
    env = run.make_env(render_mode="rgb_array", **extra)
    learned, learned_error = render(env, run.policy, episode, method_label(grid, method))

    name = f"{classical}/{args.delay}/seed-{seed}"
    config = next(job.config for job in grid.jobs(seeds) if job.name == name)
    summary = read_json(args.sweep / name / SUMMARY)
    label = f"{method_label(grid, classical)} (Kp {summary['kp']:g}, Kd {summary['kd']:g})"
    if isinstance(config, PredictivePDRunConfig):
        label = label[:-1] + f", lead {summary['lead_steps']:g})"
    if isinstance(config, ForecastPDRunConfig):
        label = label[:-1] + f", horizon {summary['horizon']})"
    try:
        env, policy = classical_policy(config, args.sweep / name, summary, extra)
    except ValueError as error:  # a copy published before the rows kept their networks
        parser.error(f"{error}; make the clip from the sweep's own directory")
    reference, reference_error = render(env, policy, episode, label)

    write_stacked([learned, reference], args.out, fps=env.metadata["render_fps"])
    print(f"episode: seed {seed}'s first held-out one (reset seed {episode}); clip {args.out}")
    print(f"{method} (best learned at {args.delay}): {learned_error:.1f} mm")
    print(f"{classical} (best classical at {args.delay}): {reference_error:.1f} mm")


if __name__ == "__main__":
    main()
