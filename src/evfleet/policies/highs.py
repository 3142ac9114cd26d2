"""HiGHS models that the LP policies keep from plan to plan (hot starts), through highspy."""

from __future__ import annotations

import highspy
import numpy as np
import scipy.sparse as sp

from evfleet.arrays import F64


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
