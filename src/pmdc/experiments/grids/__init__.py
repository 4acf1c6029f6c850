"""Grids as data: what a sweep runs, read from a TOML file (the standard library's ``tomllib``).

A grid file sets :class:`Grid`'s fields by name; ``base = "paper"`` (or ``"quick"``, or the path
of another file) starts from a grid and changes only what the file sets. Delays are a list of
preset names or a table of named specifications (:mod:`pmdc.delays.spec`), whose names become
the run directories' and the report's columns. ``[overrides]`` gives ``--set`` overrides
(:mod:`pmdc.experiments.settings`) per method (``sac = [...]``) or per cell
(``"pmdc/lossy" = [...]``),
``[env]`` the system's settings for every run, the PD rows included, and ``[labels]`` the
report's headings for delays and methods. ``extend_steps = 0`` turns the base's extension rule
off (TOML has no null: a grid file's ``0`` is :class:`Grid`'s ``None``). A three-line grid::

    base = "quick"
    methods = ["sac", "pmdc"]
    delays = ["paper-90-130"]

``paper.toml``, ``quick.toml``, ``teleop.toml`` (issue 18's learners on the teleoperation layout)
and its two ablations at ``teleop-170-210``, ``teleop-expert.toml`` (the deterministic expert)
and ``teleop-paper-io.toml`` (the paper's action and observation), ship in this package:
:data:`GRIDS`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import pmdc
from pmdc.delays import PRESETS, DelaySpec, parse_delay
from pmdc.envs.teleop import CONTROLLERS
from pmdc.experiments.baseline import KD_GRID, KP_GRID, FixedGainRunConfig
from pmdc.experiments.forecasting import ForecastPDRunConfig, UnbufferedForecastPDRunConfig
from pmdc.experiments.predictive import PredictivePDRunConfig
from pmdc.experiments.settings import SystemConfig
from pmdc.experiments.train import RunConfig
from pmdc.learning.sac import SAC_PRESETS
from pmdc.make import METHODS
from pmdc.validation import check_integer

#: The most seeds a sweep may ask for (the paper ran 3, its grid here 5).
MAX_SEEDS = 1_000

#: The reference rows a grid's ``pd_controllers`` may name: the remote's classical rules, the
#: predictive PD (:mod:`pmdc.experiments.predictive`) and the forecast PD
#: (:mod:`pmdc.experiments.forecasting`).
PD_CONTROLLERS = (*CONTROLLERS, "predictive", "forecast", "forecast+hold")

#: Grid settings a sweep may change between sessions: they do not alter what its runs learn.
RESUMABLE_CHANGES = ("checkpoint_every",)

PAPER_DELAYS = ("paper-90-130", "paper-170-210", "paper-250-290")
#: A delay's or method's name is a directory name: letters, digits, ``.``, ``_`` and ``-``.
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


@dataclass(frozen=True)
class Job:
    """One run of a sweep: its directory name under the sweep and its configuration."""

    name: str
    config: RunConfig | FixedGainRunConfig | PredictivePDRunConfig | ForecastPDRunConfig

    @property
    def steps(self) -> int | None:
        """The steps a learned job's run must have finished; ``None`` for a reference row."""
        return self.config.steps if isinstance(self.config, RunConfig) else None


@dataclass(frozen=True, kw_only=True)
class Grid:
    """What a sweep runs: every method under every delay, for each seed, plus reference rows.

    Attributes:
        name: how ``pmdc reproduce --grid`` calls it.
        env_id: the local-remote system.
        methods: the learned methods, each run under every delay.
        delays: the delays' names: presets, or names of ``delay_specs``.
        steps: agent steps per learned run.
        extend_steps: the steps a learned cell's runs go on to when its training curve still
            falls at ``steps`` (:mod:`pmdc.experiments.extension`); ``None``: no cell does.
        preset: SAC hyper-parameters (``paper`` or ``quick``).
        checkpoint_every: steps between a run's checkpoints.
        eval_episodes: held-out evaluation episodes per run.
        seeds: seeds ``0 .. seeds-1`` unless the caller asks for another number.
        delay_free_reference: also train the first method without delay.
        pd_kp_grid: the fixed-gain PD row's Kp values (no PD row when empty).
        pd_kd_grid: its Kd values.
        pd_tuning_episodes: its episodes per grid point.
        pd_controllers: the remote's classical rules (:data:`~pmdc.envs.teleop.CONTROLLERS`)
            that get a fixed-gain PD row each, ``predictive`` for the predictive PD's row
            (:mod:`pmdc.experiments.predictive`), ``forecast`` for the forecast PD's behind the
            playout buffer and ``forecast+hold`` for the forecast PD's without it
            (:mod:`pmdc.experiments.forecasting`): ``hold`` is the row ``pd``, any other the row
            ``pd-<name>`` (``+`` written ``-``); rows other than ``hold`` need every delay in
            the teleoperation layout.
        delay_specs: the specification of each delay name that is not a preset.
        env: the system's settings (:class:`~pmdc.experiments.settings.SystemConfig` fields)
            for every run.
        overrides: ``--set`` overrides per method or per ``method/delay`` cell.
        labels: the report's headings for delay and method names.
    """

    name: str
    env_id: str = "pmdc/LocalRemotePush-v0"
    methods: tuple[str, ...] = ("sac", "asac", "asac-no-age", "pmdc", "pmdc-absp")
    delays: tuple[str, ...] = PAPER_DELAYS
    steps: int = 80_000
    extend_steps: int | None = None
    preset: str = "paper"
    checkpoint_every: int = 10_000
    eval_episodes: int = 10
    seeds: int = 5
    delay_free_reference: bool = True
    pd_kp_grid: tuple[float, ...] = KP_GRID
    pd_kd_grid: tuple[float, ...] = KD_GRID
    pd_tuning_episodes: int = 5
    pd_controllers: tuple[str, ...] = ("hold",)
    delay_specs: dict[str, str] = field(default_factory=dict)
    env: dict[str, Any] = field(default_factory=dict)
    overrides: dict[str, tuple[str, ...]] = field(default_factory=dict)
    labels: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = [method for method in self.methods if method not in METHODS]
        if unknown or not self.methods:
            raise ValueError(
                f"methods must be a non-empty subset of {list(METHODS)}, got {unknown}"
            )
        if not self.delays:
            raise ValueError("delays must name at least one delay")
        for name, values in (("methods", self.methods), ("delays", self.delays)):
            repeated = sorted({value for value in values if values.count(value) > 1})
            if repeated:
                raise ValueError(f"{name} must not repeat, got {', '.join(repeated)} twice")
        if self.delay_free_reference and "none" in self.delays:
            raise ValueError(
                "delays must not hold 'none' while delay_free_reference is on (it runs the "
                "first method without delay already)"
            )
        for name in self.delays:
            if not _NAME.match(name):
                raise ValueError(
                    f"delay name {name!r} must be a directory name (letters, digits, . _ -)"
                )
            if name not in self.delay_specs and name not in PRESETS:
                raise ValueError(
                    f"delay {name!r} is neither a preset ({', '.join(PRESETS)}) nor given a "
                    "specification in the grid's delays table"
                )
        for name, text in self.delay_specs.items():
            parse_delay(text, f"delay {name!r}")
        if self.env_id not in pmdc.ENV_IDS:
            raise ValueError(f"env_id must be one of {list(pmdc.ENV_IDS)}, got {self.env_id!r}")
        if self.preset not in SAC_PRESETS:
            raise ValueError(f"preset must be one of {list(SAC_PRESETS)}, got {self.preset!r}")
        for name in ("steps", "checkpoint_every", "eval_episodes", "pd_tuning_episodes"):
            check_integer(name, getattr(self, name), minimum=1)
        check_integer("seeds", self.seeds, minimum=1, maximum=MAX_SEEDS)
        extend = self.extend_steps
        if extend is not None and (
            isinstance(extend, bool) or not isinstance(extend, int) or extend <= self.steps
        ):
            raise ValueError(
                f"extend_steps must be an integer above steps ({self.steps}), or absent (0 in a "
                f"grid file) for no extension, got {extend!r}"
            )
        cells = {*self.methods, *(f"{m}/{d}" for m in self.methods for d in self.columns)}
        for key, assignments in self.overrides.items():
            if key not in cells:
                raise ValueError(
                    f"overrides key {key!r} must be a method or a method/delay cell of the grid"
                )
            if any(item.partition("=")[0].strip() == "run.delay" for item in assignments):
                raise ValueError(f"overrides {key!r}: give delays in the grid's delays table")
        self._check_pd_controllers()
        self.system()  # refuses an unknown or badly typed setting now
        self.jobs(1)  # every run's configuration, checked before anything runs

    def _check_pd_controllers(self) -> None:
        unknown = [name for name in self.pd_controllers if name not in PD_CONTROLLERS]
        if unknown or not self.pd_controllers:
            raise ValueError(
                f"pd_controllers must be a non-empty subset of {list(PD_CONTROLLERS)}, got "
                f"{list(self.pd_controllers)}"
            )
        repeated = sorted({c for c in self.pd_controllers if self.pd_controllers.count(c) > 1})
        if repeated:
            raise ValueError(f"pd_controllers must not repeat, got {', '.join(repeated)} twice")
        classical = [name for name in self.pd_controllers if name != "hold"]
        paper = [delay for delay in self.delays if self.spec(delay).layout != "teleop"]
        if classical and paper:
            raise ValueError(
                f"pd_controllers {', '.join(classical)} need the teleoperation layout, but delay "
                f"{paper[0]!r} is in the paper's; use teleop-* delays or pd_controllers = "
                '["hold"]'
            )

    @property
    def pd_rows(self) -> list[tuple[str, str]]:
        """The fixed-gain PD rows, ``(row name, controller)``; none without a PD grid."""
        if not self.pd_kp_grid:
            return []
        return [(pd_row(controller), controller) for controller in self.pd_controllers]

    @property
    def columns(self) -> tuple[str, ...]:
        """The delays and, with the delay-free reference, ``none``."""
        return (*self.delays, *(("none",) if self.delay_free_reference else ()))

    def spec(self, delay: str) -> DelaySpec:
        """The specification of the delay called ``delay``."""
        return parse_delay(self.delay_specs.get(delay, delay), f"delay {delay!r}")

    def system(self) -> SystemConfig:
        """The system's settings every run of the grid shares."""
        config = SystemConfig()
        return (
            RunConfig(env=config)
            .overridden([f"env.{key}={_text(value)}" for key, value in self.env.items()])
            .env
        )

    def jobs(self, seeds: int | None = None) -> list[Job]:
        """Every run of the grid, seed by seed.

        Within a seed the classical rows come first, then the learned cells delay by delay. A
        sweep runs them column by column (:func:`pmdc.experiments.sweep.in_grid_order`): a
        delay's classical rows of every seed, then its learned cells.
        """
        if seeds is not None:
            check_integer("seeds", seeds, minimum=1, maximum=MAX_SEEDS)
        seeds = self.seeds if seeds is None else seeds
        system = self.system()
        jobs = []
        for seed in range(seeds):
            for row, controller in self.pd_rows:
                for delay in self.delays:
                    reference = self._reference_row(controller, delay, seed, system)
                    jobs.append(Job(f"{row}/{delay}/seed-{seed}", reference))
            cells = [(method, delay) for delay in self.delays for method in self.methods]
            if self.delay_free_reference:
                cells.append((self.methods[0], "none"))
            for method, delay in cells:
                config = RunConfig(
                    method=method,
                    delay="none",  # set last, at the period the overrides give
                    steps=self.steps,
                    seed=seed,
                    env_id=self.env_id,
                    preset=self.preset,
                    checkpoint_every=self.checkpoint_every,
                    eval_episodes=self.eval_episodes,
                    env=system,
                ).overridden(
                    [
                        *self.overrides.get(method, ()),
                        *self.overrides.get(f"{method}/{delay}", ()),
                        f"run.delay={self.spec(delay).text}",
                    ]
                )
                jobs.append(Job(f"{method}/{delay}/seed-{seed}", config))
        return jobs

    def _reference_row(
        self, controller: str, delay: str, seed: int, system: SystemConfig
    ) -> FixedGainRunConfig | PredictivePDRunConfig | ForecastPDRunConfig:
        """The reference row of ``controller`` (:data:`PD_CONTROLLERS`) at ``delay``."""
        tuning: dict[str, Any] = {
            "delay": self.spec(delay).text,
            "seed": seed,
            "env_id": self.env_id,
            "kp_grid": self.pd_kp_grid,
            "kd_grid": self.pd_kd_grid,
            "tuning_episodes": self.pd_tuning_episodes,
            "eval_episodes": self.eval_episodes,
        }
        if controller == "predictive":
            return PredictivePDRunConfig(**tuning, env=system)
        if controller == "forecast":
            return ForecastPDRunConfig(**tuning, env=system)
        if controller == "forecast+hold":
            return UnbufferedForecastPDRunConfig(**tuning, env=system)
        # A fixed-gain row commands its gains alone, whatever the learners do.
        fixed = dataclasses.replace(system, controller=controller, command="gains")
        return FixedGainRunConfig(**tuning, env=fixed)

    @property
    def most_steps(self) -> int:
        """The most steps a learned run may take (``run.steps`` overrides and ``extend_steps``)."""
        steps = max(job.steps for job in self.jobs(1) if job.steps is not None)
        return max(steps, self.extend_steps or 0)

    def label(self, name: str, default: str | None = None) -> str:
        """The report's heading for a delay or method name."""
        return self.labels.get(name, default if default is not None else name)

    def as_dict(self) -> dict[str, Any]:
        """The grid as ``sweep.json`` stores it."""
        return json.loads(json.dumps(dataclasses.asdict(self)))  # tuples as JSON lists

    @classmethod
    def from_dict(cls, fields: dict[str, Any], origin: str = "the grid") -> Grid:
        """A grid from its fields as :meth:`as_dict` or a TOML file gives them.

        Raises:
            ValueError: for a field no grid has (listing the valid ones) or a bad value.
        """
        valid = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(fields) - set(valid))
        if unknown:
            raise ValueError(
                f"{origin}: {', '.join(unknown)} is not a grid setting; valid ones: "
                f"{', '.join(valid)}"
            )
        values: dict[str, Any] = {}
        for key, value in fields.items():
            if key == "overrides":
                value = {cell: tuple(items) for cell, items in value.items()}
            elif isinstance(value, list):
                value = tuple(value)
            values[key] = value
        try:
            return cls(**values)
        except (TypeError, ValueError) as error:
            raise ValueError(f"{origin}: {error}") from None


def refused_changes(
    recorded: Grid, current: Grid, begun: Callable[[str], bool] | None = None
) -> list[str]:
    """The settings ``current`` changes in a sweep of ``recorded`` that its runs cannot resume.

    A sweep may grow between sessions: more cells or reference rows, and more steps for learned
    runs (the grid's ``steps``, or a cell's ``run.steps`` override; a finished run resumed with
    more steps goes on from its final checkpoint as if it had trained straight,
    :func:`pmdc.experiments.train.train`). It may change its checkpoint interval. A change to
    any run it has is refused: every setting that differs is named. ``begun`` says whether the
    sweep has begun a cell (``method/delay``: some seed's run directory exists); a cell not
    begun may change or go, since no run of it would mix the two settings (default: every
    cell is begun).
    """
    old, new = recorded.as_dict(), current.as_dict()
    changed = sorted(
        key for key in {*old, *new} - set(RESUMABLE_CHANGES) if old.get(key) != new.get(key)
    )
    after = {job.name: job.config for job in current.jobs(1)}  # seeds differ in their seed only
    for job in recorded.jobs(1):
        if begun is not None and not begun(job.name.rpartition("/")[0]):
            continue
        now = after.get(job.name)
        if isinstance(job.config, RunConfig) and isinstance(now, RunConfig):
            if now.steps < job.config.steps:
                return changed or ["steps"]
            now = dataclasses.replace(
                now, steps=job.config.steps, checkpoint_every=job.config.checkpoint_every
            )
        if now != job.config:
            return changed or [f"the run {job.name}"]
    return []


def pd_row(controller: str) -> str:
    """The fixed-gain PD row of a classical controller: ``pd`` for hold, else ``pd-<name>``."""
    return "pd" if controller == "hold" else "pd-" + controller.replace("+", "-")


def is_pd_row(method: str) -> bool:
    """Whether a row name is a fixed-gain PD row (no learned method's name starts ``pd-``)."""
    return method == "pd" or method.startswith("pd-")


def _text(value: Any) -> str:
    return str(value).lower() if isinstance(value, bool) else str(value)


def load_grid(source: str | os.PathLike[str]) -> Grid:
    """The grid called ``source`` (:data:`GRIDS`) or written in the TOML file ``source``.

    Raises:
        ValueError: for an unknown name, a file that is not TOML, or a bad setting in it.
    """
    if str(source) in GRIDS:
        return GRIDS[str(source)]
    path = Path(source)
    if not path.is_file():
        raise ValueError(
            f"grid must be one of {list(GRIDS)} or a .toml grid file, got {str(source)!r}"
        )
    return _from_toml(path.read_bytes(), str(path), path.stem, path.parent)


def _from_toml(data: bytes, origin: str, stem: str, folder: Path | None) -> Grid:
    try:
        fields = tomllib.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ValueError(f"grid file {origin!r} is not valid TOML: {error}") from None
    base: dict[str, Any] = {}
    if "base" in fields:
        parent = str(fields.pop("base"))
        if parent in _SHIPPED:
            base = _shipped_fields(parent)
        else:
            base_path = Path(parent) if folder is None else folder / parent
            base = load_grid(base_path).as_dict()
    if isinstance(fields.get("delays"), dict):  # named specifications
        named = fields.pop("delays")
        fields["delays"] = list(named)
        fields["delay_specs"] = {n: s for n, s in named.items() if s != n or n not in PRESETS}
    extend = fields.get("extend_steps")
    if extend == 0 and not isinstance(extend, bool):  # no extension, whatever the base's
        fields["extend_steps"] = None
    merged = {**base, "name": stem, **fields}
    return Grid.from_dict(merged, f"grid file {origin!r}")


_SHIPPED = ("paper", "quick", "teleop", "teleop-expert", "teleop-paper-io")


def _shipped_fields(name: str) -> dict[str, Any]:
    return _shipped(name).as_dict()


def _shipped(name: str) -> Grid:
    data = resources.files(__package__).joinpath(f"{name}.toml").read_bytes()
    return _from_toml(data, f"{name}.toml", name, None)


#: The shipped grids of ``pmdc reproduce --grid``, read from this package's TOML files.
GRIDS: dict[str, Grid] = {}
for _name in _SHIPPED:
    GRIDS[_name] = _shipped(_name)
