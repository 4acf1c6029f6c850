"""What the sweep tests share: a tiny grid on the point mass and a sweep's files."""

import dataclasses
import json
import sys
from pathlib import Path

from pmdc.experiments.sweep import GRIDS, Grid

POINT_MASS = "pmdc/LocalRemotePointMass-v0"


def tiny(**overrides: object) -> Grid:
    settings: dict[str, object] = {
        "env_id": POINT_MASS,
        "steps": 1_100,  # past the ensemble's start (1,000 transitions), for Fig. 2
        "checkpoint_every": 550,
        "eval_episodes": 2,
        "seeds": 2,
        "pd_kp_grid": (30.0, 60.0),
        "pd_kd_grid": (0.0,),
        "pd_tuning_episodes": 1,
    }
    return dataclasses.replace(GRIDS["quick"], **{**settings, **overrides})  # type: ignore[arg-type]


def run_files(root: Path) -> dict[str, str]:
    """Each run file a report reads, with its content (wall times left out)."""
    files = {}
    for path in sorted(root.rglob("*")):
        if path.name == "metrics.csv":
            files[str(path.relative_to(root))] = "".join(
                without_wall_time(line) for line in path.read_text().splitlines(keepends=True)
            )
        elif path.name in ("config.json", "evaluation.npz"):
            files[str(path.relative_to(root))] = path.name
        elif path.name == "summary.json":
            summary = json.loads(path.read_text())
            files[str(path.relative_to(root))] = str(summary["eval_reward_mean"])
    return files


def without_wall_time(row: str) -> str:
    """A ``metrics.csv`` row without its wall time (its fifth column)."""
    return ",".join(cell for k, cell in enumerate(row.split(",")) if k != 4)


def reproduce_command(out: Path, steps: int, workers: int) -> list[str]:
    """``pmdc reproduce`` of the quick grid on the point mass, one seed, no report (last)."""
    return [
        sys.executable, "-m", "pmdc.cli", "reproduce", "--grid", "quick", "--env", POINT_MASS,
        "--steps", str(steps), "--seeds", "1", "--workers", str(workers), "--out", str(out),
        "--no-report",
    ]  # fmt: skip
