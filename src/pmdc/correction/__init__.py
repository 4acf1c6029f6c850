"""Delay correction: the state predictors (SBSP, ABSP) and the PMDC wrapper that uses them."""

from pmdc.correction.predictors import ABSP, SBSP, StatePredictor
from pmdc.correction.wrappers import PREDICTORS, PredictiveDelayCorrection

__all__ = ["ABSP", "PREDICTORS", "SBSP", "PredictiveDelayCorrection", "StatePredictor"]
