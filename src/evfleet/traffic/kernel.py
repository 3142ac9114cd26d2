"""Numba kernels of the travel model: time buckets and (duration, distance) draws for compiled engines.

A fitted model is a set of *distributions*, each a 2-D Gaussian kernel density estimate in log space:
support points `(log duration_s, log distance_km)` plus one lower-triangular bandwidth factor `L` and a
log shift. A draw picks a support point uniformly, adds `L @ z` (z standard normal) and the shift, and
exponentiates, so every draw is positive and finite.

Each (bucket, origin, destination) cell of `entry` says how that pair is sampled:

- `entry >= 0`: the index of its distribution (observed pair, intra-zone or documented fallback);
- `entry == PATH`: composed, the sum of leg draws along the least-expected-time path of observed
  pairs (`next_hop[b, cur, dest]` is the next zone on it), times `path_scale`;
- `entry == ALIAS`: no path exists; drawn as the pair `(alias[o], alias[d])` of nearest connected
  zones, which is itself direct or composed.

The numpy API (`KdeTravelModel.sample`) runs `sample_many` below, so both paths use one algorithm.
"""

from __future__ import annotations

from typing import NamedTuple

import numba as nb
import numpy as np
import numpy.typing as npt

from evfleet.rng import next_below, next_normal

#: `entry` code of a pair composed along its forward least-expected-time path.
PATH = -1
#: `entry` code of a pair drawn as the pair of its zones' stand-ins `alias[o], alias[d]`.
ALIAS = -2

SECONDS_PER_DAY = 86_400
SECONDS_PER_HOUR = 3_600
DAYS_PER_YEAR = 365


class TravelKernel(NamedTuple):
    """Plain arrays of a fitted model, passed to numba nopython code.

    Attributes:
        n_zones: number of zones n.
        n_buckets: number of time buckets (n_seasons * n_daytypes * n_tod).
        n_tod: number of time-of-day buckets.
        n_daytypes: 2 when weekday/weekend are split, else 1.
        n_seasons: 4 when seasons are split, else 1.
        start_day_of_year: day of year (0 = Jan 1) of sim time 0, used only when n_seasons > 1.
        tod_of_hour: int64[24], time-of-day bucket of each hour.
        season_of_day: int64[365], season of each day of a (non-leap) year.
        expected_duration_s: float64[n_buckets, n, n], mean of the draws.
        expected_distance_km: float64[n_buckets, n, n], mean of the draws.
        entry: int32[n_buckets, n, n], distribution index, PATH or ALIAS.
        next_hop: int32[n_buckets, n, n], next zone index on the least-expected-time path (-1: none).
        alias: int32[n], zone index standing in for each zone in ALIAS pairs (itself when connected).
        path_scale: float64[2], factors on the (duration, distance) leg sums of composed pairs.
        dist_start: int64[n_dists], first support row of each distribution.
        dist_len: int64[n_dists], number of support rows of each distribution (> 0).
        dist_chol: float64[n_dists, 3], bandwidth factor (l11, l21, l22) in log space.
        dist_shift: float64[n_dists, 2], log shift of (duration, distance).
        support: float64[n_support, 2], (log duration_s, log distance_km) support points.
    """

    n_zones: int
    n_buckets: int
    n_tod: int
    n_daytypes: int
    n_seasons: int
    start_day_of_year: int
    tod_of_hour: npt.NDArray[np.int64]
    season_of_day: npt.NDArray[np.int64]
    expected_duration_s: npt.NDArray[np.float64]
    expected_distance_km: npt.NDArray[np.float64]
    entry: npt.NDArray[np.int32]
    next_hop: npt.NDArray[np.int32]
    alias: npt.NDArray[np.int32]
    path_scale: npt.NDArray[np.float64]
    dist_start: npt.NDArray[np.int64]
    dist_len: npt.NDArray[np.int64]
    dist_chol: npt.NDArray[np.float64]
    dist_shift: npt.NDArray[np.float64]
    support: npt.NDArray[np.float64]


@nb.njit(cache=True)
def time_bucket(k: TravelKernel, t_s: float, start_weekday: int) -> int:
    """Time bucket of sim time `t_s` (s since midnight of a day with weekday `start_weekday`, 0 = Monday).

    Weekend = Saturday and Sunday. Seasons (when fitted) count days from `k.start_day_of_year` on a
    365-day year.
    """
    day = int(t_s // SECONDS_PER_DAY)
    hour = int((t_s - day * SECONDS_PER_DAY) // SECONDS_PER_HOUR)
    hour = min(max(hour, 0), 23)
    tod = k.tod_of_hour[hour]
    daytype = 0
    if k.n_daytypes == 2 and (start_weekday + day) % 7 >= 5:
        daytype = 1
    season = 0
    if k.n_seasons > 1:
        season = k.season_of_day[(k.start_day_of_year + day) % DAYS_PER_YEAR]
    return int((season * k.n_daytypes + daytype) * k.n_tod + tod)


@nb.njit(cache=True)
def draw_distribution(k: TravelKernel, d: int, rng_state: npt.NDArray[np.uint64]) -> tuple[float, float]:
    """One (duration_s, distance_km) draw from distribution `d` (a log-space Gaussian KDE)."""
    i = k.dist_start[d] + next_below(rng_state, k.dist_len[d])
    z1 = next_normal(rng_state)
    z2 = next_normal(rng_state)
    log_dur = k.support[i, 0] + k.dist_shift[d, 0] + k.dist_chol[d, 0] * z1
    log_dist = k.support[i, 1] + k.dist_shift[d, 1] + k.dist_chol[d, 1] * z1 + k.dist_chol[d, 2] * z2
    return np.exp(log_dur), np.exp(log_dist)


@nb.njit(cache=True)
def sample_travel(
    k: TravelKernel, oi: int, di: int, b: int, rng_state: npt.NDArray[np.uint64]
) -> tuple[float, float]:
    """Draw (duration_s, distance_km) from zone index `oi` to `di` in bucket `b`; always positive, finite.

    Composed pairs return the sum of one draw per leg of their least-expected-time path, times
    `k.path_scale` (see `evfleet.traffic.fit`); ALIAS pairs
    draw as the pair of their zones' stand-ins.
    """
    e = k.entry[b, oi, di]
    if e == ALIAS:
        oi = k.alias[oi]
        di = k.alias[di]
        e = k.entry[b, oi, di]
    if e >= 0:
        return draw_distribution(k, e, rng_state)
    cur, dst = oi, di
    dur = 0.0
    dist = 0.0
    for _ in range(k.n_zones):
        if cur == dst:
            break
        nxt = k.next_hop[b, cur, dst]
        a, c = draw_distribution(k, k.entry[b, cur, nxt], rng_state)
        dur += a
        dist += c
        cur = nxt
    return dur * k.path_scale[0], dist * k.path_scale[1]


@nb.njit(cache=True)
def buckets_many(k: TravelKernel, times_s: npt.NDArray[np.float64], start_weekday: int) -> npt.NDArray[np.int64]:
    """`time_bucket` over an array of sim times."""
    out = np.empty(times_s.shape[0], dtype=np.int64)
    for j in range(times_s.shape[0]):
        out[j] = time_bucket(k, times_s[j], start_weekday)
    return out


@nb.njit(cache=True)
def sample_many(
    k: TravelKernel,
    oi: npt.NDArray[np.int64],
    di: npt.NDArray[np.int64],
    b: npt.NDArray[np.int64],
    rng_state: npt.NDArray[np.uint64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """`sample_travel` over arrays of zone indices and buckets, in order, from one xoshiro state."""
    n = oi.shape[0]
    dur = np.empty(n, dtype=np.float64)
    dist = np.empty(n, dtype=np.float64)
    for j in range(n):
        dur[j], dist[j] = sample_travel(k, oi[j], di[j], b[j], rng_state)
    return dur, dist


@nb.njit(cache=True)
def path_sums(
    edge_value: npt.NDArray[np.float64], next_hop: npt.NDArray[np.int32]
) -> npt.NDArray[np.float64]:
    """Sum of `edge_value[cur, nxt]` along next-hop paths, for every (origin, dest); NaN if no path.

    Args:
        edge_value: float64[n, n], value of each observed leg.
        next_hop: int32[n, n], next zone on the path from row to column (-1: none).
    """
    n = edge_value.shape[0]
    out = np.full((n, n), np.nan)
    for o in range(n):
        for d in range(n):
            if o == d or next_hop[o, d] < 0:
                continue
            cur = o
            acc = 0.0
            for _ in range(n):
                if cur == d:
                    break
                nxt = next_hop[cur, d]
                acc += edge_value[cur, nxt]
                cur = nxt
            out[o, d] = acc
    return out
