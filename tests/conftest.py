"""Shared test helpers: config composition and small literal fixtures."""

from __future__ import annotations

import numpy as np
import pytest
from softgrasp.compose import compose_config


def compose_cfg(overrides: list[str] | None = None):
    """The run config exactly as `python -m softgrasp run <overrides>` composes it."""
    return compose_config(list(overrides or []))


def circle_positions(n: int, radius: float = 200.0, start_deg: float = -90.0) -> np.ndarray:
    a = np.deg2rad(start_deg + np.arange(n) * 360.0 / n)
    return radius * np.stack([np.cos(a), np.sin(a)], axis=1)


@pytest.fixture
def unit_square() -> np.ndarray:
    return np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
