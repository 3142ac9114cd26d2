"""Fits on the real NYC and Chicago files: complete zone sets, every pair sampleable, positive, finite."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from evfleet.cli.traffic_cmd import city_zones
from evfleet.config import TrafficConfig
from evfleet.traffic import DisconnectedZonesWarning, KdeTravelModel, fit_travel_model
from evfleet.traffic.evaluate import evaluate_model
from evfleet.traffic.model import CITY_FALLBACK


def _all_pairs_draws(model: KdeTravelModel, reps: int) -> tuple[np.ndarray, np.ndarray]:
    """Draw every ordered pair in every bucket `reps` times."""
    n, nb = model.n_zones, model.n_buckets
    o = np.repeat(model.zone_ids, n)
    d = np.tile(model.zone_ids, n)
    oo = np.tile(o, nb * reps)
    dd = np.tile(d, nb * reps)
    bb = np.tile(np.repeat(np.arange(nb), n * n), reps)
    return model.sample_buckets(oo, dd, bb, np.random.default_rng(0))


def _check_complete(model: KdeTravelModel, n: int) -> None:
    assert model.n_zones == n
    assert model.expected_duration_s.shape == (model.n_buckets, n, n)
    for arr in (model.expected_duration_s, model.expected_distance_km):
        assert np.all(np.isfinite(arr)) and np.all(arr > 0)
    dur, dist = _all_pairs_draws(model, 2)
    assert dur.size == 2 * model.n_buckets * n * n
    assert np.all(np.isfinite(dur)) and np.all(dur > 0)
    assert np.all(np.isfinite(dist)) and np.all(dist > 0)


def test_nyc_green_fit_is_complete_265_by_265(nyc_green_2024_01: pa.Table, shared_data: Path) -> None:
    """NYC green 2024-01 gives a 265x265 model; 264/265 (no trips, no centroid) use the city-wide fallback."""
    ids, lonlat = city_zones("nyc", [shared_data])
    with pytest.warns(DisconnectedZonesWarning, match=r"264, 265\]"):
        model, report = fit_travel_model(nyc_green_2024_01, ids, TrafficConfig(), zone_lonlat=lonlat)
    _check_complete(model, 265)
    assert {264, 265} <= set(report.zones_without_trips)
    i264 = int(model.zone_index([264])[0])
    assert model.pair_kind[i264, 0] == CITY_FALLBACK
    kinds = np.bincount(model.pair_kind.ravel(), minlength=6)
    assert kinds.sum() == 265 * 265
    assert report.n_pairs_observed > 1000 and report.n_pairs_composed > 10_000
    assert 0.5 < report.path_scale[0] < 1.0  # composed leg sums overstate direct trips


def test_chicago_day_fit_is_complete_77_by_77(chicago_2022_03_01: pa.Table, shared_data: Path) -> None:
    """The Chicago 2022-03-01 day gives a 77x77 model with every pair sampleable, positive and finite."""
    ids, lonlat = city_zones("chicago", [shared_data])
    assert np.isfinite(lonlat).all()
    with pytest.warns(DisconnectedZonesWarning):
        model, report = fit_travel_model(chicago_2022_03_01, ids, TrafficConfig(), zone_lonlat=lonlat)
    _check_complete(model, 77)
    assert report.n_pairs_city_fallback == 0  # every zone has a centroid to stand in by


def test_nyc_green_quality_on_held_out_july(nyc_green_2024_01: pa.Table, nyc_green_2024_07: pa.Table) -> None:
    """Fitted on January and evaluated on July, the median per-pair duration KS (pairs >= 30 trips) is < 0.15."""
    with pytest.warns(DisconnectedZonesWarning):
        model, _ = fit_travel_model(nyc_green_2024_01, np.arange(1, 266), TrafficConfig())
    rep, pairs = evaluate_model(model, nyc_green_2024_07, n_plot_pairs=3)
    assert rep.n_pairs_evaluated > 100
    assert rep.ks_duration_median is not None and rep.ks_duration_median < 0.15
    assert rep.mape_expected_duration is not None and rep.mape_expected_duration < 0.15
    assert rep.coverage > 0.85
    assert len(pairs) == 3 and pairs[0].observed_s.size >= pairs[1].observed_s.size
