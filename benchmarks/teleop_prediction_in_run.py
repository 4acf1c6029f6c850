"""How well a trained teleop PMDC run predicts the operator, along its own evaluation episodes.

Loads a finished ``pmdc`` or ``pmdc-absp`` run of the teleoperation layout (its final policy and
its ensemble, frozen: ``pmdc.load_run``) and replays the run's own held-out evaluation episodes
with its deterministic policy. At each agent step ``k`` the agent's state holds the prediction
of the system when the command it now sends lands, ``s_{k + alpha}``, and the operator's
position now, ``x_L(k)``, which the packet carries (hold's and the playout buffer's setpoint;
they apply it from the landing step on, so in their evaluations the setpoint lags the state one
step more). Both are compared with where the operator really is at ``k + alpha``, over the
steps whose landing falls within the operator's episode; so is the predicted remote position
with the remote's true one then. Prints the median and mean of each error in millimetres and,
last, the ratio of the predicted operator's mean error to holding's (below 1: it helps).

    python benchmarks/teleop_prediction_in_run.py runs/teleop/pmdc/teleop-90-130/seed-0
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pmdc.correction import PredictiveDelayCorrection
from pmdc.delays import parse_delay
from pmdc.experiments.evaluation import evaluation_seed
from pmdc.experiments.runs import load_run

#: Where the state (the system's observation) holds the remote's and the operator's positions.
REMOTE, OPERATOR = slice(0, 3), slice(6, 9)


def episode_errors(
    env: PredictiveDelayCorrection, policy: object, seed: int
) -> dict[str, list[float]]:
    """Per landing step of one episode, the errors (m) of the predicted and the held operator.

    And of the predicted remote, under ``"remote"``.
    """
    alpha, size = env.alpha, env.state_dim
    observation, _ = env.reset(seed=seed)
    states, operator_now, running = [observation], [observation[size : size + 3]], [True]
    remote_true, settling, done = [np.full(3, np.nan)], [False], False
    while not done:
        observation, _, terminated, truncated, info = env.step(policy(observation))  # type: ignore[operator]
        done = terminated or truncated
        system = info.get("environment_info")
        states.append(observation)
        operator_now.append(observation[size : size + 3])
        running.append(system is not None)
        remote_true.append(system["remote_position"] if system else np.full(3, np.nan))
        settling.append(bool(system["settling"]) if system else True)
    errors: dict[str, list[float]] = {"predicted": [], "held": [], "remote": []}
    for k in range(len(states) - alpha):
        landing = k + alpha
        if not running[landing] or settling[landing]:
            continue
        truth = operator_now[landing]
        errors["predicted"].append(float(np.linalg.norm(states[k][OPERATOR] - truth)))
        errors["held"].append(float(np.linalg.norm(operator_now[k] - truth)))
        errors["remote"].append(float(np.linalg.norm(states[k][REMOTE] - remote_true[landing])))
    return errors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a finished teleop pmdc or pmdc-absp run")
    parser.add_argument("--episodes", type=int, default=None, help="default: the run's own")
    args = parser.parse_args()
    run = load_run(args.run)
    teleop = parse_delay(run.config.delay).layout == "teleop"
    if run.config.method not in ("pmdc", "pmdc-absp") or not teleop:
        parser.error(f"run must be a teleop pmdc or pmdc-absp run, got {run.config.method}")
    episodes = args.episodes or run.config.eval_episodes
    env = run.make_env()
    assert isinstance(env, PredictiveDelayCorrection)
    errors: dict[str, list[float]] = {"predicted": [], "held": [], "remote": []}
    try:
        for episode in range(episodes):
            for name, values in episode_errors(
                env, run.policy, evaluation_seed(run.config.seed, episode)
            ).items():
                errors[name] += values
    finally:
        env.close()
    print(f"{args.run}: alpha {env.alpha}, {episodes} episodes, {len(errors['held'])} landings")
    labels = {
        "predicted": "operator, predicted",
        "held": "operator, held (hold/buffer)",
        "remote": "remote, predicted",
    }
    for name, label in labels.items():
        values = 1000 * np.asarray(errors[name])
        print(f"{label}: median {np.median(values):.1f} mm, mean {values.mean():.1f} mm")
    ratio = np.mean(errors["predicted"]) / np.mean(errors["held"])
    print(f"operator error, predicted / held: {ratio:.2f}")


if __name__ == "__main__":
    main()
