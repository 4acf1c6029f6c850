"""Delay correction: SBSP, ABSP, the PMDC wrapper, the teleop predictive and forecast PDs."""

from pmdc.correction.forecast import ForecastPD, OperatorForecaster, record_operator
from pmdc.correction.predictors import ABSP, SBSP, KnownPart, StatePredictor
from pmdc.correction.teleop import PredictivePD
from pmdc.correction.wrappers import PREDICTORS, PredictiveDelayCorrection

__all__ = [
    "ABSP",
    "PREDICTORS",
    "SBSP",
    "ForecastPD",
    "KnownPart",
    "OperatorForecaster",
    "PredictiveDelayCorrection",
    "PredictivePD",
    "StatePredictor",
    "record_operator",
]
