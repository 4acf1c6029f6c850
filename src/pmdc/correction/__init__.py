"""Delay correction: SBSP, ABSP, the PMDC wrapper and the teleop layout's predictive PD."""

from pmdc.correction.predictors import ABSP, SBSP, KnownPart, StatePredictor
from pmdc.correction.teleop import PredictivePD
from pmdc.correction.wrappers import PREDICTORS, PredictiveDelayCorrection

__all__ = [
    "ABSP",
    "PREDICTORS",
    "SBSP",
    "KnownPart",
    "PredictiveDelayCorrection",
    "PredictivePD",
    "StatePredictor",
]
