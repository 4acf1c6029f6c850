"""A video of one episode: both arms side by side, the remote's setpoint marked.

Frames come from the system's ``rgb_array`` rendering (local arm left, remote right; the setpoint
the remote holds is a yellow sphere on FetchPush and a dark ring on the point mass), one per
environment step; ImageIO writes them: ``.mp4`` through its FFmpeg plugin (the ``imageio-ffmpeg``
package ships the encoder), ``.gif`` through Pillow.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pmdc.experiments.rundir import atomic_path

#: The formats a video may be written in.
VIDEO_SUFFIXES = (".mp4", ".gif")


def check_video_path(path: str | os.PathLike[str], argument: str = "--video") -> Path:
    """``path`` if it ends in a video suffix and its folder exists, else a one-line error.

    ``argument`` is the option the error names (the CLI's ``--video``, a benchmark's ``--out``).
    """
    path = Path(path)
    if path.suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"{argument} must end in one of {list(VIDEO_SUFFIXES)}, got {str(path)!r}")
    if not path.parent.is_dir():
        raise ValueError(
            f"{argument} {str(path)!r}: the folder {str(path.parent)!r} does not exist"
        )
    return path


def episode_frames(
    env: Any, policy: Callable[[np.ndarray], np.ndarray], seed: int
) -> tuple[list[np.ndarray], list[dict[str, Any]]]:
    """Run one episode of ``env`` (built with ``render_mode="rgb_array"``), rendering each step.

    Returns:
        A frame for the reset and for every environment step, and the environment's ``info`` of
        each of those steps.
    """
    observation, _ = env.reset(seed=seed)
    frames, steps, done = [env.render()], [], False
    while not done:
        observation, _, terminated, truncated, info = env.step(policy(observation))
        done = terminated or truncated
        if "environment_info" in info:  # a frame for each step the arms moved
            frames.append(env.render())
            steps.append(info["environment_info"])
    return frames, steps


def write_video(frames: list[np.ndarray], path: str | os.PathLike[str], fps: float) -> None:
    """Write ``frames`` to an ``.mp4`` or ``.gif`` file, whole or not at all."""
    import imageio.v3 as iio

    path = check_video_path(path)
    with atomic_path(path) as temporary:
        if path.suffix == ".gif":
            iio.imwrite(temporary, np.stack(frames), extension=".gif", duration=1000 / fps, loop=0)
        else:
            # The temporary file's name ends in .tmp: FFmpeg is told the container.
            iio.imwrite(
                temporary,
                np.stack(frames),
                extension=".mp4",
                plugin="FFMPEG",
                fps=fps,
                output_params=["-f", "mp4"],
            )


def record_episode(
    env: Any,
    policy: Callable[[np.ndarray], np.ndarray],
    seed: int,
    path: str | os.PathLike[str],
) -> int:
    """Run one episode of ``env`` (built with ``render_mode="rgb_array"``) and write its video.

    Args:
        env: an environment from :func:`pmdc.make_env`.
        policy: from the agent's observation to its action.
        seed: the episode's reset seed.
        path: an ``.mp4`` or ``.gif`` file, written whole or not at all.

    Returns:
        The number of frames: the reset and every environment step.
    """
    check_video_path(path)
    frames, _ = episode_frames(env, policy, seed)
    write_video(frames, path, env.unwrapped.metadata["render_fps"])
    return len(frames)


def labelled(frames: list[np.ndarray], text: str) -> list[np.ndarray]:
    """``frames`` with ``text`` written in their top left corner (Pillow)."""
    from PIL import Image, ImageDraw

    out = []
    for frame in frames:
        image = Image.fromarray(frame)
        ImageDraw.Draw(image).text((6, 4), text, fill=(0, 0, 0))
        out.append(np.asarray(image))
    return out


def write_stacked(clips: list[list[np.ndarray]], path: str | os.PathLike[str], fps: float) -> None:
    """Stack equally long clips top to bottom into the ``.mp4`` at ``path``, and a GIF beside it.

    The GIF has half the size and half the frame rate: small enough for a README to show inline.
    """
    stacked = [np.concatenate(frames, axis=0) for frames in zip(*clips, strict=True)]
    write_video(stacked, path, fps)
    write_video(
        [frame[::2, ::2] for frame in stacked[::2]], Path(path).with_suffix(".gif"), fps / 2
    )
