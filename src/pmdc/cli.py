"""The ``pmdc`` command line: training, sweeps and their reports, evaluation, PD tuning."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pmdc
from pmdc.delays import PRESETS, DelaySpec, describe_preset, parse_delay
from pmdc.envs.base import DEFAULT_CONTROL_PERIOD_MS, LocalRemoteEnv, substeps_for
from pmdc.envs.operators import OPERATORS
from pmdc.envs.teleop import CONTROLLERS
from pmdc.experiments.baseline import (
    KD_GRID,
    KP_GRID,
    TrackingResult,
    evaluate_fixed_gains,
    run_episodes,
    tune_fixed_gains,
)
from pmdc.experiments.blocks import blocks, blocks_of, copy_blocks, unqualified
from pmdc.experiments.deadline import TIME_FORMS, parse_until
from pmdc.experiments.grids import GRIDS, Grid, load_grid
from pmdc.experiments.lockstep import SeedFailures
from pmdc.experiments.progress import describe as describe_progress
from pmdc.experiments.publish import publish, restore
from pmdc.experiments.report import BLOCKS as REPORT_BLOCKS
from pmdc.experiments.report import write_report
from pmdc.experiments.rundir import CHECKPOINT, atomic_write_text
from pmdc.experiments.runs import load_run
from pmdc.experiments.sweep import BACKENDS, ERROR_FILE, Outcome, load_sweep, run_sweep
from pmdc.experiments.train import RunConfig, train, train_seeds
from pmdc.experiments.video import check_video_path, record_episode
from pmdc.learning.dynamics import EnsembleDivergence
from pmdc.learning.sac import SAC_PRESETS
from pmdc.make import METHODS, make_env
from pmdc.validation import check_integer, check_seed

#: The system of eval and tune-pd unless --env says otherwise.
DEFAULT_ENV = "pmdc/LocalRemotePush-v0"
#: Held-out seeds for the evaluation after tuning start here, away from the tuning seeds.
HELD_OUT_SEED = 10_000


def _float_list(text: str) -> list[float]:
    try:
        return [float(item) for item in text.split(",") if item.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None


def _add_delay_arguments(parser: argparse.ArgumentParser, default: str | None) -> None:
    """``--delay SPEC`` and the flags that change one setting of it (:mod:`pmdc.delays.spec`)."""
    group = parser.add_argument_group(
        "delay", "a delay specification; the other flags change one setting of --delay"
    )
    group.add_argument(
        "--delay",
        default=default,
        help="a preset (`pmdc delays` lists them) or settings such as 'action=24 "
        "observation=1-5 observation_loss=0.05' (default: %(default)s; for --run, its own)",
    )
    group.add_argument(
        "--action-delay", help="24 (steps), 320ms, a range 1-5 or 40ms-200ms, wifi, trace:F.csv"
    )
    group.add_argument("--observation-delay", help="the same forms, for observations")
    group.add_argument("--action-loss", help="probability that an action packet is lost")
    group.add_argument("--observation-loss", help="the same, for observation packets")


def _delay_spec(args: argparse.Namespace, default: str = "none") -> DelaySpec:
    """``--delay`` (or ``default``) with the single-setting flags applied: one spec."""
    spec = parse_delay(default if args.delay is None else args.delay, "--delay")
    changes: dict[str, Any] = {}
    for flag, key in (
        ("action_delay", "action"),
        ("observation_delay", "observation"),
        ("action_loss", "action_loss"),
        ("observation_loss", "observation_loss"),
    ):
        value = getattr(args, flag)
        if value is None:
            continue
        if key.endswith("_loss"):
            try:
                value = float(value)
            except ValueError:
                raise ValueError(
                    f"--{flag.replace('_', '-')} must be a probability in [0, 1), got {value!r}"
                ) from None
        changes[key] = value
    if not changes:
        return spec
    try:
        return spec.replaced(**changes)
    except ValueError as error:
        raise ValueError(f"the delay flags: {error}") from None


def _delay_line(spec: DelaySpec, control_period_ms: float) -> str:
    return f"{spec.text}: {spec.describe(control_period_ms)}"


def _period(args: argparse.Namespace) -> float:
    return DEFAULT_CONTROL_PERIOD_MS if args.control_period_ms is None else args.control_period_ms


def _system_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The system's settings the flags give: ``--operator`` and ``--controller``."""
    settings: dict[str, Any] = {}
    if args.operator is not None:
        settings["operator"] = args.operator
    if args.controller is not None:
        settings["controller"] = args.controller
    return settings


def _run_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The settings every evaluation of a command shares: delay and environment."""
    return {
        "delay": _delay_spec(args).text,
        "env_kwargs": {"control_period_ms": _period(args), **_system_settings(args)},
    }


def _metrics(result: TrackingResult) -> str:
    return (
        f"tracking error {result.mean_error:.4f} ± {result.std_error:.4f} m per step over "
        f"{result.episodes} episodes, {result.setpoint_error:.4f} m against the setpoint held "
        f"(operator success {result.operator_success:.0%}, remote success "
        f"{result.remote_success:.0%})"
    )


def _describe(result: TrackingResult) -> str:
    return f"Kp={result.kp:g} Kd={result.kd:g}: {_metrics(result)}"


def _add_env_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--env",
        default=None,
        choices=pmdc.ENV_IDS,
        help=f"the local-remote system (default: {DEFAULT_ENV}; for --run, its own)",
    )
    parser.add_argument(
        "--control-period-ms",
        type=float,
        default=None,
        help="control period, a multiple of 2 ms (default: 40; for --run, its own)",
    )
    parser.add_argument("--seed", type=int, default=0, help="first episode seed")
    parser.add_argument(
        "--operator",
        help=f"who drives the local arm: {', '.join(OPERATORS)} or a .npy/.csv trajectory "
        "(default: scripted; for --run, its own)",
    )
    parser.add_argument(
        "--controller",
        help=f"the remote's rule in the teleop layout: {', '.join(CONTROLLERS)} (default: hold)",
    )
    _add_delay_arguments(parser, default=None)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``pmdc`` command."""
    parser = argparse.ArgumentParser(prog="pmdc", description=pmdc.__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"pmdc {pmdc.__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    evaluate = commands.add_parser(
        "eval",
        help="evaluate a fixed-gain PD controller or a trained run (mean ± std tracking error, m)",
    )
    _add_env_arguments(evaluate)
    evaluate.add_argument("--kp", type=float, help="proportional gain (with --kd)")
    evaluate.add_argument("--kd", type=float, help="derivative gain (with --kp)")
    evaluate.add_argument(
        "--run", help="a trained run directory: its policy, under its delay or the one given"
    )
    evaluate.add_argument("--episodes", type=int, default=10, help="episodes (default: 10)")
    evaluate.add_argument(
        "--video",
        help="also write the first episode as a video, FILE.mp4 or FILE.gif (both arms side by "
        "side, the remote's setpoint marked)",
    )

    delays = commands.add_parser(
        "delays", help="what a delay specification means, or the presets, in steps and ms"
    )
    delays.add_argument(
        "spec",
        nargs="?",
        help="a delay specification (default: list the presets), e.g. 'action=320ms "
        "observation=40ms-200ms observation_loss=0.05'",
    )
    delays.add_argument(
        "--control-period-ms",
        type=float,
        default=40.0,
        help="control period that converts steps to milliseconds (default: %(default)s)",
    )

    train = commands.add_parser(
        "train", help="train a method (SAC, A-SAC, PMDC, BPQL, ...) into a run dir"
    )
    train.add_argument("--method", default="pmdc", choices=METHODS, help="(default: %(default)s)")
    _add_delay_arguments(train, default="paper-250-290")
    train.add_argument("--steps", type=int, default=80_000, help="agent steps (default: 80000)")
    seeds = train.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=int, default=0, help="the run's seed (default: 0)")
    seeds.add_argument(
        "--seeds",
        type=_seed_list,
        default=None,
        metavar="LIST",
        help="train these seeds together in one process, e.g. 0-4 or 0,2,5 (batched networks, "
        "each seed exactly as alone); --out then holds a run directory seed-<s> for each",
    )
    train.add_argument("--out", required=True, help="run directory (with --seeds: their folder)")
    train.add_argument(
        "--env",
        default="pmdc/LocalRemotePush-v0",
        choices=pmdc.ENV_IDS,
        help="the local-remote system (default: %(default)s)",
    )
    train.add_argument(
        "--preset", default="paper", choices=list(SAC_PRESETS), help="SAC settings (default: paper)"
    )
    train.add_argument("--checkpoint-every", type=int, default=10_000, help="(default: 10000)")
    train.add_argument("--eval-episodes", type=int, default=10, help="(default: 10)")
    train.add_argument("--resume", action="store_true", help="continue the run in --out")
    train.add_argument(
        "--set",
        nargs="+",
        action="extend",
        metavar="KEY=VALUE",
        help="override any setting: run.*, env.* (the system), sac.*, pmdc.* and "
        "pmdc.dynamics.* (the ensemble), e.g. sac.learning_starts=1000 "
        "env.control_period_ms=20 pmdc.train_every=10; an unknown key lists the valid ones",
    )
    train.add_argument(
        "--parallel-env",
        action="store_true",
        help="step the environment in a second process while SAC updates (uses two cores)",
    )
    train.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="show a progress bar (default: when stderr is a terminal)",
    )

    reproduce = commands.add_parser(
        "reproduce", help="run a grid of runs (the paper's, the teleop one, ...), resumable"
    )
    reproduce.add_argument(
        "--grid",
        required=True,
        help=f"what to run: a shipped grid ({', '.join(GRIDS)}) or a grid file (.toml)",
    )
    reproduce.add_argument("--out", required=True, help="sweep directory (rerun to continue)")
    reproduce.add_argument(
        "--seeds", type=int, default=None, help="seeds 0..N-1 (default: the grid's: paper 5)"
    )
    reproduce.add_argument(
        "--backend", default="local", choices=BACKENDS, help="(default: %(default)s)"
    )
    reproduce.add_argument(
        "--address", default=None, help="Ray cluster to join (default: start a local one)"
    )
    reproduce.add_argument(
        "--workers", type=int, default=None, help="parallel runs (default: one per CPU)"
    )
    reproduce.add_argument(
        "--seeds-per-process",
        type=int,
        default=None,
        help="the most seeds of a cell trained together in one process (default: all of a "
        "cell's, split while there are fewer processes than workers)",
    )
    reproduce.add_argument(
        "--env", default=None, choices=pmdc.ENV_IDS, help="override the grid's system"
    )
    reproduce.add_argument(
        "--steps",
        type=int,
        default=None,
        help="override the grid's steps per run (and turn its extension rule off)",
    )
    reproduce.add_argument(
        "--until",
        default=None,
        metavar="TIME",
        help="start only what the sweep's measured costs say will end before TIME: "
        f"{TIME_FORMS}; the rest waits for the next run of the command",
    )
    reproduce.add_argument(
        "--report",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="write REPORT.md and the figures when the sweep ends (default: yes)",
    )

    report = commands.add_parser(
        "report", help="write REPORT.md and figures (Tables I-II, Figs. 2-3) from a sweep"
    )
    report.add_argument("directory", help="a sweep directory from `pmdc reproduce`")
    report.add_argument(
        "--update",
        metavar="FILE",
        default=None,
        help="then copy the report's tables into FILE's blocks of the same names, marked "
        f"<!-- pmdc:NAME --> ... <!-- /pmdc:NAME --> (names: {', '.join(REPORT_BLOCKS)}); "
        "a block marked pmdc:GRID/NAME is updated only by the report of the grid named GRID",
    )

    progress = commands.add_parser(
        "progress",
        help="how far a sweep has come: each cell's runs and steps, and the compute left",
    )
    progress.add_argument("directory", help="a sweep directory from `pmdc reproduce`")
    progress.add_argument(
        "--workers",
        type=int,
        default=None,
        help="parallel runs, for the time left (default: one per CPU, as reproduce's)",
    )

    publish = commands.add_parser(
        "publish",
        help="copy a sweep's record and finished runs, without checkpoints, into a directory "
        "to commit (replacing it): `make results` does",
    )
    publish.add_argument("directory", help="a sweep directory from `pmdc reproduce`")
    publish.add_argument("destination", help="where the copy goes (results/<sweep>)")

    restore = commands.add_parser(
        "restore",
        help="copy a published sweep's finished runs back into a sweep directory that lacks "
        "them, so that `pmdc reproduce` trains only the rest (`make restore`)",
    )
    restore.add_argument("published", help="a directory `pmdc publish` wrote (results/<sweep>)")
    restore.add_argument("directory", help="the sweep directory to continue (runs/<sweep>)")

    tune = commands.add_parser("tune-pd", help="grid-search the fixed PD gains")
    _add_env_arguments(tune)
    tune.add_argument(
        "--kp-grid",
        type=_float_list,
        default=list(KP_GRID),
        help="comma-separated Kp values (default: 5,10,...,60)",
    )
    tune.add_argument(
        "--kd-grid",
        type=_float_list,
        default=list(KD_GRID),
        help="comma-separated Kd values (default: 0,1.25,2.5,3.75,5)",
    )
    tune.add_argument(
        "--episodes", type=int, default=5, help="episodes per grid point (default: 5)"
    )
    tune.add_argument(
        "--eval-episodes",
        type=int,
        default=20,
        help=f"held-out episodes (seeds from {HELD_OUT_SEED}) for the best gains (default: 20)",
    )
    return parser


def _delays(args: argparse.Namespace) -> int:
    substeps_for(args.control_period_ms)  # refuses a period that is not a multiple of 2 ms
    if args.spec is not None:
        print(_delay_line(parse_delay(args.spec, "spec"), args.control_period_ms))
        return 0
    for preset in PRESETS.values():
        print(describe_preset(preset, args.control_period_ms))
    return 0


def _train(args: argparse.Namespace) -> int:
    overrides = args.set or []
    if any(item.partition("=")[0].strip() == "run.delay" for item in overrides):
        raise ValueError("--set run.delay: give the delay with --delay and its flags")
    config = RunConfig(
        method=args.method,
        delay="none",  # set last, once the overrides have set the control period it is read at
        steps=args.steps,
        seed=args.seed,
        env_id=args.env,
        preset=args.preset,
        checkpoint_every=args.checkpoint_every,
        eval_episodes=args.eval_episodes,
        parallel_env=args.parallel_env,
    ).overridden([*overrides, f"run.delay={_delay_spec(args).text}"])
    if args.seeds is not None:
        return _train_seeds(args, config)
    finished = (Path(args.out) / "summary.json").is_file()
    if args.resume and not finished and not (Path(args.out) / CHECKPOINT).is_file():
        print(f"pmdc train: no checkpoint in {args.out}; starting from step 0", file=sys.stderr)
    try:
        summary = train(config, args.out, resume=args.resume, progress=args.progress)
    except KeyboardInterrupt:
        print(f"pmdc train: interrupted; continue with --resume --out {args.out}", file=sys.stderr)
        return 130
    _print_summary(config, summary)
    return 0


def _train_seeds(args: argparse.Namespace, config: RunConfig) -> int:
    configs = [dataclasses.replace(config, seed=seed) for seed in args.seeds]
    outs = [Path(args.out) / f"seed-{seed}" for seed in args.seeds]
    try:
        summaries = train_seeds(configs, outs, resume=args.resume, progress=args.progress)
    except KeyboardInterrupt:
        print(f"pmdc train: interrupted; continue with --resume --out {args.out}", file=sys.stderr)
        return 130
    except SeedFailures as failures:
        for seed, summary in sorted(failures.summaries.items()):
            _print_summary(dataclasses.replace(config, seed=seed), summary)
        print(f"pmdc train: {failures}", file=sys.stderr)
        return 1
    for each, summary in zip(configs, summaries, strict=True):
        _print_summary(each, summary)
    return 0


def _seed_list(text: str) -> list[int]:
    """``0-4`` or ``0,2,5`` (or both: ``0-2,7``) as seeds, each once, in order."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            first, _, last = part.strip().partition("-")
            seeds += range(int(first), int(last or first) + 1)
    except ValueError:
        seeds = []
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise argparse.ArgumentTypeError(
            f"--seeds must be non-negative seeds as ranges and commas, each once, such as 0-4 "
            f"or 0,2,5; got {text!r}"
        )
    return seeds


def _print_summary(config: RunConfig, summary: dict[str, Any]) -> None:
    seed = f" seed {config.seed}" if config.seed else ""
    print(
        f"{config.method} under {config.delay}{seed}: {summary['steps']} steps in "
        f"{summary['wall_time']:.0f} s; deterministic evaluation over "
        f"{summary['eval_episodes']} episodes: reward per step "
        f"{summary['eval_reward_mean']:.4f} ± {summary['eval_reward_std']:.4f}"
    )
    if "eval_tracking_error" in summary:
        print(
            f"teleoperation: tracking error {summary['eval_tracking_error']:.4f} m over the "
            f"operator's episode, {summary['eval_setpoint_error']:.4f} m against the setpoint "
            f"held, remote success {summary['eval_remote_success']:.0%}"
        )


def _reproduce(args: argparse.Namespace) -> int:
    overrides = {
        key: value
        for key, value in (("env_id", args.env), ("steps", args.steps))
        if value is not None
    }
    grid = load_grid(args.grid)
    if args.steps is not None:  # the rule's extend_steps belong to the grid's own steps
        overrides["extend_steps"] = None
    if overrides:
        grid = Grid.from_dict({**grid.as_dict(), **overrides}, "the --env and --steps overrides")

    def progress(outcome: Outcome) -> None:
        detail = f" in {outcome.seconds:.0f} s" if outcome.status == "done" else ""
        detail += f": {outcome.error}" if outcome.error else ""
        print(f"{outcome.status:>8} {outcome.name}{detail}", flush=True)

    until = parse_until(args.until) if args.until is not None else None
    if until is not None:
        print(f"starting only what ends before {until:%Y-%m-%d %H:%M %Z}", flush=True)
    try:
        outcomes = run_sweep(
            grid,
            args.out,
            seeds=args.seeds,
            backend=args.backend,
            workers=args.workers,
            address=args.address,
            seeds_per_process=args.seeds_per_process,
            on_outcome=progress,
            on_extend=lambda cell: print(
                f"extended {cell}: its training curve still falls at {grid.steps} steps, so its "
                f"runs go on to {grid.extend_steps}",
                flush=True,
            ),
            until=until,
            on_hold=lambda name, needs, left: print(
                f" waiting {name}: a pack with it needs about {needs:.0f} s, {left:.0f} s left "
                "before the deadline",
                flush=True,
            ),
        )
    except KeyboardInterrupt as stop:
        print("pmdc reproduce: interrupted; rerun the same command to continue", file=sys.stderr)
        return getattr(stop, "exit_status", 130)
    failed = [outcome.name for outcome in outcomes if outcome.status == "failed"]
    deferred = [outcome.name for outcome in outcomes if outcome.status == "deferred"]
    finished = len(outcomes) - len(failed) - len(deferred)
    print(f"{finished} of {len(outcomes)} runs finished in {args.out}")
    if deferred:
        print(
            f"{len(deferred)} runs not begun: they would not end before {args.until} at the "
            "sweep's measured costs; rerun to go on"
        )
    if args.report:
        print(f"report: {write_report(args.out)}")
    if failed:
        print(
            f"pmdc reproduce: {len(failed)} runs failed (see their {ERROR_FILE}): "
            + ", ".join(failed),
            file=sys.stderr,
        )
        return 1
    return 0


def _report(args: argparse.Namespace) -> int:
    sweep = None
    if args.update is not None:
        sweep = load_sweep(args.directory)[0].name
        _update_target(args.update, sweep)
    report = write_report(args.directory)
    print(report)
    if args.update is not None:
        text = _update_target(args.update, sweep)  # again: it may have been edited meanwhile
        target = Path(args.update).resolve()  # a symbolic link stays one: its target is written
        updated = copy_blocks(_read(report), text, str(report), args.update, sweep)
        atomic_write_text(target, updated)
        names = blocks_of(list(blocks(text, args.update)), sweep)
        print(f"updated {', '.join(names)} in {args.update}")
    return 0


def _progress(args: argparse.Namespace) -> int:
    if args.workers is not None:
        check_integer("--workers", args.workers, minimum=1)
    print(describe_progress(args.directory, args.workers))
    return 0


def _publish(args: argparse.Namespace) -> int:
    count = publish(args.directory, args.destination)
    print(f"published {count} finished runs of {args.directory} to {args.destination}")
    return 0


def _restore(args: argparse.Namespace) -> int:
    count = restore(args.published, args.directory)
    print(f"restored {count} finished runs from {args.published} into {args.directory}")
    return 0


def _read(path: Path) -> str:
    with path.open(encoding="utf-8", newline="") as file:  # newline="": keep CRLF as it is
        return file.read()


def _update_target(path: str, sweep: str | None) -> str:
    """The text of the ``--update`` file, refused unless its blocks are all the report's.

    Some must be for the report of the grid named ``sweep`` (:func:`blocks_of`).
    """
    if not Path(path).is_file():
        raise ValueError(f"--update {path}: not a file")
    text = _read(Path(path))
    names = list(blocks(text, path))
    allowed = ", ".join(REPORT_BLOCKS)
    if not blocks_of(names, sweep):
        raise ValueError(
            f"--update {path}: the file has no block to update from the report of grid "
            f"{sweep!r}; mark one as <!-- pmdc:NAME --> ... <!-- /pmdc:NAME --> (or "
            f"pmdc:{sweep}/NAME), NAME one of {allowed}"
            + (f"; its blocks are: {', '.join(names)}" if names else "")
        )
    unknown = [name for name in names if unqualified(name) not in REPORT_BLOCKS]
    if unknown:
        raise ValueError(
            f"--update {path}: block(s) {', '.join(unknown)} are not among the report's: {allowed}"
        )
    return text


def _eval(args: argparse.Namespace) -> int:
    if args.video is not None:
        check_video_path(args.video)
    if args.run is not None:
        return _eval_run(args)
    if args.kp is None or args.kd is None:
        raise ValueError("eval needs --kp and --kd (a fixed-gain PD) or --run DIR (a policy)")
    settings = _run_settings(args)
    result = evaluate_fixed_gains(
        args.env or DEFAULT_ENV,
        args.kp,
        args.kd,
        episodes=args.episodes,
        seed=args.seed,
        **settings,
    )
    print(_delay_line(_delay_spec(args), _period(args)))
    print(_describe(result))
    if args.video is not None:
        env = make_env(
            args.env or DEFAULT_ENV,
            delay=settings["delay"],
            render_mode="rgb_array",
            **_video_size(args.env or DEFAULT_ENV),
            **settings["env_kwargs"],
        )
        system = env.unwrapped
        assert isinstance(system, LocalRemoteEnv)
        action = system.gain_bounds.action_from_gains(args.kp, args.kd)
        _write_video(env, lambda _: action, args)
    return 0


def _video_size(env_id: str) -> dict[str, Any]:
    """FetchPush renders each arm at 240 x 240 for a video: small files, the arms still clear."""
    return {"width": 240, "height": 240} if env_id == DEFAULT_ENV else {}


def _write_video(env: Any, policy: Any, args: argparse.Namespace) -> None:
    try:
        frames = record_episode(env, policy, args.seed, args.video)
    finally:
        env.close()
    print(f"video of the episode of seed {args.seed}: {args.video} ({frames} frames)")


def _eval_run(args: argparse.Namespace) -> int:
    """``pmdc eval --run DIR``: the trained policy, on the PD's episodes, same metrics."""
    if args.kp is not None or args.kd is not None:
        raise ValueError("eval takes --kp/--kd or --run, not both")
    check_integer("--episodes", args.episodes, minimum=1)
    check_seed("--seed", args.seed)
    run = load_run(args.run)
    if args.env is not None and args.env != run.config.env_id:
        raise ValueError(f"--env {args.env}: the run in {args.run} is of {run.config.env_id}")
    spec = _delay_spec(args, default=run.config.delay)
    overrides = {} if args.control_period_ms is None else {"control_period_ms": _period(args)}
    overrides.update(_system_settings(args))
    env = run.make_env(delay=spec, **overrides)
    try:
        result = run_episodes(env, run.policy, args.episodes, args.seed)
    finally:
        env.close()
    period = overrides.get("control_period_ms", run.config.env.control_period_ms)
    print(_delay_line(spec, period))
    print(
        f"{run.config.method} trained under {run.config.delay} ({args.run}): {_metrics(result)}; "
        f"mean gains applied over all steps, the channel's initial action's included: "
        f"Kp={result.kp:.1f} Kd={result.kd:.2f}"
    )
    if args.video is not None:
        size = _video_size(run.config.env_id)
        _write_video(
            run.make_env(delay=spec, render_mode="rgb_array", **size, **overrides), run.policy, args
        )
    return 0


def _tune_pd(args: argparse.Namespace) -> int:
    if args.eval_episodes < 1:
        raise ValueError(f"--eval-episodes must be >= 1, got {args.eval_episodes}")
    results = tune_fixed_gains(
        args.env or DEFAULT_ENV,
        args.kp_grid,
        args.kd_grid,
        episodes=args.episodes,
        seed=args.seed,
        **_run_settings(args),
    )
    print(_delay_line(_delay_spec(args), _period(args)))
    print(f"{args.env or DEFAULT_ENV}: {len(results)} fixed-gain PD controllers, best first")
    for result in results[:5]:
        print("  " + _describe(result))
    best = results[0]
    held_out = evaluate_fixed_gains(
        args.env or DEFAULT_ENV,
        best.kp,
        best.kd,
        episodes=args.eval_episodes,
        seed=HELD_OUT_SEED + args.seed,
        **_run_settings(args),
    )
    print(f"best fixed gains on held-out seeds, delay {_delay_spec(args).text}:")
    print("  " + _describe(held_out))
    return 0


COMMANDS = {
    "delays": _delays,
    "train": _train,
    "eval": _eval,
    "tune-pd": _tune_pd,
    "reproduce": _reproduce,
    "report": _report,
    "progress": _progress,
    "publish": _publish,
    "restore": _restore,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``pmdc`` command; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    # OSError: a file missing or unwritable; EnsembleDivergence: a run's model blew up.
    except (ValueError, TypeError, OSError, EnsembleDivergence) as error:
        print(f"pmdc {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
