"""The forecast PD a ``forecast-residual`` run starts from: fitted once, kept in its directory.

A ``forecast-residual`` run (:class:`~pmdc.correction.residual.ForecastResidual`) trains SAC on
a residual to the forecast PD's packet. Before its first step the run fits that forecast PD
exactly as the sweep's ``pd-forecast`` row of its seed does (:mod:`pmdc.experiments.forecasting`:
the forecaster on the operator of the seed's first 222 training episodes, the gains and the
horizon tuned on the classical rows' tuning episodes), and keeps it in ``forecast-base.pt`` so
that a resumed run starts from the same one without fitting again.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from pmdc.experiments.forecasting import ForecastPDRunConfig, fit_and_tune, make_forecaster
from pmdc.experiments.rundir import atomic_path

if TYPE_CHECKING:
    from pmdc.experiments.train import RunConfig

#: The fitted forecast PD in a residual run's directory.
BASE = "forecast-base.pt"
#: What :data:`BASE` holds besides the forecaster's state.
_SETTINGS = ("kp", "kd", "horizon")


def base_row(config: RunConfig) -> ForecastPDRunConfig:
    """The ``pd-forecast`` row a residual run's forecast PD is fitted as."""
    return ForecastPDRunConfig(
        delay=config.delay, seed=config.seed, env_id=config.env_id, env=config.env
    )


def residual_base(config: RunConfig, out: Path) -> dict[str, Any]:
    """The forecast PD's settings for :func:`pmdc.make_env`'s ``residual_kwargs``.

    Loaded from ``out``'s :data:`BASE` if a run there saved one, else fitted and tuned (several
    minutes on FetchPush); :func:`save_residual_base` keeps it once the run's directory is one.
    """
    saved = load_residual_base(config, out)
    if saved is not None:
        return saved
    forecaster, tuned = fit_and_tune(base_row(config))
    settings = {name: tuned[name] for name in _SETTINGS}
    return {"forecaster": forecaster, **settings, **_view(config)}


def load_residual_base(config: RunConfig, out: Path) -> dict[str, Any] | None:
    """The forecast PD a run in ``out`` saved, as :func:`residual_base` gives it; else ``None``."""
    path = out / BASE
    if not path.is_file():
        return None
    saved = torch.load(path, weights_only=False)
    forecaster = make_forecaster(base_row(config))
    forecaster.load_state_dict(saved["forecaster"])
    settings = {name: saved[name] for name in _SETTINGS}
    return {"forecaster": forecaster, **settings, **_view(config)}


def _view(config: RunConfig) -> dict[str, Any]:
    """The residual view's settings (:class:`~pmdc.correction.residual.ForecastResidual`)."""
    return {
        "residual_scale": config.residual_scale,
        "packets": config.residual_packets,
        "critic": config.residual_critic,
    }


def save_residual_base(out: Path, kwargs: dict[str, Any]) -> None:
    """Keep :func:`residual_base`'s forecast PD in ``out`` (once; a saved one stays)."""
    path = out / BASE
    if path.is_file():
        return
    state = {"forecaster": kwargs["forecaster"].state_dict()}
    state.update({name: kwargs[name] for name in _SETTINGS})
    with atomic_path(path) as temporary:
        torch.save(state, temporary)
