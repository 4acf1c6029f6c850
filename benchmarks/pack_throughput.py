"""Seeds trained together against one per process, on copies of a running grid's own runs.

``grid_throughput.py`` times short fresh runs; this times a real cell where it stands: it copies
the run directories of ``--seeds`` of ``--cell`` (a sweep's ``METHOD/DELAY`` folder whose runs
have a checkpoint) into a temporary folder and trains the copies on from their checkpoints, in
``--workers`` processes at once, two ways one after the other: one seed per process (the first
``--workers`` seeds), then all the seeds split into ``--workers`` packs trained together
(:func:`pmdc.experiments.train.train_seeds`, as ``pmdc reproduce`` packs a cell). Each process
counts the steps its seeds take from ``--warm`` seconds after it starts (loading and the first
episode done) to ``--seconds`` later; the copies are deleted. Prints each side's seed-steps per
second and last the ratio. Stop the grid first: it would share the cores.

    python benchmarks/pack_throughput.py --cell runs/teleop/pmdc/teleop-170-210 --seeds 1,2,3,4
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import shutil
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from pmdc.experiments.rundir import CHECKPOINT, CONFIG, METRICS


def _last_steps(paths: list[Path]) -> list[int]:
    steps = []
    for path in paths:
        rows = [line for line in (path / METRICS).read_text().split("\n")[1:] if line]
        steps.append(int(rows[-1].split(",")[1]))
    return steps


def _train_copies(paths: list[Path], warm: float, seconds: float, results: Any) -> None:
    """Train ``paths`` on; put their seed-steps/s over the window on ``results``, then exit."""
    from pmdc.experiments.runs import config_from_dict
    from pmdc.experiments.train import train_seeds

    def measure() -> None:
        time.sleep(warm)
        before, start = _last_steps(paths), time.perf_counter()
        time.sleep(seconds)
        after, end = _last_steps(paths), time.perf_counter()
        results.put((sum(after) - sum(before)) / (end - start))
        results.close()
        results.join_thread()  # sent before the process ends
        os._exit(0)  # the copies are thrown away: no need to stop cleanly

    threading.Thread(target=measure, daemon=True).start()
    configs = [config_from_dict(json.loads((path / CONFIG).read_text())) for path in paths]
    train_seeds(configs, paths, resume=True, progress=False)


def side(cell: Path, packs: list[list[int]], warm: float, seconds: float) -> float:
    """Seed-steps per second of ``packs`` (seed lists), each in its own process at once."""
    context = multiprocessing.get_context("spawn")
    results = context.Queue()
    with tempfile.TemporaryDirectory() as folder:
        processes = []
        for number, seeds in enumerate(packs):
            paths = []
            for seed in seeds:
                copy = Path(folder) / str(number) / f"seed-{seed}"
                ignore = shutil.ignore_patterns(".lock", "tensorboard")
                shutil.copytree(cell / f"seed-{seed}", copy, ignore=ignore)
                paths.append(copy)
            process = context.Process(target=_train_copies, args=(paths, warm, seconds, results))
            process.start()
            processes.append(process)
        rates = [results.get() for _ in processes]
        for process in processes:
            process.join()
    return float(sum(rates))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", type=Path, required=True, help="a sweep's METHOD/DELAY folder")
    parser.add_argument("--seeds", required=True, help="the cell's seeds to copy, e.g. 1,2,3,4")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--warm", type=float, default=45.0, help="seconds before counting")
    parser.add_argument("--seconds", type=float, default=120.0, help="seconds counted")
    args = parser.parse_args()
    seeds = [int(seed) for seed in args.seeds.split(",")]
    if args.workers < 1 or len(seeds) < args.workers:
        parser.error(f"--workers must be 1 to the seeds' count {len(seeds)}, got {args.workers}")
    lacking = [s for s in seeds if not (args.cell / f"seed-{s}" / CHECKPOINT).is_file()]
    if lacking:
        parser.error(f"--seeds {lacking} of {str(args.cell)!r} have no checkpoint to train from")
    alone = side(args.cell, [[seed] for seed in seeds[: args.workers]], args.warm, args.seconds)
    print(f"one seed per process, {args.workers} processes: {alone:.1f} seed-steps/s", flush=True)
    packs = [seeds[k :: args.workers] for k in range(args.workers)]
    together = side(args.cell, packs, args.warm, args.seconds)
    print(f"seeds together, packs {packs}: {together:.1f} seed-steps/s", flush=True)
    print(f"seeds together / one seed per process: {together / alone:.2f}x")


if __name__ == "__main__":
    main()
