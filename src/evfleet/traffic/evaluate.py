"""Evaluate a travel model on a held-out trip table: KS statistics, expected-duration error, coverage."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, NamedTuple

import numpy as np

from evfleet.arrays import F64, I64
from evfleet.config.base import from_dict
from evfleet.config.traffic import TrafficConfig
from evfleet.errors import DataError
from evfleet.traffic.fit import FitReport, bucket_of_timestamps, clean_trips
from evfleet.traffic.model import OBSERVED, PAIR_KIND_NAMES, KdeTravelModel


@dataclass
class PairSamples:
    """Observed and sampled travel times of one pair (for plots).

    Attributes:
        origin, dest: zone ids.
        observed_s: held-out durations, s.
        sampled_s: model draws at the same times, s.
        ks_duration: two-sample KS statistic of the two.
    """

    origin: int
    dest: int
    observed_s: F64
    sampled_s: F64
    ks_duration: float


@dataclass
class EvaluationReport:
    """Quality of a travel model against held-out trips.

    Attributes:
        n_trips_in: rows of the held-out table.
        n_trips_used: rows kept after the model's own cleaning rules.
        n_trips_outside_zone_set: rows with a zone the model does not know (not evaluated).
        coverage: share of evaluated trips whose pair was observed (fitted from its own trips).
        coverage_any: share whose pair had at least one clean trip at fit time.
        min_trips: pairs with at least this many held-out trips get a per-pair KS.
        n_pairs_evaluated: number of such pairs; n_trips_in_evaluated_pairs: their trips.
        ks_duration_median, ks_distance_median: median per-pair two-sample KS statistics.
        ks_duration_p90, ks_distance_p90: 90th percentiles of the per-pair KS statistics.
        ks_duration_overall, ks_distance_overall: KS of all held-out trips against all draws.
        mape_expected_duration: median absolute percentage error of the model's expected duration
            against the held-out mean duration, over (pair, bucket) cells with >= min_cell_trips trips.
        mape_by_bucket: the same per bucket label (None where no cell qualifies).
        n_cells_by_bucket: qualifying cells per bucket label.
        min_cell_trips: trips needed for a (pair, bucket) cell to enter the error.
        samples_per_trip: model draws per held-out trip.
        by_kind: per pair kind at fit time (observed, composed, ...): held-out `trips`, `pairs` with
            >= min_cell_trips trips, and `mape` = median over those pairs of |mean of the expected
            durations at the trips' buckets - mean observed duration| / mean observed duration.
        pairs: per-pair rows {origin, dest, n, kind, ks_duration, ks_distance}.
    """

    n_trips_in: int = 0
    n_trips_used: int = 0
    n_trips_outside_zone_set: int = 0
    coverage: float = 0.0
    coverage_any: float = 0.0
    min_trips: int = 30
    n_pairs_evaluated: int = 0
    n_trips_in_evaluated_pairs: int = 0
    ks_duration_median: float | None = None
    ks_distance_median: float | None = None
    ks_duration_p90: float | None = None
    ks_distance_p90: float | None = None
    ks_duration_overall: float = 0.0
    ks_distance_overall: float = 0.0
    mape_expected_duration: float | None = None
    mape_by_bucket: dict[str, float | None] = field(default_factory=dict)
    n_cells_by_bucket: dict[str, int] = field(default_factory=dict)
    min_cell_trips: int = 10
    samples_per_trip: int = 10
    by_kind: dict[str, dict[str, float | int | None]] = field(default_factory=dict)
    pairs: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict."""
        return asdict(self)

    def summary(self) -> str:
        """Human-readable lines."""

        def f(v: float | None) -> str:
            return "n/a" if v is None else f"{v:.3f}"

        lines = [
            f"held-out trips: {self.n_trips_in} in, {self.n_trips_used} evaluated "
            f"({self.n_trips_outside_zone_set} outside the zone set)",
            f"coverage: {self.coverage:.3f} of trips on observed pairs ({self.coverage_any:.3f} on pairs seen at all)",
            f"pairs with >= {self.min_trips} trips: {self.n_pairs_evaluated} ({self.n_trips_in_evaluated_pairs} trips)",
            f"KS duration: median {f(self.ks_duration_median)}, p90 {f(self.ks_duration_p90)}, "
            f"overall {self.ks_duration_overall:.3f}",
            f"KS distance: median {f(self.ks_distance_median)}, p90 {f(self.ks_distance_p90)}, "
            f"overall {self.ks_distance_overall:.3f}",
            f"expected-duration median APE (cells >= {self.min_cell_trips} trips): "
            f"{f(self.mape_expected_duration)}",
        ]
        for label, v in self.mape_by_bucket.items():
            lines.append(f"  {label:24s} {f(v)}  ({self.n_cells_by_bucket.get(label, 0)} cells)")
        lines.append(
            f"by pair kind at fit time (pair-level expected-duration APE, pairs >= {self.min_cell_trips} trips):"
        )
        for name, row in self.by_kind.items():
            mape = row.get("mape")
            lines.append(
                f"  {name:24s} trips {row['trips']:>7}  pairs {row['pairs']:>5}  APE "
                f"{'n/a' if mape is None else f'{mape:.3f}'}"
            )
        return "\n".join(lines)


@dataclass
class EnvelopeReport:
    """How many draws of the observed pairs leave what a car can drive (see `envelope_check`).

    Attributes:
        hours: weekday hours whose buckets were drawn.
        draws_per_pair: draws per observed pair and hour.
        n_pairs: observed pairs drawn from; n_draws: draws in all.
        share_over_speed: share of draws faster than `speed_kmh` door to door.
        share_too_long: share of draws longer than max(3 x expected, expected + 30 km).
        speed_kmh: the speed limit of the first share.
        max_speed_kmh: fastest draw; max_ratio: largest distance / expected distance.
    """

    hours: tuple[int, ...] = (8, 18)
    draws_per_pair: int = 200
    n_pairs: int = 0
    n_draws: int = 0
    share_over_speed: float = 0.0
    share_too_long: float = 0.0
    speed_kmh: float = 120.0
    max_speed_kmh: float = 0.0
    max_ratio: float = 0.0

    def summary(self) -> str:
        """One line."""
        return (
            f"envelope ({self.n_pairs} observed pairs x {self.draws_per_pair} draws at weekday "
            f"{', '.join(f'{h}h' for h in self.hours)}): {100 * self.share_over_speed:.2f} % faster than "
            f"{self.speed_kmh:.0f} km/h, {100 * self.share_too_long:.2f} % longer than max(3 x expected, "
            f"expected + 30 km); fastest {self.max_speed_kmh:.0f} km/h, longest {self.max_ratio:.1f} x expected"
        )


def envelope_check(
    model: KdeTravelModel, hours: tuple[int, ...] = (8, 18), draws_per_pair: int = 200, seed: int = 0,
    speed_kmh: float = 120.0,
) -> EnvelopeReport:
    """Draw from every observed pair at weekday `hours` and count the draws no car drives.

    A draw is impossible when it is faster than `speed_kmh` door to door, or longer than
    max(3 x the pair's expected distance, expected + 30 km).
    """
    pairs = np.flatnonzero(model.pair_kind.ravel() == OBSERVED)
    n = model.n_zones
    o, d = np.divmod(pairs, n)
    rng = np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(0xE7E1,)))
    fast = long = total = 0
    vmax = ratio = 0.0
    for h in hours:
        b = int(model.tod_of_hour[h])  # weekday, first season
        oo, dd = np.repeat(o, draws_per_pair), np.repeat(d, draws_per_pair)
        dur, dist = model.sample_buckets(model.zone_ids[oo], model.zone_ids[dd], b, rng)
        expected = model.expected_distance_km[b, oo, dd]
        speed = dist / dur * 3600.0
        fast += int(np.sum(speed > speed_kmh))
        long += int(np.sum(dist > np.maximum(3.0 * expected, expected + 30.0)))
        total += dist.size
        vmax = max(vmax, float(speed.max(initial=0.0)))
        ratio = max(ratio, float((dist / expected).max(initial=0.0)))
    return EnvelopeReport(
        hours=tuple(hours), draws_per_pair=draws_per_pair, n_pairs=int(pairs.size), n_draws=total,
        share_over_speed=fast / max(total, 1), share_too_long=long / max(total, 1), speed_kmh=speed_kmh,
        max_speed_kmh=vmax, max_ratio=ratio,
    )


def fit_settings(model: KdeTravelModel) -> TrafficConfig:
    """The TrafficConfig a model was fitted with (from its metadata; defaults for missing keys)."""
    return from_dict(TrafficConfig, dict(model.meta.get("fit_settings", {})), "fit_settings")


def ks_statistic(a: F64, b: F64) -> float:
    """Two-sample Kolmogorov-Smirnov statistic sup |F_a - F_b| (ties handled exactly).

    >>> ks_statistic(np.array([1.0, 2.0]), np.array([1.0, 2.0]))
    0.0
    >>> ks_statistic(np.array([1.0, 2.0]), np.array([3.0, 4.0]))
    1.0
    """
    if a.size == 0 or b.size == 0:
        raise DataError("ks_statistic needs two non-empty samples")
    a = np.sort(a)
    b = np.sort(b)
    grid = np.concatenate([a, b])
    fa = np.searchsorted(a, grid, side="right") / a.size
    fb = np.searchsorted(b, grid, side="right") / b.size
    return float(np.max(np.abs(fa - fb)))


def evaluate_model(
    model: KdeTravelModel,
    trips: Any,
    *,
    min_trips: int = 30,
    min_cell_trips: int = 10,
    samples_per_trip: int = 10,
    seed: int = 0,
    n_plot_pairs: int = 0,
) -> tuple[EvaluationReport, list[PairSamples]]:
    """Compare a model with held-out trips.

    Held-out trips are cleaned with the model's own fit settings and zone centroids. Each trip gets `samples_per_trip`
    draws for its pair at its own time bucket, so per-pair comparisons weight buckets as the data does.

    Args:
        model: a fitted model.
        trips: canonical trip table (held out: not the one the model was fitted on).
        min_trips: pairs need this many held-out trips for a per-pair KS.
        min_cell_trips: (pair, bucket) cells need this many trips for the expected-duration error.
        samples_per_trip: draws per held-out trip.
        seed: seed of the draws.
        n_plot_pairs: return observed and sampled durations of this many busiest pairs.

    Returns:
        (report, busiest pairs' samples).
    """
    cfg = fit_settings(model)
    fr = FitReport()
    t_s, oi, di, dur, dist = clean_trips(trips, model.zone_ids, cfg, fr, model.zone_lonlat)
    rep = EvaluationReport(
        n_trips_in=fr.n_trips_in,
        n_trips_used=fr.n_trips_used,
        n_trips_outside_zone_set=fr.dropped_unknown_zone,
        min_trips=min_trips,
        min_cell_trips=min_cell_trips,
        samples_per_trip=samples_per_trip,
    )
    if t_s.size == 0:
        raise DataError("no held-out trips left to evaluate after cleaning")
    n = model.n_zones
    bucket = bucket_of_timestamps(t_s, model.tod_of_hour, model.n_daytypes, model.n_seasons)
    kind = model.pair_kind[oi, di]
    rep.coverage = float(np.mean(kind == OBSERVED))
    rep.coverage_any = float(np.mean(model.pair_trips[oi, di] > 0))

    rng = np.random.default_rng(np.random.SeedSequence(entropy=seed, spawn_key=(0xE7A1,)))
    k = samples_per_trip
    zo = model.zone_ids[np.repeat(oi, k)]
    zd = model.zone_ids[np.repeat(di, k)]
    s_dur, s_dist = model.sample_buckets(zo, zd, np.repeat(bucket, k), rng)
    rep.ks_duration_overall = ks_statistic(dur, s_dur)
    rep.ks_distance_overall = ks_statistic(dist, s_dist)

    held = _HeldOut(oi, di, oi * n + di, bucket, dur, dist)
    plots = _per_pair_ks(rep, model, held, s_dur.reshape(-1, k), s_dist.reshape(-1, k), n_plot_pairs)
    ape, cell_bucket = _cell_duration_errors(model, held, min_cell_trips)
    _pair_errors_by_kind(rep, model, held, min_cell_trips)
    if ape.size:
        rep.mape_expected_duration = float(np.median(ape))
    for b, label in enumerate(model.bucket_labels):
        sel = ape[cell_bucket == b]
        rep.mape_by_bucket[label] = float(np.median(sel)) if sel.size else None
        rep.n_cells_by_bucket[label] = int(sel.size)
    return rep, plots


class _HeldOut(NamedTuple):
    """The cleaned held-out trips, each array of shape (m,)."""

    oi: I64  #: origin zone index
    di: I64  #: destination zone index
    pair: I64  #: flat pair index oi * n_zones + di
    bucket: I64  #: time bucket of the pickup
    dur: F64  #: observed duration, s
    dist: F64  #: observed distance, km


def _per_pair_ks(
    rep: EvaluationReport,
    model: KdeTravelModel,
    held: _HeldOut,
    s_dur: F64,
    s_dist: F64,
    n_plot_pairs: int,
) -> list[PairSamples]:
    """KS statistics of every pair with `rep.min_trips` held-out trips, busiest first, into `rep`.

    Args:
        rep: the report to fill (pairs, n_pairs_evaluated, KS medians and p90s).
        model: the evaluated model.
        held: the held-out trips.
        s_dur: sampled durations, s, shape (m, samples_per_trip).
        s_dist: sampled distances, km, shape (m, samples_per_trip).
        n_plot_pairs: how many of the busiest pairs to return with their samples.
    """
    n = model.n_zones
    pair, dur, dist = held.pair, held.dur, held.dist
    order = np.argsort(pair, kind="stable")
    ps = pair[order]
    starts = np.flatnonzero(np.r_[True, ps[1:] != ps[:-1]])
    counts = np.diff(np.r_[starts, ps.size])
    big = np.flatnonzero(counts >= rep.min_trips)
    big = big[np.argsort(-counts[big], kind="stable")]
    ks_d: list[float] = []
    ks_x: list[float] = []
    plots: list[PairSamples] = []
    for g in big:
        rows = order[starts[g]:starts[g] + counts[g]]
        kd = ks_statistic(dur[rows], s_dur[rows].ravel())
        kx = ks_statistic(dist[rows], s_dist[rows].ravel())
        ks_d.append(kd)
        ks_x.append(kx)
        o, d = divmod(int(ps[starts[g]]), n)
        rep.pairs.append(
            {
                "origin": int(model.zone_ids[o]),
                "dest": int(model.zone_ids[d]),
                "n": int(counts[g]),
                "kind": int(model.pair_kind[o, d]),
                "ks_duration": kd,
                "ks_distance": kx,
            }
        )
        if len(plots) < n_plot_pairs:
            plots.append(PairSamples(int(model.zone_ids[o]), int(model.zone_ids[d]), dur[rows],
                                     s_dur[rows].ravel(), kd))
    rep.n_pairs_evaluated = int(big.size)
    rep.n_trips_in_evaluated_pairs = int(counts[big].sum())
    if ks_d:
        rep.ks_duration_median = float(np.median(ks_d))
        rep.ks_distance_median = float(np.median(ks_x))
        rep.ks_duration_p90 = float(np.quantile(ks_d, 0.9))
        rep.ks_distance_p90 = float(np.quantile(ks_x, 0.9))
    return plots


def _cell_duration_errors(
    model: KdeTravelModel, held: _HeldOut, min_cell_trips: int
) -> tuple[F64, I64]:
    """Absolute relative error of the expected duration per (pair, bucket) cell with enough trips.

    Returns:
        (error of each such cell, fraction; its time bucket), both shape (cells,).
    """
    n, nb = model.n_zones, model.n_buckets
    pair, bucket, dur = held.pair, held.bucket, held.dur
    cell = pair * nb + bucket
    ccount = np.bincount(cell, minlength=n * n * nb)
    csum = np.bincount(cell, weights=dur, minlength=n * n * nb)
    ok = np.flatnonzero(ccount >= min_cell_trips)
    obs_mean = csum[ok] / ccount[ok]
    cp, cb = np.divmod(ok, nb)
    co, cd = np.divmod(cp, n)
    pred = model.expected_duration_s[cb, co, cd]
    return np.abs(pred - obs_mean) / obs_mean, cb


def _pair_errors_by_kind(rep: EvaluationReport, model: KdeTravelModel, held: _HeldOut, min_cell_trips: int) -> None:
    """Pair-level expected-duration error by pair kind into `rep.by_kind` (composed and fallback pairs too)."""
    n = model.n_zones
    pair, bucket, oi, di, dur = held.pair, held.bucket, held.oi, held.di, held.dur
    pcount = np.bincount(pair, minlength=n * n)
    pexp = np.bincount(pair, weights=model.expected_duration_s[bucket, oi, di], minlength=n * n)
    pobs = np.bincount(pair, weights=dur, minlength=n * n)
    kind_flat = model.pair_kind.ravel()
    for code, name in enumerate(PAIR_KIND_NAMES):
        sel_trips = int(pcount[kind_flat == code].sum())
        if sel_trips == 0:
            continue
        ps_ok = np.flatnonzero((kind_flat == code) & (pcount >= min_cell_trips))
        pape = np.abs(pexp[ps_ok] - pobs[ps_ok]) / pobs[ps_ok]
        rep.by_kind[name] = {
            "trips": sel_trips,
            "pairs": int(ps_ok.size),
            "mape": float(np.median(pape)) if ps_ok.size else None,
        }
