"""Errors that several modules of one stage raise (each a ValueError subclass)."""

from __future__ import annotations

__all__ = ["EvaluationError", "FittingError", "TooFewGraspsError"]


class FittingError(ValueError):
    """The data or the options cannot give a model (bad input, never an internal failure)."""


class TooFewGraspsError(FittingError):
    """The dataset holds too few grasps to fit even one Gaussian: the generator found few
    stable grasps (an object too small or too large for the hand, or too few candidates)."""


class EvaluationError(ValueError):
    """Bad input to an evaluation (files, model, options); the CLI exits with status 2."""
