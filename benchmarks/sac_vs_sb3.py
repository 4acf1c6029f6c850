"""Our SAC against Stable-Baselines3's, side by side: steps per second and final reward.

Both learners train on the same environment (``pmdc.make_env``: the local-remote system behind
the delay channel, SAC's view) with the same hyper-parameters (SB3's defaults, the given buffer,
learning start and batch) for the same steps, one intra-op thread each, seed by seed, in one
process: ours in fp32, ours with bf16 matrix products, each of them also with the environment
stepped in a second process while the update runs (``-parallel``: two cores), and SB3 (one
core). ``--learners`` picks a subset. Each library runs as it ships:
ours flushes denormal floats (as ``pmdc train`` does), SB3 does not (``--sb3-flush-denormal``
gives it that too). Each is then evaluated deterministically on the same held-out episodes, by
the reward per step measured at the environment (-tracking error, m). Prints every run, and last
the median steps/s of each of ours against SB3's, and last the one-core fp32 learner's ratio.

    python benchmarks/sac_vs_sb3.py [--steps 6000] [--learning-starts 1000] [--seeds 3]
                                    [--delay none] [--sb3-flush-denormal]
                                    [--learners ours,ours-bf16,ours-parallel,ours-bf16-parallel,sb3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import numpy as np
import torch

import pmdc
from pmdc.experiments.evaluation import evaluate
from pmdc.experiments.runs import load_run
from pmdc.experiments.train import RunConfig, train


def train_ours(
    args: argparse.Namespace, seed: int, bf16: bool, parallel: bool
) -> tuple[float, float]:
    """``pmdc train``'s loop (one seed) with the given settings; steps/s and final reward."""
    config = RunConfig(
        method="sac",
        delay=args.delay,
        steps=args.steps,
        seed=seed,
        env_id=args.env,
        checkpoint_every=10 * args.steps,
        eval_episodes=1,
        parallel_env=parallel,
    ).overridden(
        [
            f"sac.buffer_size={args.buffer}",
            f"sac.learning_starts={args.learning_starts}",
            f"sac.batch_size={args.batch}",
            f"sac.bf16={bf16}",
        ]
    )
    with tempfile.TemporaryDirectory() as folder:
        summary = train(config, folder, progress=False)
        run = load_run(folder)
    env = pmdc.make_env(args.env, delay=args.delay, method="sac", seed=seed)
    reward = evaluate(env, run.policy, args.eval_episodes, seed=1234).summary()["eval_reward_mean"]
    env.close()
    return summary["steps"] / summary["wall_time"], reward


def train_sb3(args: argparse.Namespace, seed: int) -> tuple[float, float]:
    from stable_baselines3 import SAC as SB3SAC

    torch.set_flush_denormal(args.sb3_flush_denormal)
    env = pmdc.make_env(args.env, delay=args.delay, method="sac", seed=seed)
    model = SB3SAC(
        "MlpPolicy",
        env,
        buffer_size=args.buffer,
        learning_starts=args.learning_starts,
        batch_size=args.batch,
        policy_kwargs={"net_arch": [256, 256]},
        seed=seed,
        device="cpu",
    )
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    rate = args.steps / (time.perf_counter() - start)

    def policy(observation: np.ndarray) -> np.ndarray:
        return np.asarray(model.predict(observation, deterministic=True)[0])

    reward = evaluate(env, policy, args.eval_episodes, seed=1234).summary()["eval_reward_mean"]
    return rate, reward


#: Our learners: (bf16, parallel environment) for each.
LEARNERS = {
    "ours": (False, False),
    "ours-bf16": (True, False),
    "ours-parallel": (False, True),
    "ours-bf16-parallel": (True, True),
    "sb3": (False, False),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pmdc/LocalRemotePush-v0", choices=pmdc.ENV_IDS)
    parser.add_argument("--delay", default="none")
    parser.add_argument("--steps", type=int, default=6000)
    parser.add_argument("--learning-starts", type=int, default=1000)
    parser.add_argument("--buffer", type=int, default=20_000)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument(
        "--sb3-flush-denormal",
        action="store_true",
        help="flush denormal floats for SB3 too (it does not by default)",
    )
    parser.add_argument(
        "--learners",
        default=",".join(LEARNERS),
        help="comma-separated subset of %(default)s; sb3 is always run",
    )
    args = parser.parse_args()
    chosen = [name for name in args.learners.split(",") if name]
    unknown = sorted(set(chosen) - set(LEARNERS))
    if unknown:
        parser.error(f"--learners: unknown {unknown}, choose from {list(LEARNERS)}")
    torch.set_num_threads(1)

    learners = {
        name: (lambda seed, settings=LEARNERS[name]: train_ours(args, seed, *settings))
        for name in chosen
        if name != "sb3"
    }
    learners["sb3"] = lambda seed: train_sb3(args, seed)
    rates: dict[str, list[float]] = {name: [] for name in learners}
    for seed in range(args.seeds):
        for name, run in learners.items():
            rate, reward = run(seed)
            rates[name].append(rate)
            print(
                f"seed {seed} {name:9s}: {rate:6.1f} steps/s, final reward {reward:.4f} per step",
                flush=True,
            )
    median = {name: statistics.median(values) for name, values in rates.items()}
    for name in learners:
        if name not in ("ours", "sb3"):
            print(f"{name} / SB3: {median[name] / median['sb3']:.2f}x")
    if "ours" in median:
        print(
            f"median steps/s: ours {median['ours']:.1f}, SB3 {median['sb3']:.1f}, "
            f"ratio {median['ours'] / median['sb3']:.2f}x"
        )


if __name__ == "__main__":
    main()
