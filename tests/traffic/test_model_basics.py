"""Core rules of the KDE travel model: recovery, conditioning, paths, persistence, determinism."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from traffic_tables import canonical

from evfleet.config import TrafficConfig
from evfleet.errors import DataError, ModelFileError
from evfleet.rng import kernel_state, stream
from evfleet.traffic import (
    DisconnectedZonesWarning,
    FitReport,
    KdeTravelModel,
    TravelModel,
    fit_travel_model,
    load_travel_model,
    sample_travel,
    time_bucket,
)
from evfleet.traffic.model import COMPOSED, NEIGHBOUR_PROXY, OBSERVED

MONDAY_2024_01_01 = 1704067200  # 2024-01-01 00:00 (a Monday), naive seconds since 1970-01-01


def _times(rng: np.random.Generator, n: int, hours: tuple[int, int] = (0, 24), days: int = 5) -> np.ndarray:
    """Pickup times on weekdays (Mon..Fri of 2024-01-01's week) within the given hours."""
    day = rng.integers(0, days, n)
    sec = rng.integers(hours[0] * 3600, hours[1] * 3600, n)
    return MONDAY_2024_01_01 + day * 86400 + sec


def _fit(table: Any, zones: list[int], **kw: Any) -> tuple[KdeTravelModel, FitReport]:
    """Fit with the connectivity warning silenced (tests that check it use fit_travel_model directly)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DisconnectedZonesWarning)
        return fit_travel_model(table, zones, TrafficConfig(**kw))


def test_recovers_known_lognormal_mean_and_quantiles() -> None:
    """A pair with log-normal durations and distances is sampled with its mean and quartiles within 5 %."""
    rng = np.random.default_rng(1)
    n = 4000
    dur = rng.lognormal(np.log(900.0), 0.3, n)
    dist = rng.lognormal(np.log(5.0), 0.2, n)
    table = canonical(_times(rng, n), np.full(n, 1), np.full(n, 2), dur, dist)
    model, report = _fit(table, [1, 2], split_weekend=False, tod_bucket_hours=(0,), max_support_per_pair=4000)
    assert report.n_pairs_observed == 1
    s_dur, s_dist = model.sample(np.full(200_000, 1), np.full(200_000, 2), np.zeros(200_000), rng)
    for got, want in ((s_dur, dur), (s_dist, dist)):
        assert abs(got.mean() / want.mean() - 1) < 0.05
        for q in (0.1, 0.25, 0.5, 0.75, 0.9):
            assert abs(np.quantile(got, q) / np.quantile(want, q) - 1) < 0.05
    e_dur, e_dist = model.expected(1, 2, 0)
    assert abs(e_dur / s_dur.mean() - 1) < 0.01 and abs(e_dist / s_dist.mean() - 1) < 0.01


def test_recovers_bimodal_distribution_not_just_mean() -> None:
    """A bimodal duration (two routes) keeps both modes: few draws fall near the mean, as in the data."""
    rng = np.random.default_rng(2)
    n = 3000
    fast = rng.random(n) < 0.5
    dur = np.where(fast, rng.lognormal(np.log(600), 0.05, n), rng.lognormal(np.log(1800), 0.05, n))
    dist = np.full(n, 8.0) * rng.lognormal(0, 0.05, n)
    table = canonical(_times(rng, n), np.full(n, 3), np.full(n, 4), dur, dist)
    model, _ = _fit(table, [3, 4], split_weekend=False, tod_bucket_hours=(0,), max_support_per_pair=3000)
    s_dur, _ = model.sample(np.full(50_000, 3), np.full(50_000, 4), np.zeros(50_000), rng)
    near_mean = np.mean(np.abs(s_dur - 1200) < 200)
    assert near_mean < 0.05
    assert abs(np.mean(s_dur < 1200) - 0.5) < 0.03


def test_conditioning_separates_rush_hour_from_night() -> None:
    """Rush-hour trips (twice as slow as night trips) are sampled slower in the rush-hour bucket."""
    rng = np.random.default_rng(3)
    n = 2000
    night_t = _times(rng, n, (0, 6))
    rush_t = _times(rng, n, (16, 20))
    dist = rng.lognormal(np.log(6.0), 0.1, 2 * n)
    speed = np.r_[np.full(n, 40.0), np.full(n, 20.0)] * rng.lognormal(0, 0.1, 2 * n)
    dur = dist / speed * 3600
    table = canonical(np.r_[night_t, rush_t], np.full(2 * n, 5), np.full(2 * n, 6), dur, dist)
    model, report = _fit(table, [5, 6])
    assert report.n_cells_own_bucket >= 2
    night_b = int(model.bucket_of([2 * 3600])[0])
    rush_b = int(model.bucket_of([17 * 3600])[0])
    assert night_b != rush_b
    e_night = model.expected(5, 6, night_b)[0]
    e_rush = model.expected(5, 6, rush_b)[0]
    assert 1.8 < e_rush / e_night < 2.2
    s_night, _ = model.sample(np.full(20_000, 5), np.full(20_000, 6), np.full(20_000, 2 * 3600), rng)
    s_rush, _ = model.sample(np.full(20_000, 5), np.full(20_000, 6), np.full(20_000, 17 * 3600), rng)
    assert np.median(s_rush) / np.median(s_night) > 1.8
    obs_night = np.median(dur[:n])
    assert abs(np.median(s_night) / obs_night - 1) < 0.05


def test_thin_bucket_uses_pooled_distribution_shifted_by_city_bucket_effect() -> None:
    """A pair with no trips in a bucket is sampled from its pooled trips scaled by the city-wide bucket effect."""
    rng = np.random.default_rng(4)
    n = 1500
    # Pair 1->2 is seen at night and at rush hour; pair 3->4 only at night. City-wide, rush hour is 2x slower.
    t12 = np.r_[_times(rng, n, (0, 6)), _times(rng, n, (16, 20))]
    d12 = np.r_[np.full(n, 600.0), np.full(n, 1200.0)] * rng.lognormal(0, 0.05, 2 * n)
    t34 = _times(rng, n, (0, 6))
    d34 = np.full(n, 300.0) * rng.lognormal(0, 0.05, n)
    table = canonical(
        np.r_[t12, t34], np.r_[np.full(2 * n, 1), np.full(n, 3)], np.r_[np.full(2 * n, 2), np.full(n, 4)],
        np.r_[d12, d34], np.full(3 * n, 3.0),
    )
    model, _ = _fit(table, [1, 2, 3, 4], split_weekend=False)
    rush_b = int(model.bucket_of([17 * 3600])[0])
    night_b = int(model.bucket_of([2 * 3600])[0])
    ratio = model.expected(3, 4, rush_b)[0] / model.expected(3, 4, night_b)[0]
    assert 1.3 < ratio < 2.0  # half the city's trips are 2x slower at rush hour (log effect ~ ln 2 / ... )


def _chain_table(rng: np.random.Generator) -> tuple[object, dict[tuple[int, int], float]]:
    """A hand-built graph: 1->2->3 is fast, 1->4->3 is slow, 1->3 is never observed."""
    legs = {(1, 2): 300.0, (2, 3): 400.0, (1, 4): 200.0, (4, 3): 900.0}
    n = 400
    t, o, d, dur, dist = [], [], [], [], []
    for (a, b), mean_s in legs.items():
        t.append(_times(rng, n))
        o.append(np.full(n, a))
        d.append(np.full(n, b))
        dur.append(mean_s * rng.lognormal(0, 0.1, n))
        dist.append(mean_s / 120.0 * rng.lognormal(0, 0.1, n))
    return canonical(*(np.concatenate(v) for v in (t, o, d, dur, dist))), legs


def test_composed_pair_uses_least_expected_time_path_and_sums_legs() -> None:
    """1->3 goes via 2 (700 s expected) rather than via 4 (1100 s), and its draws are sums of leg draws."""
    rng = np.random.default_rng(5)
    table, legs = _chain_table(rng)
    model, report = _fit(table, [1, 2, 3, 4], split_weekend=False, tod_bucket_hours=(0,))
    i1, i2, i3 = (int(v) for v in model.zone_index([1, 2, 3]))
    assert model.pair_kind[i1, i3] == COMPOSED and model.pair_kind[i1, i2] == OBSERVED
    assert int(model.next_hop[0, i1, i3]) == i2
    e13 = model.expected(1, 3, 0)
    e12 = model.expected(1, 2, 0)
    e23 = model.expected(2, 3, 0)
    assert e13[0] == pytest.approx(e12[0] + e23[0], rel=1e-12)
    assert e13[1] == pytest.approx(e12[1] + e23[1], rel=1e-12)
    # The same xoshiro stream gives the 1->3 draw equal to a 1->2 draw plus the next 2->3 draw.
    k = model.kernel()
    s_a = kernel_state(np.random.default_rng(9))
    s_b = s_a.copy()
    for _ in range(100):
        dur13, dist13 = sample_travel(k, i1, i3, 0, s_a)
        d12, x12 = sample_travel(k, i1, i2, 0, s_b)
        d23, x23 = sample_travel(k, i2, i3, 0, s_b)
        assert dur13 == d12 + d23 and dist13 == x12 + x23
    s_dur, _ = model.sample(np.full(50_000, 1), np.full(50_000, 3), np.zeros(50_000), rng)
    assert abs(s_dur.mean() / e13[0] - 1) < 0.01


def test_unobserved_pair_with_observed_reverse_draws_from_reverse() -> None:
    """3->1 is never observed but 1->3 is: 3->1 draws from 1->3's distribution (two-way streets)."""
    rng = np.random.default_rng(6)
    n = 300
    table = canonical(_times(rng, n), np.full(n, 1), np.full(n, 3), 500 * rng.lognormal(0, 0.1, n), np.full(n, 4.0))
    model, report = _fit(table, [1, 3], split_weekend=False, tod_bucket_hours=(0,))
    assert report.n_pairs_reverse == 1
    assert model.expected(3, 1, 0) == model.expected(1, 3, 0)


def test_zone_without_trips_warns_with_its_id_and_is_still_sampleable() -> None:
    """A zone nobody travelled to or from is named in a DisconnectedZonesWarning and its pairs sample finite."""
    rng = np.random.default_rng(7)
    table, _ = _chain_table(rng)
    with pytest.warns(DisconnectedZonesWarning, match=r"without any clean trip \[99\]"):
        model, report = fit_travel_model(table, [1, 2, 3, 4, 99], TrafficConfig(split_weekend=False))
    assert report.zones_without_trips == [99]
    assert 99 in report.zones_disconnected
    assert report.n_pairs_city_fallback == 2 * 4  # 99 <-> each of 1..4 (99->99 is an intra fallback)
    o = np.repeat([99, 1, 99, 99], 1000)
    d = np.repeat([1, 99, 99, 3], 1000)
    dur, dist = model.sample(o, d, np.arange(4000) * 60.0, rng)
    assert np.all(np.isfinite(dur)) and np.all(dur > 0) and np.all(np.isfinite(dist)) and np.all(dist > 0)


def test_save_load_round_trip_is_bit_identical(tmp_path: Path) -> None:
    """A saved model loads back with identical arrays, metadata and draws."""
    rng = np.random.default_rng(8)
    table, _ = _chain_table(rng)
    model, _ = _fit(table, [1, 2, 3, 4, 5])
    path = model.save(tmp_path / "m.npz")
    loaded = load_travel_model(path, expected_zone_ids=[5, 4, 3, 2, 1])
    assert loaded.equals(model) and model.equals(loaded)
    assert isinstance(loaded, TravelModel)
    o, d, t = np.repeat([1, 2, 3, 5], 50), np.tile([3, 1, 5, 4], 50), np.arange(200) * 997.0
    a = model.sample(o, d, t, stream(3, "traffic"))
    b = loaded.sample(o, d, t, stream(3, "traffic"))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_load_refuses_other_zone_set_naming_the_ids(tmp_path: Path) -> None:
    """Loading a model for a scenario with other zones raises ModelFileError listing the differing ids."""
    rng = np.random.default_rng(8)
    table, _ = _chain_table(rng)
    model, _ = _fit(table, [1, 2, 3, 4])
    path = model.save(tmp_path / "m.npz")
    with pytest.raises(ModelFileError, match=r"missing from the model: \[7\]"):
        load_travel_model(path, expected_zone_ids=[1, 2, 3, 4, 7])


def test_load_refuses_corrupt_or_foreign_files(tmp_path: Path) -> None:
    """A truncated file or an .npz without our header raises ModelFileError naming the file."""
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ModelFileError, match="bad.npz"):
        load_travel_model(bad)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    with pytest.raises(ModelFileError, match="no header"):
        load_travel_model(foreign)


def test_seeded_sampling_is_deterministic_and_matches_kernel() -> None:
    """The same seed gives the same draws; numpy sample equals sample_travel over kernel_state(rng)."""
    rng = np.random.default_rng(10)
    table, _ = _chain_table(rng)
    model, _ = _fit(table, [1, 2, 3, 4])
    o = rng.integers(1, 5, 500)
    d = rng.integers(1, 5, 500)
    t = rng.integers(0, 14 * 86400, 500)
    a = model.sample(o, d, t, np.random.default_rng(42), start_weekday=3)
    b = model.sample(o, d, t, np.random.default_rng(42), start_weekday=3)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    k = model.kernel()
    state = kernel_state(np.random.default_rng(42))
    oi, di = model.zone_index(o), model.zone_index(d)
    for j in range(500):
        bj = time_bucket(k, float(t[j]), 3)
        assert bj == model.bucket_of([t[j]], start_weekday=3)[0]
        assert sample_travel(k, int(oi[j]), int(di[j]), bj, state) == (a[0][j], a[1][j])


def test_time_bucket_weekday_weekend_and_hours() -> None:
    """Buckets follow the configured hours and Saturday/Sunday counted from start_weekday."""
    rng = np.random.default_rng(11)
    table, _ = _chain_table(rng)
    model, _ = _fit(table, [1, 2, 3, 4], tod_bucket_hours=(0, 7, 19))
    k = model.kernel()
    assert model.n_buckets == 6
    assert time_bucket(k, 6 * 3600 + 3599, 0) == 0
    assert time_bucket(k, 7 * 3600, 0) == 1
    assert time_bucket(k, 23 * 3600, 0) == 2
    assert time_bucket(k, 5 * 86400 + 8 * 3600, 0) == 4  # Saturday 08:00
    assert time_bucket(k, 8 * 3600, 5) == 4  # day 0 is a Saturday
    assert time_bucket(k, 2 * 86400 + 8 * 3600, 5) == 1  # Monday
    assert model.bucket_labels[4] == "weekend 07-19h"


def test_unknown_zone_in_sample_raises_naming_it() -> None:
    """Sampling a zone id outside the model's zone set raises DataError naming the id."""
    rng = np.random.default_rng(12)
    table, _ = _chain_table(rng)
    model, _ = _fit(table, [1, 2, 3, 4])
    with pytest.raises(DataError, match=r"\[42\]"):
        model.sample([1, 42], [2, 3], [0, 0], rng)


def test_cleaning_counts_dropped_trips_by_reason() -> None:
    """Impossible durations, distances and speeds are dropped and counted, and unknown zones named."""
    rng = np.random.default_rng(13)
    table, _ = _chain_table(rng)
    n0 = table.num_rows
    extra = canonical(
        np.full(5, MONDAY_2024_01_01),
        [1, 1, 1, 1, 77],
        [2, 2, 2, 2, 2],
        [5.0, 600.0, 600.0, np.nan, 600.0],  # too short, ok, ok (too fast), nan, unknown zone
        [1.0, 0.0, 100.0, 1.0, 1.0],  # ok, zero distance, 600 km/h
    )
    import pyarrow as pa

    with pytest.warns(UserWarning, match=r"outside the zone set: \[77\]"):
        _, report = fit_travel_model(pa.concat_tables([table, extra]), [1, 2, 3, 4], TrafficConfig())
    assert report.n_trips_in == n0 + 5
    assert (report.dropped_nonfinite, report.dropped_unknown_zone) == (1, 1)
    assert (report.dropped_duration, report.dropped_distance, report.dropped_speed) == (1, 1, 1)
    assert report.n_trips_used == n0


def test_model_satisfies_protocol_and_kernel_fields() -> None:
    """The model is a TravelModel and its kernel carries the guaranteed fields with their shapes."""
    rng = np.random.default_rng(14)
    table, _ = _chain_table(rng)
    model, _ = _fit(table, [1, 2, 3, 4])
    assert isinstance(model, KdeTravelModel) and isinstance(model, TravelModel)
    k = model.kernel()
    assert (k.n_zones, k.n_buckets) == (4, model.n_buckets)
    for arr in (k.expected_duration_s, k.expected_distance_km):
        assert arr.dtype == np.float64 and arr.shape == (k.n_buckets, 4, 4)
        assert np.all(np.isfinite(arr)) and np.all(arr > 0)


def _line_city(rng: np.random.Generator, n_zones: int = 14, reach: int = 2, per_pair: int = 60) -> Any:
    """Zones on a line 1 km apart; trips only between zones at most `reach` apart; 120 s + 60 s/km."""
    t, o, d, dur, dist = [], [], [], [], []
    for a in range(1, n_zones + 1):
        for b in range(1, n_zones + 1):
            if a != b and abs(a - b) <= reach:
                km = float(abs(a - b))
                t.append(_times(rng, per_pair))
                o.append(np.full(per_pair, a))
                d.append(np.full(per_pair, b))
                dur.append((120.0 + 60.0 * km) * rng.lognormal(0, 0.05, per_pair))
                dist.append(km * rng.lognormal(0, 0.05, per_pair))
    return canonical(*(np.concatenate(v) for v in (t, o, d, dur, dist)))


def test_path_calibration_brings_composed_pairs_closer_to_direct_trips() -> None:
    """Leave-one-out calibration scales leg sums below 1 on a line city, and composed draws are scaled leg sums."""
    rng = np.random.default_rng(15)
    table = _line_city(rng)
    zones = list(range(1, 15))
    plain, _ = _fit(table, zones, split_weekend=False, tod_bucket_hours=(0,), calibrate_paths=False)
    model, report = _fit(table, zones, split_weekend=False, tod_bucket_hours=(0,))
    assert report.n_calibration_pairs >= 10
    assert 0.3 < report.path_scale[0] < 1.0
    assert np.array_equal(plain.path_scale, [1.0, 1.0])
    truth_s = 120.0 + 60.0 * 6  # zones 1 and 7 are 6 km apart
    i1, i7 = (int(v) for v in model.zone_index([1, 7]))
    assert model.pair_kind[i1, i7] == COMPOSED
    e_cal = model.expected(1, 7, 0)[0]
    e_plain = plain.expected(1, 7, 0)[0]
    assert abs(e_cal - truth_s) < abs(e_plain - truth_s)
    # A calibrated composed draw equals path_scale times the plain model's draw (same legs, same stream).
    k_cal, k_plain = model.kernel(), plain.kernel()
    s_a = kernel_state(np.random.default_rng(1))
    s_b = s_a.copy()
    for _ in range(50):
        a = sample_travel(k_cal, i1, i7, 0, s_a)
        b = sample_travel(k_plain, i1, i7, 0, s_b)
        assert a[0] == pytest.approx(b[0] * model.path_scale[0], rel=1e-12)
        assert a[1] == pytest.approx(b[1] * model.path_scale[1], rel=1e-12)


def test_zone_without_trips_stands_in_for_nearest_connected_zone_given_centroids() -> None:
    """With centroids, a zone without trips draws as its nearest connected zone (99 next to 3 -> 99->1 as 3->1)."""
    rng = np.random.default_rng(16)
    table, _ = _chain_table(rng)
    lonlat = [[0.0, 0.0], [0.01, 0.0], [0.02, 0.0], [0.0, 0.01], [0.021, 0.001], [np.nan, np.nan]]
    with pytest.warns(DisconnectedZonesWarning, match=r"\[99, 3\]"):
        model, report = fit_travel_model(
            table, [1, 2, 3, 4, 99, 100], TrafficConfig(split_weekend=False), zone_lonlat=lonlat
        )
    assert report.zones_proxied == [[99, 3]]
    assert report.n_pairs_city_fallback == 2 * 5  # zone 100 has no centroid: city-wide fallback
    i99, i3, i1 = (int(v) for v in model.zone_index([99, 3, 1]))
    assert model.pair_kind[i99, i1] == NEIGHBOUR_PROXY
    assert model.expected(99, 1, 0) == model.expected(3, 1, 0)
    k = model.kernel()
    s_a = kernel_state(np.random.default_rng(2))
    s_b = s_a.copy()
    assert sample_travel(k, i99, i1, 0, s_a) == sample_travel(k, i3, i1, 0, s_b)
    dur, dist = model.sample(np.full(100, 100), np.full(100, 99), np.zeros(100), rng)
    assert np.all(np.isfinite(dur) & (dur > 0) & np.isfinite(dist) & (dist > 0))


def test_kernel_noise_is_a_standard_normal_truncated_at_the_table_ends() -> None:
    """The inverse-CDF kernel noise has mean 0, variance NORMAL_VARIANCE and normal quantiles within |z| < 3."""
    from statistics import NormalDist

    import numba as nb

    from evfleet.traffic.kernel import _NORMAL_Q, NORMAL_TABLE_SIZE, NORMAL_VARIANCE, _std_normal

    @nb.njit
    def draws(state: np.ndarray, n: int) -> np.ndarray:
        out = np.empty(n)
        for i in range(n):
            out[i] = _std_normal(state)
        return out

    z = draws(kernel_state(np.random.default_rng(0)), 1_000_000)
    assert abs(z.mean()) < 0.003
    assert abs(z.var() - NORMAL_VARIANCE) < 0.005 and abs(NORMAL_VARIANCE - 1.0) < 0.001
    assert np.abs(z).max() < 4.0
    for q in (0.001, 0.025, 0.16, 0.5, 0.84, 0.975, 0.999):
        assert abs(np.quantile(z, q) - NormalDist().inv_cdf(q)) < 0.03  # sampling error ~0.01 at 0.001
    m = NORMAL_TABLE_SIZE
    for i in (1, 4, 100, m // 2, m - 1):  # interior knots are exact normal quantiles
        assert _NORMAL_Q[i] == pytest.approx(NormalDist().inv_cdf(i / m), abs=1e-12)


def test_load_refuses_inconsistent_routing_arrays(tmp_path: Path) -> None:
    """A model file whose composed pair has no next hop is refused (the kernel does no bounds checks)."""
    rng = np.random.default_rng(17)
    table, _ = _chain_table(rng)
    model, _ = _fit(table, [1, 2, 3, 4])
    path = model.save(tmp_path / "m.npz")
    with np.load(path) as z:
        arrays = {k: z[k].copy() for k in z.files}
    i1, i3 = (int(v) for v in model.zone_index([1, 3]))
    arrays["next_hop"][:, i1, i3] = -1
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    with pytest.raises(ModelFileError, match="bad.npz: composed pairs without a next hop"):
        load_travel_model(bad)
