"""Shared test helpers: shipped configs and small programmatic models."""

from __future__ import annotations

from pathlib import Path

from vfapipe.config.loader import load_config
from vfapipe.config.schema import ModelConfig

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
REFERENCES = REPO / "tests" / "references"


def shipped(name: str, *overrides: str) -> ModelConfig:
    """Load ``configs/<name>.yaml`` with ``--set``-style overrides."""
    return load_config(CONFIGS / f"{name}.yaml", list(overrides))
