"""HiGHS models that the LP policies keep from plan to plan (hot starts), through highspy."""

from __future__ import annotations

import highspy
import numpy as np
import numpy.typing as npt
import scipy.sparse as sp

from evfleet.arrays import F64, I64


def highs_model(a: sp.csc_matrix, n_eq: int) -> highspy.Highs:
    """A quiet HiGHS model over x >= 0 with rows `a`: the first n_eq rows = 0, the others <= 0, no costs yet.

    The LP policies keep one model from plan to plan and change its costs, bounds and right-hand sides, so
    HiGHS starts each plan from the previous basis (a hot start).
    """
    m, n = a.shape
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n, m
    lp.col_cost_ = np.zeros(n)
    lp.col_lower_ = np.zeros(n)
    lp.col_upper_ = np.full(n, highspy.kHighsInf)
    lp.row_lower_ = np.concatenate([np.zeros(n_eq), np.full(m - n_eq, -highspy.kHighsInf)])
    lp.row_upper_ = np.zeros(m)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = a.indptr
    lp.a_matrix_.index_ = a.indices
    lp.a_matrix_.value_ = a.data
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.passModel(lp)
    return h


def highs_solution(h: highspy.Highs) -> F64 | None:
    """Solve the model; its optimal x, or None when HiGHS finds no optimum."""
    h.run()
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    return np.asarray(h.getSolution().col_value)


def highs_basis(h: highspy.Highs) -> I64:
    """The model's basis (column then row statuses, `HighsBasisStatus` values); empty before a solve.

    The next plan's hot start begins from it, and in a degenerate LP another start can end at another
    optimum, so a resumed policy needs it to plan exactly as the uninterrupted one.
    """
    b = h.getBasis()
    if not b.valid:
        return np.zeros(0, np.int64)
    return np.array([int(x) for x in (*b.col_status, *b.row_status)], np.int64)


def set_highs_basis(h: highspy.Highs, status: npt.ArrayLike) -> None:
    """Start the model's next solve from a basis `highs_basis` saved (nothing for an empty one)."""
    status = np.asarray(status, np.int64)
    if status.size == 0:
        return
    n = h.getNumCol()
    b = highspy.HighsBasis()
    b.col_status = [highspy.HighsBasisStatus(int(x)) for x in status[:n]]
    b.row_status = [highspy.HighsBasisStatus(int(x)) for x in status[n:]]
    b.valid = True
    h.setBasis(b)
