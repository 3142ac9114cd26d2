"""Charging-site relocation rule of the realistic scenarios: keep a site that serves the demand, else move it.

The paper puts NYC stations at Newark Airport (zone 1, no green-taxi drop-off within 10 km) and in the
Bronx (208), and Chicago stations at O'Hare (76) and Hegewisch (55). A vehicle that charges far from the
demand drives most of its day empty. The rule, on zone-centroid distances (`evfleet.data.zones`):

1. a site *serves the demand* when at least `min_share` (10 %) of the demand file's drop-offs end within
   `radius_km` (10 km) of it; such a site is kept;
2. otherwise it moves to the nearest zone among the `top_share` (10 %) of zones with the most drop-offs
   (ties: the lower zone id).

`relocate_sites` returns the decision per site with its numbers, so a scenario can state them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from evfleet.arrays import B8, F64, I64
from evfleet.errors import DataError

#: Mean km per degree of latitude (WGS84); km per degree of longitude is this times cos(latitude).
KM_PER_DEG_LAT = 110.57
KM_PER_DEG_LON_EQUATOR = 111.32


class SiteDecision(NamedTuple):
    """What the rule decided for one site.

    Attributes:
        zone: the paper's zone id.
        new_zone: the zone the site goes to (= zone when kept).
        share_within: share of drop-offs within the radius of the paper's site.
        moved_km: centroid distance from the paper's site to the new one, km (0 when kept).
    """

    zone: int
    new_zone: int
    share_within: float
    moved_km: float


def centroid_km(lonlat: F64, i: int) -> F64:
    """Planar distance (km) from centroid row i to every row of lonlat (n, 2) (NaN rows give NaN).

    >>> centroid_km(np.array([[0.0, 0.0], [0.0, 1.0]]), 0).round(2).tolist()
    [0.0, 110.57]
    """
    lat0 = np.radians(lonlat[i, 1])
    dx = (lonlat[:, 0] - lonlat[i, 0]) * KM_PER_DEG_LON_EQUATOR * np.cos(lat0)
    dy = (lonlat[:, 1] - lonlat[i, 1]) * KM_PER_DEG_LAT
    return np.asarray(np.hypot(dx, dy), dtype=np.float64)


def relocate_sites(
    sites: list[int],
    zone_ids: I64,
    lonlat: F64,
    dropoff_zone: I64,
    *,
    radius_km: float = 10.0,
    min_share: float = 0.10,
    top_share: float = 0.10,
) -> list[SiteDecision]:
    """Apply the relocation rule (module docstring) to each site.

    Args:
        sites: zone ids of the paper's stations.
        zone_ids: zone ids, shape (n,).
        lonlat: their centroids (lon, lat), shape (n, 2), degrees (NaN rows: no geometry).
        dropoff_zone: drop-off zone id of every trip of the demand file.
        radius_km: radius of a site's service area, km.
        min_share: share of drop-offs within the radius that keeps a site.
        top_share: share of zones (by drop-offs) a moved site may go to.

    Raises:
        DataError: a site has no centroid, or no drop-off falls in a zone with a centroid.
    """
    zone_ids = np.asarray(zone_ids, dtype=np.int64)
    pos = {int(z): i for i, z in enumerate(zone_ids)}
    known = np.isin(dropoff_zone, zone_ids)
    counts = np.bincount(np.searchsorted(zone_ids, dropoff_zone[known]), minlength=zone_ids.size)
    has_xy: B8 = np.asarray(np.isfinite(lonlat).all(axis=1))
    total = counts[has_xy].sum()
    if total == 0:
        raise DataError("site relocation: no drop-off lies in a zone with a centroid")
    k = max(1, int(round(top_share * zone_ids.size)))
    busiest = np.lexsort((zone_ids, -counts))[:k]
    out = []
    for z in sites:
        i = pos.get(int(z), -1)
        if i < 0 or not has_xy[i]:
            raise DataError(f"site relocation: station zone {z} has no centroid in the zone file")
        d = centroid_km(lonlat, i)
        share = float(counts[has_xy & (d <= radius_km)].sum() / total)
        if share >= min_share:
            out.append(SiteDecision(int(z), int(z), share, 0.0))
            continue
        cand = busiest[has_xy[busiest]]
        j = cand[np.lexsort((zone_ids[cand], d[cand]))[0]]
        out.append(SiteDecision(int(z), int(zone_ids[j]), share, float(d[j])))
    return out
