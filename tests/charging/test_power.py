"""Power allocation under station and grid limits (proportional and FIFO sharing), and the headroom profile."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evfleet.charging import SharingRule, allocate_kw, headroom_factor


def test_station_limit_below_ports_gives_exactly_the_limit() -> None:
    """Three 50-kW requests at a 70-kW station get 70/3 kW each (proportional): exactly the limit."""
    x = allocate_kw(np.full(3, 50.0), np.zeros(3, np.int64), np.array([70.0]), np.inf, SharingRule.PROPORTIONAL,
                    np.arange(3))
    np.testing.assert_allclose(x, 70.0 / 3.0, rtol=1e-15)
    assert x.sum() == pytest.approx(70.0, abs=1e-12)


def test_grid_limit_scales_after_station_limits() -> None:
    """A binding grid limit scales every station-feasible allocation by the same factor, meeting it exactly."""
    req = np.array([50.0, 50.0, 30.0])
    x = allocate_kw(req, np.array([0, 0, 1]), np.array([60.0, 100.0]), 45.0, SharingRule.PROPORTIONAL, np.arange(3))
    np.testing.assert_allclose(x, np.array([30.0, 30.0, 30.0]) * 45.0 / 90.0)
    assert x.sum() == pytest.approx(45.0)


def test_fifo_serves_earliest_plugged_first() -> None:
    """FIFO gives each request, in plug-in order, what is left of the station and grid headroom."""
    x = allocate_kw(np.array([50.0, 50.0, 50.0]), np.zeros(3, np.int64), np.array([80.0]), np.inf,
                    SharingRule.FIFO, np.array([2, 0, 1]))
    assert x.tolist() == [0.0, 50.0, 30.0]


@settings(max_examples=200, deadline=None)
@given(req=st.lists(st.floats(0.0, 200.0), min_size=1, max_size=12), m=st.integers(1, 4),
       grid=st.one_of(st.just(np.inf), st.floats(1.0, 500.0)), rule=st.sampled_from([0, 1]), seed=st.integers(0, 99))
def test_allocation_never_exceeds_requests_or_limits(req: list[float], m: int, grid: float, rule: int,
                                                     seed: int) -> None:
    """Allocations lie in [0, request], and per-station and fleet totals stay within their limits."""
    rng = np.random.default_rng(seed)
    r = np.array(req)
    sof = rng.integers(0, m, r.size).astype(np.int64)
    lim = rng.uniform(1.0, 300.0, m)
    x = allocate_kw(r, sof, lim, grid, rule, rng.permutation(r.size).astype(np.int64))
    assert (x >= 0).all() and (x <= r + 1e-9).all()
    for s in range(m):
        assert x[sof == s].sum() <= lim[s] * (1 + 1e-12) + 1e-9
    assert x.sum() <= grid * (1 + 1e-12) + 1e-9
    if rule == 0 and np.isinf(grid):
        for s in range(m):
            tot = r[sof == s].sum()
            assert x[sof == s].sum() == pytest.approx(min(tot, lim[s]), rel=1e-12, abs=1e-12)


def test_headroom_profile() -> None:
    """The daily profile factor is the one of the interval containing the time of day (1 without a profile)."""
    h, f = np.array([0.0, 17.0, 21.0]), np.array([1.0, 0.5, 0.8])
    assert headroom_factor(h, f, 16.99 * 3600) == 1.0
    assert headroom_factor(h, f, 86_400 + 17 * 3600) == 0.5
    assert headroom_factor(h, f, 23 * 3600) == 0.8
    assert headroom_factor(np.zeros(0), np.zeros(0), 5.0) == 1.0
