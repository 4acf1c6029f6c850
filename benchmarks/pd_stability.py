"""Where the remote PD loop becomes unstable, in theory and on both simulated arms.

The ideal loop (the arm reaches its mocap target every step, ``x <- x + 0.05 a``) with
``a = Kp e + Kd (e_t - e_{t-1})`` is stable exactly for ``Kp > 0``, ``Kd < 20`` and
``Kp + 2 Kd < 40`` (Jury's test on ``z^2 - (1 - 0.05 (Kp + Kd)) z - 0.05 Kd``). This script
checks that against the roots numerically, then measures each arm: the local arm makes a 3.6 cm
step and holds still, the remote PD follows with fixed gains, and a gain pair counts as stable
when the error has settled below 3 mm over the last 20 of 100 steps. It prints the largest
stable Kp per Kd, whether the whole default gain box is stable, and last the measured critical
P gain of FetchPush.

    python benchmarks/pd_stability.py [--env pmdc/LocalRemotePointMass-v0]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import pmdc
from pmdc.envs.pd import FETCH_DISPLACEMENT_PER_ACTION, GainBounds

STEP_COMMAND = np.array([0.4, 0.0, 0.6, 0.0])  # up and forward, clear of the block


def ideal_loop_stable(kp: float, kd: float) -> bool:
    c = FETCH_DISPLACEMENT_PER_ACTION
    roots = np.roots([1.0, -(1.0 - c * (kp + kd)), -c * kd])
    return bool(np.max(np.abs(roots)) < 1.0)


def settles(env_id: str, kp: float, kd: float, steps: int = 100) -> bool:
    step_then_hold = np.array([STEP_COMMAND, STEP_COMMAND])
    bounds = GainBounds(kp_max=max(kp, 1.0), kd_max=max(kd, 1.0))  # room for unstable gains
    env = gym.make(env_id, gain_bounds=bounds, episode_steps=steps).unwrapped
    env.operator = pmdc.envs.TrajectoryOperator(step_then_hold[:, : env.local_action_size])
    action = env.gain_bounds.action_from_gains(kp, kd)
    env.reset(seed=0)
    errors = [env.step(action)[4]["tracking_error"] for _ in range(steps)]
    env.close()
    return bool(np.mean(errors[-20:]) < 0.003)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pmdc/LocalRemotePush-v0", choices=pmdc.ENV_IDS)
    args = parser.parse_args()

    for kp, kd in [(39.0, 0.0), (41.0, 0.0), (19.0, 10.0), (21.0, 10.0), (5.0, 19.5), (5, 20.5)]:
        jury = kp > 0 and kd < 20 and kp + 2 * kd < 40
        assert ideal_loop_stable(kp, kd) == jury, (kp, kd)
    print("ideal loop: stable iff Kp > 0, Kd < 20, Kp + 2 Kd < 40 (checked against the roots)")

    kp_grid = np.arange(5.0, 125.0, 5.0)
    critical_p_gain = float("nan")
    for kd in (0.0, 5.0, 10.0):
        stable = [kp for kp in kp_grid if settles(args.env, kp, kd)]
        first_unstable = next((kp for kp in kp_grid if kp not in stable), None)
        ideal = 40.0 - 2.0 * kd
        print(
            f"Kd={kd:4.1f}: {args.env} settles for Kp in {stable[0]:g}..{stable[-1]:g} "
            f"(first unsettled: {first_unstable}); ideal loop up to Kp < {ideal:g}"
        )
        if kd == 0.0:
            critical_p_gain = first_unstable if first_unstable is not None else float("inf")

    bounds = GainBounds()
    box = [
        (kp, kd)
        for kp in np.linspace(5.0, bounds.kp_max, 8)
        for kd in np.linspace(0.0, bounds.kd_max, 5)
    ]
    unstable_in_box = [(kp, kd) for kp, kd in box if not settles(args.env, kp, kd)]
    print(
        f"default box Kp in (0, {bounds.kp_max:g}], Kd in [0, {bounds.kd_max:g}]: "
        f"{len(box) - len(unstable_in_box)}/{len(box)} grid points settle"
        + (f", unsettled: {unstable_in_box}" if unstable_in_box else "")
    )
    print(f"measured critical P gain of {args.env}: Kp ~ {critical_p_gain:g} (ideal loop: 40)")


if __name__ == "__main__":
    main()
