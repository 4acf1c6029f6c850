"""The README's clip: hold against the playout buffer on one held-out teleop episode.

Renders the same episode (seed 10,000, the first held-out one) of ``pmdc/LocalRemotePush-v0``
under ``teleop-90-130`` with the push expert, once with each controller at its tuned gains
(``benchmarks/teleop_controllers.py``: hold Kp 50, Kd 0; buffer Kp 55, Kd 0), stacks the two
videos (hold above, buffer below; local arm left, remote right, a yellow sphere at the remote's
setpoint), labels them with Pillow and writes one MP4 with ImageIO, and beside it a GIF at half
size and half the frame rate for the README to show inline. It prints each controller's figures
on that episode, the last line the buffer's.

    python benchmarks/teleop_clip.py --out results/teleop-classical/hold-vs-buffer.mp4
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import pmdc
from pmdc.experiments.video import episode_frames, labelled, write_stacked

SEED = 10_000
CONTROLLERS = (("hold", 50.0, 0.0), ("buffer", 55.0, 0.0))


def frames_of(controller: str, kp: float, kd: float) -> tuple[list[np.ndarray], dict[str, float]]:
    env = pmdc.make_env(
        "pmdc/LocalRemotePush-v0",
        delay="teleop-90-130",
        controller=controller,
        render_mode="rgb_array",
        width=240,
        height=240,
    )
    action = env.unwrapped.gain_bounds.action_from_gains(kp, kd)
    try:
        frames, steps = episode_frames(env, lambda _: action, SEED)
    finally:
        env.close()
    errors = [step["tracking_error"] for step in steps if not step["settling"]]
    figures = {"tracking_mm": 1000 * float(np.mean(errors)), "remote": steps[-1]["remote_success"]}
    return labelled(frames, f"{controller} (Kp {kp:g}, Kd {kd:g})"), figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    clips = []
    for controller, kp, kd in CONTROLLERS:
        frames, figures = frames_of(controller, kp, kd)
        clips.append(frames)
        print(
            f"{controller}: tracking error {figures['tracking_mm']:.1f} mm over the operator's "
            f"episode, remote success {bool(figures['remote'])}"
        )
    write_stacked(clips, args.out, fps=25)


if __name__ == "__main__":
    main()
