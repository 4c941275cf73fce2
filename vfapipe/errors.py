"""Exceptions that the command line turns into exit codes (2: bad input, 1: numerical failure)."""

from __future__ import annotations

from vfapipe.config.errors import ConfigError

__all__ = ["ConfigError", "NumericalFailure"]


class NumericalFailure(RuntimeError):
    """A computation that did not succeed (no convergence, singular system...); exit code 1."""
