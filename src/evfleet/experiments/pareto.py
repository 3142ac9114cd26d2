"""Pareto-front maths of sweeps and searches: which points are non-dominated, and what dominates a point."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from evfleet.arrays import B8


def pareto_mask(values: npt.ArrayLike, maximize: Sequence[bool]) -> B8:
    """Which rows are non-dominated (the Pareto front); rows with a NaN are never on it.

    Row a dominates row b when a is at least as good in every objective and strictly better in one.

    Args:
        values: shape (n_points, n_objectives).
        maximize: per objective, True when larger is better.

    >>> pareto_mask([[1.0, 1.0], [2.0, 0.5], [0.5, 0.5]], [True, True]).tolist()
    [True, True, False]
    """
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != len(maximize):
        raise ValueError(f"values must have shape (n, {len(maximize)}), got {v.shape}")
    sign = np.where(np.asarray(maximize, dtype=bool), 1.0, -1.0)
    g = v * sign  # larger is better in every column
    ok: B8 = np.asarray(~np.isnan(g).any(axis=1), dtype=bool)
    front = ok.copy()
    idx = np.flatnonzero(ok)
    for i in idx:
        others = g[idx]
        dominated = np.all(others >= g[i], axis=1) & np.any(others > g[i], axis=1)
        if dominated.any():
            front[i] = False
    return front


def dominated_by(point: npt.ArrayLike, values: npt.ArrayLike, maximize: Sequence[bool]) -> B8:
    """Which rows of `values` dominate `point` (same conventions as `pareto_mask`)."""
    sign = np.where(np.asarray(maximize, dtype=bool), 1.0, -1.0)
    p = np.asarray(point, dtype=np.float64) * sign
    g = np.asarray(values, dtype=np.float64).reshape(-1, len(maximize)) * sign
    return np.all(g >= p, axis=1) & np.any(g > p, axis=1)


__all__ = ["dominated_by", "pareto_mask"]
