"""The classical controllers to beat in the teleoperation layout, tuned, at every teleop preset.

For each operator (the push expert, the same with human-like variation, random reach) and each
``teleop-*`` preset, every classical controller (hold, extrapolation, playout buffer, buffer plus
extrapolation) has its fixed gains grid-tuned on training episodes (seeds 0-4) and is then
evaluated on 20 held-out episodes (seeds from 10,000), as ``pmdc tune-pd --controller NAME``
does. Beside them, the paper layout's fixed PD under the same two delays (only the gains cross the
forward link, the remote sees the operator at once), tuned the same way. Every episode has the
teleop layout's 40 settling steps, so the remote's success is measured alike.

Each cell is written to ``OUT/<operator>/<delay>/<controller>.json`` as it finishes, and a rerun
skips the cells already there, so the table can be built across sessions. The last thing printed
is the table in Markdown, also written to ``OUT/TABLE.md``: tracking error against the operator's
current position (mm, the headline), against the setpoint the remote held (mm), and the remote's
task success.

    python benchmarks/teleop_controllers.py --out results/teleop-classical [--workers 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
from pathlib import Path
from typing import Any

import pmdc
from pmdc.cli import HELD_OUT_SEED
from pmdc.delays import PRESETS
from pmdc.envs.operators import OPERATORS
from pmdc.envs.teleop import CONTROLLERS, TELEOP_SETTLE_STEPS
from pmdc.experiments.baseline import evaluate_fixed_gains, tune_fixed_gains
from pmdc.experiments.rundir import atomic_write_json

ENV = "pmdc/LocalRemotePush-v0"
DELAYS = tuple(name for name in PRESETS if name.startswith("teleop-"))
KP_GRID = tuple(float(kp) for kp in range(5, 65, 5))
KD_GRID = (0.0, 1.25, 2.5, 5.0)
TUNING_EPISODES = 5
EVAL_EPISODES = 20
#: The paper layout's fixed PD under the preset's delays: the row every controller is beside.
PAPER_PD = "paper-layout-pd"
ROWS = (*CONTROLLERS, PAPER_PD)


def cell(operator: str, delay: str, row: str) -> dict[str, Any]:
    """Tune one row's gains, then evaluate them on the held-out episodes."""
    spec = PRESETS[delay]
    env_kwargs: dict[str, Any] = {"operator": operator, "settle_steps": TELEOP_SETTLE_STEPS}
    if row == PAPER_PD:
        delay_text = spec.replaced(layout="paper").text
    else:
        delay_text, env_kwargs["controller"] = spec.text, row
    settings = {"delay": delay_text, "env_kwargs": env_kwargs}
    best = tune_fixed_gains(ENV, KP_GRID, KD_GRID, episodes=TUNING_EPISODES, seed=0, **settings)[0]
    held_out = evaluate_fixed_gains(
        ENV, best.kp, best.kd, episodes=EVAL_EPISODES, seed=HELD_OUT_SEED, **settings
    )
    return {"operator": operator, "delay": delay_text, "row": row, **dataclasses.asdict(held_out)}


def run_cell(job: tuple[Path, str, str, str]) -> str:
    path, operator, delay, row = job
    atomic_write_json(path, cell(operator, delay, row))
    return str(path)


def table(out: Path) -> str:
    """The results found under ``out`` as one Markdown table per operator."""
    lines = []
    for operator in OPERATORS:
        lines += [
            "",
            f"Operator `{operator}`: tracking error against the operator now / against the "
            "setpoint held (mm), remote success; tuned Kp, Kd",
            "",
            "| controller | " + " | ".join(f"`{delay}`" for delay in DELAYS) + " |",
            "|---|" + "---|" * len(DELAYS),
        ]
        for row in ROWS:
            cells = []
            for delay in DELAYS:
                path = out / operator / delay / f"{row}.json"
                if not path.exists():
                    cells.append("–")
                    continue
                result = json.loads(path.read_text())
                cells.append(
                    f"{1000 * result['mean_error']:.1f} / {1000 * result['setpoint_error']:.1f}, "
                    f"{result['remote_success']:.0%}; {result['kp']:g}, {result['kd']:g}"
                )
            label = "paper layout's PD" if row == PAPER_PD else row
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--operator", nargs="+", default=list(OPERATORS), choices=OPERATORS)
    args = parser.parse_args()
    assert pmdc.ENV_IDS  # the environments are registered
    jobs = []
    for operator in args.operator:
        for delay in DELAYS:
            folder = args.out / operator / delay
            folder.mkdir(parents=True, exist_ok=True)
            jobs += [
                (folder / f"{row}.json", operator, delay, row)
                for row in ROWS
                if not (folder / f"{row}.json").exists()
            ]
    print(f"{len(jobs)} cells to run", flush=True)
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        for done in pool.imap_unordered(run_cell, jobs):
            print(f"done: {done}", flush=True)
    markdown = table(args.out)
    (args.out / "TABLE.md").write_text(markdown.lstrip() + "\n")
    print(markdown)


if __name__ == "__main__":
    main()
