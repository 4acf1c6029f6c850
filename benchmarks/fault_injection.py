"""Kill a small sweep and a single run at random moments, rerun, and check nothing was lost.

A small grid on the point mass (SAC and PMDC under ``paper-90-130``, the PD row and the
delay-free SAC; one seed; checkpoints every 100 steps) is first run without interruption, as
the reference, together with one single ``pmdc train`` run. Then, from empty directories, the
same sweep and the same run are started again and again and killed (SIGKILL, or now and then
SIGTERM) after a random, seeded delay, until both have finished. After every kill it checks:

* no process of the killed command is left (sweep workers, the forkserver);
* every run that had finished before is unchanged, file for file;

and at the end, that no temporary file (``*.tmp``) is left: a write cut short by SIGKILL cannot
remove its own, so the next process to hold the run's lock must (the count of those it cleaned
is printed), and that every run equals the uninterrupted one
(metrics, evaluation, summary; wall times aside), so no episode was lost, repeated or trained
twice. It prints the number of kills survived last.

    python benchmarks/fault_injection.py [--kills 50] [--seed 0] [--work DIR]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

POINT_MASS = "pmdc/LocalRemotePointMass-v0"
RUN_ARGS = [
    "train", "--method", "pmdc", "--env", POINT_MASS, "--delay", "paper-90-130",
    "--preset", "quick", "--steps", "1500", "--checkpoint-every", "100", "--eval-episodes", "2",
]  # fmt: skip


def sweep_command(out: Path) -> list[str]:
    """This script as the sweep's driver: the real ``run_sweep`` over the small grid."""
    return [sys.executable, __file__, "--child-sweep", str(out)]


def run_command(out: Path, resume: bool) -> list[str]:
    return [sys.executable, "-m", "pmdc.cli", *RUN_ARGS, "--out", str(out)] + (
        ["--resume"] if resume else []
    )


def child_sweep(out: Path) -> None:
    """The sweep the benchmark kills (run in a child process)."""
    import dataclasses

    from pmdc.experiments.sweep import GRIDS, run_sweep

    grid = dataclasses.replace(
        GRIDS["quick"],
        env_id=POINT_MASS,
        methods=("sac", "pmdc"),
        delays=("paper-90-130",),
        steps=1_200,
        checkpoint_every=100,
        eval_episodes=2,
        seeds=1,
        pd_kp_grid=(30.0, 60.0),
        pd_kd_grid=(0.0,),
        pd_tuning_episodes=1,
    )
    outcomes = run_sweep(grid, out, workers=2)
    sys.exit(0 if all(outcome.status != "failed" for outcome in outcomes) else 1)


def fingerprint(run: Path) -> dict[str, object]:
    """What must not change: every file a reader uses, wall times left out."""
    prints: dict[str, object] = {}
    metrics = run / "metrics.csv"
    if metrics.exists():
        prints["metrics"] = [
            [cell for k, cell in enumerate(line.split(",")) if k != 4]
            for line in metrics.read_text().splitlines()
        ]
    summary = run / "summary.json"
    if summary.exists():
        prints["summary"] = {
            k: v for k, v in json.loads(summary.read_text()).items() if k != "wall_time"
        }
    evaluation = run / "evaluation.npz"
    if evaluation.exists():
        with np.load(evaluation) as arrays:
            prints["evaluation"] = {
                name: hashlib.sha256(arrays[name].tobytes()).hexdigest() for name in arrays.files
            }
    return prints


def finished_runs(root: Path) -> dict[str, Path]:
    return {
        str(summary.parent.relative_to(root)): summary.parent
        for summary in root.rglob("summary.json")
    }


def descendants(pid: int) -> set[int]:
    parents: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parents[int(stat.parent.name)] = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError):
            continue
    found, frontier = set(), {pid}
    while frontier:
        frontier = {child for child, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


class Violation(AssertionError):
    """An invariant broke."""


def kill_cycle(
    command: list[str],
    root: Path,
    rng: np.random.Generator,
    frozen: dict[str, dict[str, object]],
    cut_short: set[Path],
) -> bool:
    """Start ``command``, kill it after a random delay; False once it finished before the kill.

    Adds to ``cut_short`` the temporary files found after the kill.
    """
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + float(rng.uniform(1.5, 8.0))
    family: set[int] = set()
    while time.monotonic() < deadline and process.poll() is None:
        family |= descendants(process.pid)
        time.sleep(0.05)
    if process.poll() is not None:
        _, err = process.communicate()
        if process.returncode != 0:
            raise Violation(f"{command[2:4]} failed: {err.decode()[-2000:]}")
        return False
    stop = signal.SIGTERM if rng.random() < 0.2 else signal.SIGKILL
    process.send_signal(stop)
    process.wait()
    settle = time.monotonic() + 10
    while alive := [pid for pid in family if Path(f"/proc/{pid}").exists()]:
        if time.monotonic() > settle:
            raise Violation(f"processes {alive} outlived the killed {command[2:4]}")
        time.sleep(0.05)
    cut_short |= set(root.rglob("*.tmp"))
    for name, prints in frozen.items():
        if fingerprint(root / name) != prints:
            raise Violation(f"finished run {name} changed after a kill")
    for name, run in finished_runs(root).items():
        frozen.setdefault(name, fingerprint(run))
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kills", type=int, default=50, help="kills in all (default: 50)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--work", type=Path, default=None, help="scratch folder (default: temp)")
    parser.add_argument("--child-sweep", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_sweep is not None:
        child_sweep(args.child_sweep)
        return
    if args.kills < 1:
        parser.error(f"--kills must be >= 1, got {args.kills}")
    work = Path(args.work or tempfile.mkdtemp(prefix="pmdc-faults-"))
    reference = work / "reference"
    if work.exists() and any(work.iterdir()):
        parser.error(f"--work {work} is not empty: give an empty folder")
    start = time.perf_counter()
    subprocess.run(sweep_command(reference / "sweep"), check=True)
    subprocess.run(run_command(reference / "run", resume=False), check=True, capture_output=True)
    print(f"reference: {len(finished_runs(reference))} runs in {time.perf_counter() - start:.0f} s")

    rng = np.random.default_rng(args.seed)
    cut_short: set[Path] = set()
    kills, rounds = 0, 0
    while kills < args.kills:  # rounds from empty directories until enough kills
        rounds += 1
        kills += kill_round(
            work / f"faulty-{rounds}", reference, rng, args.kills - kills, cut_short
        )
    print(
        f"{rounds} rounds: every run equal to the uninterrupted one, no process or temporary file "
        f"left, no finished run changed ({time.perf_counter() - start:.0f} s)"
    )
    print(f"temporary files a SIGKILL cut short, all cleaned by the next holder: {len(cut_short)}")
    print(f"kills survived: {kills} of {kills}")


def kill_round(
    faulty: Path, reference: Path, rng: np.random.Generator, most: int, cut_short: set[Path]
) -> int:
    """Kill the sweep and the run until both finish (or ``most`` kills); check; the kills."""
    frozen: dict[str, dict[str, object]] = {}
    kills, sweep_done, run_done, first_run = 0, False, False, True
    while kills < most and not (sweep_done and run_done):
        # About two kills of the sweep for every kill of the single run.
        if not sweep_done and (run_done or rng.random() < 2 / 3):
            if kill_cycle(sweep_command(faulty / "sweep"), faulty, rng, frozen, cut_short):
                kills += 1
            else:
                sweep_done = True
        else:
            command = run_command(faulty / "run", resume=not first_run)
            first_run = False
            if kill_cycle(command, faulty, rng, frozen, cut_short):
                kills += 1
            else:
                run_done = True
    # Finish whatever the kills left unfinished, then compare with the reference.
    subprocess.run(sweep_command(faulty / "sweep"), check=True)
    subprocess.run(
        run_command(faulty / "run", resume=not first_run), check=True, capture_output=True
    )
    if leftovers := sorted(faulty.rglob("*.tmp")):
        raise Violation(f"temporary files left at the end: {leftovers}")
    expected, got = finished_runs(reference), finished_runs(faulty)
    if set(expected) != set(got):
        raise Violation(f"runs differ: {sorted(set(expected) ^ set(got))}")
    for name in expected:
        if fingerprint(expected[name]) != fingerprint(got[name]):
            raise Violation(f"{name} differs from the uninterrupted run")
    print(f"{faulty.name}: {kills} kills, {len(expected)} runs equal to uninterrupted ones")
    return kills


if __name__ == "__main__":
    main()
