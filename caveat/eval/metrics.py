"""Trial metrics: coverage against distance on a common grid, AUC, distances to thresholds."""

from __future__ import annotations

import math

import numpy as np

THRESHOLDS = (80.0, 90.0, 95.0)


def on_grid(distance: np.ndarray, coverage: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Coverage (%) at each grid distance: the coverage reached by then (held after the trial ends)."""
    d, c = np.asarray(distance, float), np.asarray(coverage, float)
    idx = np.searchsorted(d, grid, side="right") - 1
    return np.where(idx >= 0, c[np.clip(idx, 0, len(c) - 1)], c[0] if len(c) else 0.0)


def auc(curve: np.ndarray, grid: np.ndarray, cap: float) -> float:
    """Mean coverage (%) over distances [0, cap]: the area under the curve divided by the cap."""
    keep = grid <= cap + 1e-9
    return float(np.trapezoid(curve[keep], grid[keep]) / max(grid[keep][-1] - grid[0], 1e-9))


def distance_to(distance: np.ndarray, coverage: np.ndarray, pct: float) -> float:
    hit = np.flatnonzero(np.asarray(coverage) >= pct)
    return float(np.asarray(distance)[hit[0]]) if len(hit) else math.inf


def finite_or_none(v: float):
    return None if not math.isfinite(v) else float(v)


def fmt(x, nd: int = 1) -> str:
    """A number for a table cell with ``nd`` decimals; ``-`` for None."""
    return "-" if x is None else f"{x:.{nd}f}"
