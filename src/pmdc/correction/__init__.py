"""Delay correction: SBSP, ABSP, PMDC, the teleop predictive and forecast PDs, its residual."""

from pmdc.correction.forecast import ForecastPD, OperatorForecaster, record_operator
from pmdc.correction.predictors import ABSP, SBSP, KnownPart, StatePredictor
from pmdc.correction.residual import ForecastResidual
from pmdc.correction.teleop import PredictivePD
from pmdc.correction.wrappers import PREDICTORS, PredictiveDelayCorrection

__all__ = [
    "ABSP",
    "PREDICTORS",
    "SBSP",
    "ForecastPD",
    "ForecastResidual",
    "KnownPart",
    "OperatorForecaster",
    "PredictiveDelayCorrection",
    "PredictivePD",
    "StatePredictor",
    "record_operator",
]
