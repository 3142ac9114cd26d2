"""load_or_fit caching, the `evfleet traffic` CLI, seasons, and use of the kernel from user numba code."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numba as nb
import numpy as np
import pyarrow as pa
import pytest
from traffic_tables import canonical

from evfleet.cli import main
from evfleet.config import TrafficConfig
from evfleet.errors import ConfigError, DataError, ModelFileError
from evfleet.rng import kernel_state
from evfleet.traffic import (
    DisconnectedZonesWarning,
    TravelKernel,
    cache_key,
    cache_path,
    fit_travel_model,
    load_or_fit,
    sample_travel,
    time_bucket,
)

MONDAY_2024_01_01 = 1704067200


def _small_table(seed: int = 0, n: int = 3000) -> pa.Table:
    rng = np.random.default_rng(seed)
    o = rng.integers(1, 6, n)
    d = rng.integers(1, 6, n)
    km = 1.0 + np.abs(o - d) * 2.0 * rng.lognormal(0, 0.1, n)
    t = MONDAY_2024_01_01 + rng.integers(0, 14 * 86400, n)
    return canonical(t, o, d, km / 25.0 * 3600 + 60, km)


def test_load_or_fit_caches_and_does_not_refit(tmp_path: Path) -> None:
    """A second load_or_fit with the same hash, settings and zones loads the cached file (no fit needed)."""
    cfg = TrafficConfig(cache_dir=str(tmp_path))
    table = _small_table()
    m1 = load_or_fit(table, [1, 2, 3, 4, 5], cfg, data_hash="abc")
    path = cache_path("abc", [1, 2, 3, 4, 5], cfg)
    assert path.is_file() and path.parent == tmp_path
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temp files left behind
    # An empty table would make a fit fail, so this only succeeds if the cache is used.
    empty = table.slice(0, 0)
    m2 = load_or_fit(empty, [5, 4, 3, 2, 1], cfg, data_hash="abc")
    assert m2.equals(m1)
    with pytest.raises(DataError, match="no trips left"):
        load_or_fit(empty, [1, 2, 3, 4, 5], cfg, data_hash="other-data")
    with pytest.raises(DataError, match="no trips left"):
        load_or_fit(empty, [1, 2, 3, 4, 5], TrafficConfig(cache_dir=str(tmp_path), fit_seed=1), data_hash="abc")


def test_load_or_fit_refits_over_a_corrupt_cache_file(tmp_path: Path) -> None:
    """An unreadable cache file is refitted and replaced, with a warning."""
    cfg = TrafficConfig(cache_dir=str(tmp_path))
    path = cache_path("h", [1, 2, 3, 4, 5], cfg)
    path.write_bytes(b"garbage")
    with pytest.warns(UserWarning, match="cached file unusable"):
        model = load_or_fit(_small_table(), [1, 2, 3, 4, 5], cfg, data_hash="h")
    assert model.n_zones == 5
    assert load_or_fit(_small_table().slice(0, 0), [1, 2, 3, 4, 5], cfg, data_hash="h").equals(model)


def test_load_or_fit_uses_model_path_and_checks_zones(tmp_path: Path) -> None:
    """With traffic.model_path set, the file is loaded and a different zone set is refused."""
    model, _ = fit_travel_model(_small_table(), [1, 2, 3, 4, 5])
    path = model.save(tmp_path / "model.npz")
    cfg = TrafficConfig(model_path=str(path))
    assert load_or_fit(None, [1, 2, 3, 4, 5], cfg, data_hash="x").equals(model)
    with pytest.raises(ModelFileError, match="zones not in the scenario: \\[5\\]"):
        load_or_fit(None, [1, 2, 3, 4], cfg, data_hash="x")


def test_traffic_config_rejects_bad_values_naming_the_field() -> None:
    """Invalid traffic settings raise ConfigError naming the field."""
    with pytest.raises(ConfigError, match="tod_bucket_hours"):
        TrafficConfig(tod_bucket_hours=(3, 10))
    with pytest.raises(ConfigError, match="min_trips_per_leg"):
        TrafficConfig(min_trips_per_leg=0)
    with pytest.raises(ConfigError, match="min_log_bandwidth"):
        TrafficConfig(min_log_bandwidth=0.0)


def test_seasonal_model_separates_winter_from_summer() -> None:
    """With split_season and data in January and July, July draws follow July trips (3x slower here)."""
    rng = np.random.default_rng(3)
    n = 1500
    jan = MONDAY_2024_01_01 + rng.integers(0, 20 * 86400, n)
    jul = 1719792000 + rng.integers(0, 20 * 86400, n)  # 2024-07-01 (a Monday)
    dur = np.r_[np.full(n, 600.0), np.full(n, 1800.0)] * rng.lognormal(0, 0.05, 2 * n)
    table = canonical(np.r_[jan, jul], np.full(2 * n, 1), np.full(2 * n, 2), dur, np.full(2 * n, 5.0))
    model, _ = fit_travel_model(table, [1, 2], TrafficConfig(split_season=True))
    assert model.n_seasons == 4 and model.n_buckets == 40
    t = np.full(5000, 10 * 3600.0)
    winter, _ = model.sample(np.full(5000, 1), np.full(5000, 2), t, rng, start_day_of_year=10)
    summer, _ = model.sample(np.full(5000, 1), np.full(5000, 2), t, rng, start_day_of_year=190)
    assert 2.7 < np.median(summer) / np.median(winter) < 3.3
    assert TrafficConfig(split_season=True) and fit_travel_model(
        table.slice(0, n), [1, 2], TrafficConfig(split_season=True)
    )[0].n_seasons == 1  # one season of data: no season split


@nb.njit(cache=False)
def _engine_like_loop(k: TravelKernel, oi: np.ndarray, di: np.ndarray, t_s: np.ndarray, state: np.ndarray) -> float:
    total = 0.0
    for j in range(oi.shape[0]):
        b = time_bucket(k, t_s[j], 2)
        dur, dist = sample_travel(k, oi[j], di[j], b, state)
        total += dur + dist + k.expected_duration_s[b, oi[j], di[j]]
    return total


def test_kernel_is_usable_from_user_njit_code() -> None:
    """An engine's own @njit loop can bucket times and draw travel from the kernel NamedTuple."""
    model, _ = fit_travel_model(_small_table(), [1, 2, 3, 4, 5])
    rng = np.random.default_rng(0)
    oi = rng.integers(0, 5, 1000)
    di = rng.integers(0, 5, 1000)
    t = rng.uniform(0, 7 * 86400, 1000)
    a = _engine_like_loop(model.kernel(), oi, di, t, kernel_state(np.random.default_rng(5)))
    b = _engine_like_loop(model.kernel(), oi, di, t, kernel_state(np.random.default_rng(5)))
    assert np.isfinite(a) and a > 0 and a == b


def test_cli_fit_evaluate_info_on_chicago(tmp_path: Path, shared_file, capsys) -> None:  # type: ignore[no-untyped-def]
    """`evfleet traffic fit/evaluate/info` work end to end on the Chicago day, with JSON and plots."""
    trips = shared_file("chicago/trips/Taxi_Trips_2022-03-01_full_day.parquet")
    out = tmp_path / "chi.npz"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DisconnectedZonesWarning)
        assert main(["traffic", "fit", str(trips), "--city", "chicago", "--out", str(out),
                     "--report", str(tmp_path / "r.json")]) == 0
    assert out.is_file()
    assert json.loads((tmp_path / "r.json").read_text())["n_zones"] == 77
    capsys.readouterr()
    assert main(["traffic", "evaluate", str(out), str(trips), "--json", "--min-trips", "20",
                 "--plot", str(tmp_path / "plots"), "--plot-pairs", "4"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["coverage"] == 1.0  # evaluated on its own fit data
    assert rep["n_pairs_evaluated"] > 10 and rep["ks_duration_median"] < 0.15
    assert (tmp_path / "plots" / "traffic_pairs.png").stat().st_size > 10_000
    assert main(["traffic", "info", str(out)]) == 0
    assert "77 zones" in capsys.readouterr().out


def test_cli_fit_rejects_bad_config_file(tmp_path: Path, shared_file, capsys) -> None:  # type: ignore[no-untyped-def]
    """A traffic config with an unknown key fails with exit code 1 and names the key."""
    trips = shared_file("chicago/trips/Taxi_Trips_2022-03-01_full_day.parquet")
    cfg = tmp_path / "t.toml"
    cfg.write_text("[traffic]\nmin_trips_per_bukket = 3\n")
    assert main(["traffic", "fit", str(trips), "--city", "chicago", "--out", str(tmp_path / "m.npz"),
                 "--config", str(cfg)]) == 1
    assert "traffic.min_trips_per_bukket" in capsys.readouterr().err


def test_cache_key_depends_on_every_fit_input_but_not_on_cache_dir() -> None:
    """The cache key changes with data hash, a fit setting, the zone set or the centroids, not with cache_dir."""
    cfg = TrafficConfig()
    k0 = cache_key("h", [1, 2, 3], cfg)
    assert k0 == cache_key("h", [3, 2, 1], TrafficConfig(cache_dir="/elsewhere"))
    others = {
        cache_key("h2", [1, 2, 3], cfg),
        cache_key("h", [1, 2, 3, 4], cfg),
        cache_key("h", [1, 2, 3], TrafficConfig(min_trips_per_bucket=11)),
        cache_key("h", [1, 2, 3], cfg, zone_lonlat=[[0, 0], [1, 1], [2, 2]]),
    }
    assert k0 not in others and len(others) == 4
