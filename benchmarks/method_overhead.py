"""Wall time of PMDC against SAC, and of PMDC-ABSP against PMDC, at the paper's three presets.

The paper's Table I: PMDC/SAC 1.04-1.08 and ABSP/SBSP 1.38-2.22 over 80k-step runs. Each method
here trains ``--seeds`` seeds together (``pmdc.experiments.train.train_seeds``, the path
``pmdc reproduce`` takes: one batched update for all seeds' learners, and for PMDC one for all
their ensembles) for ``--steps`` agent steps on ``pmdc/LocalRemotePush-v0`` with the paper's SAC
settings but an earlier learning start (default 1,000, so that the steps measured are learning
steps, which make up 75% of an 80k-step run), including PMDC's own model training, which starts
after ``--model-learning-starts`` transitions (default 100; the paper's 1,000 of 80,000 steps).
``--seeds 1`` is a one-seed run. Methods run one after another within each round, ``--rounds``
rounds per preset, in one process, one thread; the ratios are of the median training-loop times
(evaluation excluded). With ``--parallel-env`` every seed steps its environment (and PMDC its
predictor and ensemble training) in a process of its own while SAC updates. Prints each
preset's seed-steps/s and ratios, last the largest PMDC/SAC ratio.

    python benchmarks/method_overhead.py [--steps 3000] [--learning-starts 1000] [--rounds 3]
                                         [--seeds 5] [--methods sac,pmdc,pmdc-absp]
                                         [--model-train-every 1] [--parallel-env]
                                         [--delays paper-90-130,paper-170-210,paper-250-290]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import tempfile
from pathlib import Path

import pmdc
from pmdc.experiments.sweep import PAPER_DELAYS
from pmdc.experiments.train import RunConfig, train_seeds


def seconds(method: str, delay: str, args: argparse.Namespace) -> float:
    """Seconds per seed-step of ``--seeds`` seeds of ``method`` trained together."""
    settings = [
        f"sac.learning_starts={args.learning_starts}",
        f"pmdc.dynamics.learning_starts={args.model_learning_starts}",
        f"pmdc.train_every={args.model_train_every}",
    ]
    base = RunConfig(
        method=method,
        delay=delay,
        steps=args.steps,
        env_id=args.env,
        checkpoint_every=10 * args.steps,
        eval_episodes=1,
        parallel_env=args.parallel_env,
    ).overridden(settings)
    configs = [dataclasses.replace(base, seed=seed) for seed in range(args.seeds)]
    with tempfile.TemporaryDirectory() as folder:
        outs = [Path(folder) / f"seed-{seed}" for seed in range(args.seeds)]
        summaries = train_seeds(configs, outs, progress=False)
    wall = max(summary["wall_time"] for summary in summaries)
    return wall / sum(summary["steps"] for summary in summaries)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pmdc/LocalRemotePush-v0", choices=pmdc.ENV_IDS)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--learning-starts", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seeds", type=int, default=5, help="seeds trained together")
    parser.add_argument("--methods", default="sac,pmdc,pmdc-absp", help="sac and pmdc, at least")
    parser.add_argument("--model-learning-starts", type=int, default=100)
    parser.add_argument(
        "--model-train-every",
        type=int,
        default=1,
        help="agent steps between the ensemble's gradient steps (the wrapper's train_every)",
    )
    parser.add_argument(
        "--parallel-env",
        action="store_true",
        help="step each environment in a second process while SAC updates",
    )
    delays = list(PAPER_DELAYS)
    parser.add_argument("--delays", default=",".join(delays), help="(default: %(default)s)")
    args = parser.parse_args()
    chosen = [name for name in args.delays.split(",") if name]
    methods = [name for name in args.methods.split(",") if name]
    if not {"sac", "pmdc"} <= set(methods) or set(methods) - {"sac", "pmdc", "pmdc-absp"}:
        parser.error(
            f"--methods must hold sac and pmdc, and may add pmdc-absp; got {args.methods!r}"
        )
    if not chosen or set(chosen) - set(delays):
        parser.error(f"--delays must be names from {delays}, got {args.delays!r}")
    worst = 0.0
    for delay in chosen:
        times: dict[str, list[float]] = {method: [] for method in methods}
        for _ in range(args.rounds):
            for method, values in times.items():
                values.append(seconds(method, delay, args))
        per_step = {method: statistics.median(values) for method, values in times.items()}
        pmdc_sac = per_step["pmdc"] / per_step["sac"]
        absp_sbsp = per_step.get("pmdc-absp", float("nan")) / per_step["pmdc"]
        worst = max(worst, pmdc_sac)
        rates = ", ".join(f"{m} {1 / s:.1f} seed-steps/s" for m, s in per_step.items())
        print(f"{delay}: {rates}; PMDC/SAC {pmdc_sac:.3f}, ABSP/SBSP {absp_sbsp:.3f}", flush=True)
    print(f"largest PMDC/SAC wall-time ratio: {worst:.3f} (paper: 1.04-1.08)")


if __name__ == "__main__":
    main()
