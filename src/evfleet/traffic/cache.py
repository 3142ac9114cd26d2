"""Fit-once cache of travel models, keyed by (data hash, fit settings, zone set)."""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from evfleet.config.base import to_dict
from evfleet.config.traffic import TrafficConfig
from evfleet.errors import ModelFileError
from evfleet.traffic.fit import fit_travel_model
from evfleet.traffic.model import FORMAT_VERSION, KdeTravelModel, load_travel_model


def cache_key(
    data_hash: str, zone_ids: npt.ArrayLike, cfg: TrafficConfig, zone_lonlat: npt.ArrayLike | None = None
) -> str:
    """sha256 hex key of a fit: data hash, fit settings (not model_path/cache_dir), zone set, centroids, format."""
    settings = to_dict(cfg)
    settings.pop("model_path", None)
    settings.pop("cache_dir", None)
    zones = np.asarray(zone_ids, dtype=np.int64)
    order = np.argsort(zones)
    centroids = None
    if zone_lonlat is not None:
        ll = np.asarray(zone_lonlat, dtype=np.float64)[order]
        centroids = hashlib.sha256(np.ascontiguousarray(ll).tobytes()).hexdigest()
    text = json.dumps(
        {"data": data_hash, "settings": settings, "zones": zones[order].tolist(), "centroids": centroids,
         "format": FORMAT_VERSION},
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(text.encode()).hexdigest()


def cache_path(
    data_hash: str, zone_ids: npt.ArrayLike, cfg: TrafficConfig, zone_lonlat: npt.ArrayLike | None = None
) -> Path:
    """Where `load_or_fit` keeps the model of this fit."""
    if cfg.cache_dir is not None:
        root = Path(cfg.cache_dir).expanduser()
    else:
        from evfleet.config import default_cache_dir

        root = default_cache_dir() / "traffic"
    return root / f"travel-{cache_key(data_hash, zone_ids, cfg, zone_lonlat)[:32]}.npz"


def load_or_fit(
    trips: Any,
    zone_ids: npt.ArrayLike,
    cfg: TrafficConfig,
    data_hash: str,
    zone_lonlat: npt.ArrayLike | None = None,
) -> KdeTravelModel:
    """The scenario's travel model: `cfg.model_path` if set, else a cached fit, else a fresh fit.

    A fresh fit is saved atomically under `cfg.cache_dir` (default `default_cache_dir() / "traffic"`),
    so a second run with the same data hash, settings and zone set loads it instead of refitting. An
    unreadable cache file is refitted and replaced (with a warning).

    Args:
        trips: canonical trip table (only read when a fit is needed).
        zone_ids: the scenario's zone set.
        cfg: traffic settings.
        data_hash: identity of `trips` (e.g. the sha256 of the demand file).
        zone_lonlat: optional zone centroids (see `fit_travel_model`); part of the cache key.

    Raises:
        ModelFileError: `cfg.model_path` is unreadable or fitted on another zone set.
    """
    if cfg.model_path is not None:
        return load_travel_model(Path(cfg.model_path).expanduser(), expected_zone_ids=zone_ids)
    path = cache_path(data_hash, zone_ids, cfg, zone_lonlat)
    if path.is_file():
        try:
            return load_travel_model(path, expected_zone_ids=zone_ids)
        except ModelFileError as exc:
            warnings.warn(f"refitting the traffic model: cached file unusable ({exc})", UserWarning, stacklevel=2)
    model, _ = fit_travel_model(trips, zone_ids, cfg, data_hash=data_hash, zone_lonlat=zone_lonlat)
    try:
        model.save(path)
    except OSError as exc:  # the cache only saves the next run a fit: a run goes on without it
        warnings.warn(f"the traffic-model cache {path.parent} cannot be written ({exc.strerror or exc}); going on "
                      "without caching the fit (choose another cache folder with $XDG_CACHE_HOME or "
                      "traffic.cache_dir)", UserWarning, stacklevel=2)
    return model
