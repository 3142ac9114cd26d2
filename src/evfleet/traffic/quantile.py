"""High quantiles of the travel model's leg distance, for range safety (dispatch and charge decisions).

The expected distance of a leg is its mean; a vehicle that keeps only the mean plus a small reserve
strands whenever a drawn leg is longer than average by more than the reserve. A range check on a high
quantile (e.g. the 95th) of the distance distribution of each (time bucket, origin, destination) cell
covers all but that share of draws. The quantile is estimated from `n_draws` draws per cell with the
model's own sampler (`evfleet.traffic.kernel.sample_travel`), on a random stream of its own so the
simulation's traffic draws are unchanged.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import numpy.typing as npt

from evfleet.arrays import B8, F64, U64
from evfleet.traffic.kernel import TravelKernel, sample_travel


@nb.njit(cache=True)
def _quantiles(k: TravelKernel, q: float, n_draws: int, rng: U64, max_s: float,
               always: B8, out: F64) -> None:
    x = np.empty(n_draws)
    r = min(n_draws - 1, max(0, int(np.ceil(q * n_draws)) - 1))
    for b in range(k.n_buckets):
        for o in range(k.n_zones):
            for d in range(k.n_zones):
                out[b, o, d] = k.expected_distance_km[b, o, d]
                if k.expected_duration_s[b, o, d] > max_s and not always[d]:
                    continue
                for i in range(n_draws):
                    x[i] = sample_travel(k, o, d, b, rng)[1]
                x.sort()
                out[b, o, d] = x[r]


def distance_quantile_km(k: TravelKernel, q: float, rng: U64, *, max_s: float = np.inf,
                         to_zones: npt.ArrayLike = (), n_draws: int = 100) -> F64:
    """The q-quantile of the drawn leg distance per cell, km, shape (n_buckets, n_zones, n_zones).

    Empirical quantile (the ceil(q n)-th smallest of n draws), never below the cell's expected distance
    (so a range check on it is never looser than one on the mean). Only cells a range check can meet are
    drawn: expected time <= `max_s` (pickup and repositioning legs) or destination in `to_zones` (drives to
    a station); the others keep the expected distance.

    Args:
        k: the travel kernel.
        q: quantile in (0, 1), e.g. 0.95.
        rng: xoshiro state of a dedicated stream (advanced in place).
        max_s: draw cells whose expected duration is at most this, s.
        to_zones: zone indices whose incoming cells are always drawn.
        n_draws: draws per cell.
    """
    if not 0.0 < q < 1.0:
        raise ValueError(f"quantile must be in (0, 1), got {q}")
    always = np.zeros(k.n_zones, np.bool_)
    always[np.asarray(to_zones, dtype=np.int64)] = True
    out = np.empty_like(k.expected_distance_km)
    _quantiles(k, float(q), int(n_draws), rng, float(max_s), always, out)
    return np.maximum(out, k.expected_distance_km)
