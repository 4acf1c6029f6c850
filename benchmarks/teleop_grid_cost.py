"""What the teleop grid costs: measured seconds per seed-step of each method, and the plan.

Each learned method of the shipped ``teleop`` grid (``src/pmdc/experiments/grids/teleop.toml``),
with the grid's own settings and overrides, trains 5 seeds together (as ``pmdc reproduce`` packs
a cell) for ``--steps`` steps at one preset, SAC and the PMDC ensembles learning from
``--learning-starts`` (about two episodes, so that the ensembles' data hold landed packets);
the wall time per seed-step of the learning phase (a run to ``--steps`` less one to
``--learning-starts``) is measured in one process, so run it with the other core idle. The plan
printed last is every learned run of the grid at those costs: seed-steps, core-hours, and hours
on this machine's two cores, one pack per core. It is an upper bound: it prices every step as a
learning step, where each run's first 20,000 steps act at random and train nothing. The
classical rows are left out: each tunes 48 gain pairs on 5 episodes, 3.5-5.5 min of one core,
about 6 core-hours for the grid's 80 (measured in the grid's own run).

    python benchmarks/teleop_grid_cost.py [--steps 700] [--learning-starts 200]
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import torch

from pmdc.experiments.grids import GRIDS
from pmdc.experiments.train import RunConfig, train_seeds

SEEDS = 5


def seconds_per_seed_step(config: RunConfig, steps: int, learning_starts: int) -> float:
    """Wall seconds per seed-step of ``SEEDS`` seeds trained together, learning phase only."""
    sac = dataclasses.replace(config.sac, learning_starts=learning_starts)
    # The ensembles train from the same step as SAC. Not earlier: before the first packets land
    # the setpoint never changes, and an ensemble trained on that alone extrapolates wildly.
    dynamics = dataclasses.replace(config.pmdc.dynamics, learning_starts=learning_starts)
    pmdc = dataclasses.replace(config.pmdc, dynamics=dynamics)
    base = dataclasses.replace(config, sac=sac, pmdc=pmdc, checkpoint_every=10**6, eval_episodes=1)
    times = []
    for length in (learning_starts, steps):  # the difference is the learning phase
        configs = [dataclasses.replace(base, seed=seed, steps=length) for seed in range(SEEDS)]
        with tempfile.TemporaryDirectory() as folder:
            outs = [Path(folder) / f"seed-{seed}" for seed in range(SEEDS)]
            start = time.perf_counter()
            summaries = train_seeds(configs, outs, progress=False)
            times.append((time.perf_counter() - start, summaries[0]["steps"]))
    (short, short_steps), (long, long_steps) = times
    return (long - short) / ((long_steps - short_steps) * SEEDS)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=700)
    parser.add_argument("--learning-starts", type=int, default=200)
    parser.add_argument("--delay", default="teleop-170-210")
    args = parser.parse_args()
    torch.set_num_threads(1)
    grid = GRIDS["teleop"]
    jobs = [job for job in grid.jobs(1) if isinstance(job.config, RunConfig)]
    costs = {}
    for job in jobs:
        method, delay = job.name.split("/")[:2]
        if delay == args.delay:
            assert isinstance(job.config, RunConfig)
            costs[method] = seconds_per_seed_step(job.config, args.steps, args.learning_starts)
            print(f"{method}: {1000 * costs[method]:.1f} ms per seed-step", flush=True)
    runs_per_method = len(grid.delays) * grid.seeds
    seed_steps = {method: runs_per_method * grid.steps for method in costs}
    core_seconds = sum(seed_steps[m] * costs[m] for m in costs)
    print(
        f"teleop grid plan: {sum(seed_steps.values()) / 1e6:.1f}M seed-steps "
        f"({len(costs)} methods x {runs_per_method} runs x {grid.steps} steps), "
        f"{core_seconds / 3600:.0f} core-hours, {core_seconds / 3600 / 2:.0f} h on 2 cores"
    )


if __name__ == "__main__":
    main()
