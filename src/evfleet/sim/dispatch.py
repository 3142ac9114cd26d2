"""Job-to-vehicle matching kernels: nearest-vehicle (the paper's rule) and min-cost batch assignment."""

from __future__ import annotations

import numba as nb
import numpy as np
import numpy.typing as npt

#: Cost given to a forbidden (too far) pair in the batch matrix; above any sum of real costs, so the
#: matching first maximises the number of allowed pairs, then minimises their total cost.
FORBIDDEN_COST = 1e12


@nb.njit(cache=True)
def linear_sum_assignment(cost: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    """Min-cost assignment of rows to columns of a finite cost matrix (shortest augmenting paths).

    The algorithm of `scipy.optimize.linear_sum_assignment` (Crouse 2016, "On implementing 2D
    rectangular assignment algorithms", IEEE TAES 52(4)), compiled so the engine can call it every tick.

    Args:
        cost: shape (nr, nc), finite.

    Returns:
        col_of_row: shape (nr,), the column assigned to each row, or -1 where nr > nc leaves it unassigned.

    >>> import numpy as np
    >>> linear_sum_assignment(np.array([[4.0, 1.0, 3.0], [2.0, 0.0, 5.0], [3.0, 2.0, 2.0]])).tolist()
    [1, 0, 2]
    """
    nr0, nc0 = cost.shape
    transpose = nr0 > nc0
    c = cost.T.copy() if transpose else cost
    nr, nc = c.shape
    u = np.zeros(nr)
    v = np.zeros(nc)
    spc = np.empty(nc)
    path = np.full(nc, -1, np.int64)
    col4row = np.full(nr, -1, np.int64)
    row4col = np.full(nc, -1, np.int64)
    sr = np.zeros(nr, np.bool_)
    sc = np.zeros(nc, np.bool_)
    remaining = np.empty(nc, np.int64)
    for cur in range(nr):
        sr[:] = False
        sc[:] = False
        spc[:] = np.inf
        num_rem = nc
        for it in range(nc):
            remaining[it] = nc - it - 1
        min_val = 0.0
        i = cur
        sink = -1
        while sink == -1:
            index = -1
            lowest = np.inf
            sr[i] = True
            for it in range(num_rem):
                j = remaining[it]
                r = min_val + c[i, j] - u[i] - v[j]
                if r < spc[j]:
                    path[j] = i
                    spc[j] = r
                if spc[j] < lowest or (spc[j] == lowest and row4col[j] == -1):
                    lowest = spc[j]
                    index = it
            min_val = lowest
            j = remaining[index]
            if row4col[j] == -1:
                sink = j
            else:
                i = row4col[j]
            sc[j] = True
            num_rem -= 1
            remaining[index] = remaining[num_rem]
        u[cur] += min_val
        for i in range(nr):
            if sr[i] and i != cur:
                u[i] += min_val - spc[col4row[i]]
        for j in range(nc):
            if sc[j]:
                v[j] -= min_val - spc[j]
        j = sink
        while True:
            i = path[j]
            row4col[j] = i
            tmp = col4row[i]
            col4row[i] = j
            j = tmp
            if i == cur:
                break
    if not transpose:
        return col4row
    out = np.full(nr0, -1, np.int64)
    for jj in range(nr):
        out[col4row[jj]] = jj
    return out


@nb.njit(cache=True)
def nearest_vehicle(
    cost_row: npt.NDArray[np.float64], avail: npt.NDArray[np.int64], taken: npt.NDArray[np.bool_], max_cost: float
) -> int:
    """Position in `avail` of the cheapest untaken vehicle with cost <= max_cost (-1 if none).

    Ties go to the earlier position (vehicles are listed in index order, so the lower index wins).

    Args:
        cost_row: cost of each listed vehicle, shape (k,).
        avail: vehicle indices, shape (k,) (only used for the shape).
        taken: already matched, shape (k,).
        max_cost: the bound, e.g. the maximum pickup time, s.
    """
    best = -1
    best_c = np.inf
    for i in range(avail.shape[0]):
        if taken[i]:
            continue
        ci = cost_row[i]
        if ci <= max_cost and ci < best_c:
            best_c = ci
            best = i
    return best
