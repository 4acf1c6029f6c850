"""Training throughput of a grid's jobs: a cell's seeds in one process against one per process.

Both sides run the same grid in one run of this script, one after the other, through
``pmdc.experiments.sweep.run_sweep`` with ``--workers`` processes at a time (default 2, this
machine's cores): first as ``pmdc reproduce`` ran before seeds were batched (one seed per
process, ``seeds_per_process=1``), then as it runs now (each cell's seeds trained together,
``pmdc.experiments.lockstep``). The grid is the paper grid's ``--delay`` column (default
``paper-250-290``) for ``--methods`` (default the four of issue 17), ``--seeds`` seeds, with
``--steps`` steps a run and SAC learning from a quarter of them (the paper's 20k of 80k); the
ensemble from ``--steps / 80`` transitions (its 1k of 80k). Prints each side's seed-steps per
second (whole, and by phase: :func:`side`) and the peak memory of its processes, and last the
throughput ratio of an 80k-step run's mix of phases, the median over ``--rounds`` rounds.
``--bf16`` runs both sides in bfloat16; ``--bf16-together`` only the seeds-together side, which
measures issue 17's whole change (batched seeds and bf16) against the fp32 grid as it runs.

    python benchmarks/grid_throughput.py [--steps 800] [--seeds 5] [--workers 2] [--rounds 3]
                                         [--delay paper-250-290]
                                         [--methods sac,asac,pmdc,pmdc-absp]
                                         [--bf16 | --bf16-together]
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import tempfile
import time
from pathlib import Path

from pmdc.experiments.grids import Grid, load_grid
from pmdc.experiments.sweep import run_sweep


def grid(args: argparse.Namespace, bf16: bool) -> Grid:
    settings = [
        f"sac.learning_starts={args.steps // 4}",
        f"pmdc.dynamics.learning_starts={max(args.steps // 80, 1)}",
        f"sac.bf16={str(bf16).lower()}",
    ]
    fields = {
        **load_grid("paper").as_dict(),
        "name": "grid-throughput",
        "methods": args.methods,
        "delays": [args.delay],
        "steps": args.steps,
        "seeds": args.seeds,
        "checkpoint_every": args.steps,
        "eval_episodes": 1,
        "delay_free_reference": False,
        "pd_kp_grid": [],
        "overrides": {method: settings for method in args.methods},
    }
    return Grid.from_dict(fields, "the benchmark's grid")


def side(args: argparse.Namespace, seeds_per_process: int | None, bf16: bool) -> dict[str, float]:
    """The grid run one way: its throughputs (seed-steps/s) and largest peak memory (MiB).

    ``whole``: every run's steps over the sweep's wall time, process start-up, environment
    building and evaluation included (which short runs exaggerate). ``warm-up`` and
    ``learning``: each process's steps in that phase over the phase's time by its own clock
    (``metrics.csv``), summed over ``--workers`` processes running at once; ``paper mix``: the
    two phases in an 80k-step run's proportions (20k warm-up steps, 60k learning).
    """
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        outcomes = run_sweep(
            grid(args, bf16), folder, workers=args.workers, seeds_per_process=seeds_per_process
        )
        wall = time.perf_counter() - start
        failed = [outcome for outcome in outcomes if outcome.status != "done"]
        if failed:
            raise SystemExit(f"{failed[0].name} failed: {failed[0].error}")
        runs = sorted(path.parent for path in Path(folder).glob("*/*/*/summary.json"))
        summaries = [json.loads((run / "summary.json").read_text()) for run in runs]
        processes: dict[Path, list[list[dict[str, str]]]] = {}
        for run, summary in zip(runs, summaries, strict=True):
            key = run.parent if summary["seeds_together"] > 1 else run
            with (run / "metrics.csv").open() as file:
                processes.setdefault(key, []).append(list(csv.DictReader(file)))
    rates = {"whole": sum(summary["steps"] for summary in summaries) / wall}
    phases = [phase_rates(seeds, args.steps // 4) for seeds in processes.values()]
    warm, learning = zip(*phases, strict=True)
    rates["warm-up"] = args.workers * statistics.mean(warm)
    rates["learning"] = args.workers * statistics.mean(learning)
    rates["paper mix"] = 80_000 / (20_000 / rates["warm-up"] + 60_000 / rates["learning"])
    rates["peak memory"] = max(summary["peak_memory_mib"] for summary in summaries)
    return rates


def phase_rates(seeds: list[list[dict[str, str]]], learning_starts: int) -> tuple[float, float]:
    """One process's seed-steps per second before and after ``learning_starts``."""
    boundary = max(
        float(row["wall_time"])
        for rows in seeds
        for row in rows
        if int(row["env_steps"]) <= learning_starts
    )
    end = max(float(rows[-1]["wall_time"]) for rows in seeds)
    warm_steps = sum(
        max(int(row["env_steps"]) for row in rows if float(row["wall_time"]) <= boundary)
        for rows in seeds
    )
    total = sum(int(rows[-1]["env_steps"]) for rows in seeds)
    return warm_steps / boundary, (total - warm_steps) / (end - boundary)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=800)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--delay", default="paper-250-290")
    parser.add_argument("--methods", default="sac,asac,pmdc,pmdc-absp")
    precision = parser.add_mutually_exclusive_group()
    precision.add_argument("--bf16", action="store_true", help="both sides in bfloat16")
    precision.add_argument(
        "--bf16-together", action="store_true", help="the seeds-together side alone in bfloat16"
    )
    parser.add_argument("--rounds", type=int, default=3, help="each side once a round")
    args = parser.parse_args()
    args.methods = [method for method in args.methods.split(",") if method]
    jobs = len(args.methods) * args.seeds
    print(f"{jobs} runs of {args.steps} steps, {args.workers} workers", flush=True)
    ratios: dict[str, list[float]] = {"whole": [], "warm-up": [], "learning": [], "paper mix": []}
    for round_ in range(args.rounds):  # the sides alternate: the machine's load drifts
        before = side(args, seeds_per_process=1, bf16=args.bf16)
        after = side(args, seeds_per_process=None, bf16=args.bf16 or args.bf16_together)
        for name, rates in (("one seed per process", before), ("seeds together", after)):
            figures = ", ".join(f"{key} {rates[key]:.1f}" for key in ratios)
            print(
                f"round {round_} {name}: seed-steps/s {figures}; peak memory "
                f"{rates['peak memory']:.0f} MiB",
                flush=True,
            )
        for key, values in ratios.items():
            values.append(after[key] / before[key])
    print(", ".join(f"{key} {statistics.median(values):.2f}x" for key, values in ratios.items()))
    ratio = statistics.median(ratios["paper mix"])
    together = "seeds together in bf16" if args.bf16_together else "seeds together"
    print(
        f"grid throughput (80k-step mix), {together} / one seed per process, median of "
        f"{args.rounds} rounds: {ratio:.2f}x"
    )


if __name__ == "__main__":
    main()
