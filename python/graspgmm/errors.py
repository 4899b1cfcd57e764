"""Errors that several modules of one stage raise (each a ValueError subclass)."""

from __future__ import annotations

__all__ = ["EvaluationError", "FittingError"]


class FittingError(ValueError):
    """The data or the options cannot give a model (bad input, never an internal failure)."""


class EvaluationError(ValueError):
    """Bad input to an evaluation (files, model, options); the CLI exits with status 2."""
