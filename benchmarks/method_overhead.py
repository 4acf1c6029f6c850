"""Wall time of PMDC against SAC, and of PMDC-ABSP against PMDC, at the paper's three presets.

The paper's Table I: PMDC/SAC 1.04-1.08 and ABSP/SBSP 1.38-2.22 over 80k-step runs. Each method
here trains for ``--steps`` agent steps on ``pmdc/LocalRemotePush-v0`` with the paper's SAC
settings but an earlier learning start (default 1,000, so that the steps measured are learning
steps, which make up 75% of an 80k-step run), including PMDC's own model training. Methods run
one after another within each round, ``--rounds`` rounds per preset, in one process, one
thread; the ratios are of the median times. With ``--parallel-env`` every method steps its
environment (and PMDC its predictor and ensemble training) in a second process while SAC
updates (two cores per run). Prints each preset's steps/s and ratios, last the largest PMDC/SAC
ratio.

    python benchmarks/method_overhead.py [--steps 3000] [--learning-starts 1000] [--rounds 3]
                                         [--model-train-every 1] [--parallel-env]
                                         [--delays paper-90-130,paper-170-210,paper-250-290]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import torch

import pmdc
from pmdc.delays import PRESETS
from pmdc.experiments.parallel import EnvProcess
from pmdc.experiments.train import run_episode
from pmdc.learning.sac import SAC, SAC_PRESETS


def seconds(method: str, delay: str, args: argparse.Namespace) -> float:
    pmdc_kwargs = {"train_every": args.model_train_every} if method.startswith("pmdc") else None
    build = EnvProcess if args.parallel_env else pmdc.make_env
    env = build(args.env, delay=delay, method=method, seed=0, pmdc_kwargs=pmdc_kwargs)
    config = dataclasses.replace(SAC_PRESETS["paper"], learning_starts=args.learning_starts)
    agent = SAC(env.observation_space.shape[0], env.action_space.shape[0], config, seed=0)
    start, steps, episode = time.perf_counter(), 0, 0
    while steps < args.steps:
        row, _ = run_episode(env, agent, config, episode, 0, steps)
        steps, episode = row["env_steps"], episode + 1
    env.close()
    return (time.perf_counter() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pmdc/LocalRemotePush-v0", choices=pmdc.ENV_IDS)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--learning-starts", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=3)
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
    delays = [name for name in PRESETS if name != "none"]
    parser.add_argument("--delays", default=",".join(delays), help="(default: %(default)s)")
    args = parser.parse_args()
    chosen = [name for name in args.delays.split(",") if name]
    if not chosen or set(chosen) - set(delays):
        parser.error(f"--delays must be names from {delays}, got {args.delays!r}")
    torch.set_num_threads(1)
    torch.set_flush_denormal(True)

    worst = 0.0
    for delay in chosen:
        times: dict[str, list[float]] = {"sac": [], "pmdc": [], "pmdc-absp": []}
        for _ in range(args.rounds):
            for method, values in times.items():
                values.append(seconds(method, delay, args))
        per_step = {method: statistics.median(values) for method, values in times.items()}
        pmdc_sac = per_step["pmdc"] / per_step["sac"]
        absp_sbsp = per_step["pmdc-absp"] / per_step["pmdc"]
        worst = max(worst, pmdc_sac)
        rates = ", ".join(f"{m} {1 / s:.1f} steps/s" for m, s in per_step.items())
        print(f"{delay}: {rates}; PMDC/SAC {pmdc_sac:.3f}, ABSP/SBSP {absp_sbsp:.3f}", flush=True)
    print(f"largest PMDC/SAC wall-time ratio: {worst:.3f} (paper: 1.04-1.08)")


if __name__ == "__main__":
    main()
