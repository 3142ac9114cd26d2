"""The TravelModel protocol: what the simulator, policies and planners may ask of a traffic model.

Time convention: simulation time `t_s` is int64 seconds from the scenario start, which is midnight
of a day whose weekday is `start_weekday` (0 = Monday) and whose day of year is `start_day_of_year`
(0 = Jan 1; only seasonal models use it). Time buckets combine time of day and weekday/weekend (and
season when fitted with it); `bucket_of` maps sim times to bucket indices.

For compiled engines a model also exposes `kernel()`, a NamedTuple of plain arrays/ints (numba
friendly), with these fields guaranteed:

- `n_zones: int`, `n_buckets: int`
- `expected_duration_s: float64[n_buckets, n_zones, n_zones]`
- `expected_distance_km: float64[n_buckets, n_zones, n_zones]`

and two numba-jitted functions in `evfleet.traffic.kernel`:

- `time_bucket(k, t_s, start_weekday) -> int`
- `sample_travel(k, oi, di, b, rng_state) -> (duration_s, distance_km)` drawing from an
  `evfleet.rng` xoshiro state; `oi`/`di` are zone *indices* (see `zone_index`), not ids.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from evfleet.arrays import F64, I32, I64


@runtime_checkable
class TravelModel(Protocol):
    """A complete travel model over a fixed zone set."""

    @property
    def zone_ids(self) -> I32:
        """Sorted zone ids; index i of every matrix refers to zone_ids[i]."""
        ...

    @property
    def n_buckets(self) -> int:
        """Number of time buckets."""
        ...

    def zone_index(self, zones: npt.ArrayLike) -> I64:
        """Map zone ids to indices; unknown ids raise DataError naming them."""
        ...

    def bucket_of(
        self, times_s: npt.ArrayLike, start_weekday: int = 0, start_day_of_year: int = 0
    ) -> I64:
        """Time bucket index of each sim time."""
        ...

    def sample(
        self,
        origin_zones: npt.ArrayLike,
        dest_zones: npt.ArrayLike,
        times_s: npt.ArrayLike,
        rng: np.random.Generator,
        start_weekday: int = 0,
        start_day_of_year: int = 0,
    ) -> tuple[F64, F64]:
        """Draw (duration_s, distance_km), each positive and finite, for arrays of zone ids and times."""
        ...

    def expected(self, origin: int, dest: int, time_bucket: int) -> tuple[float, float]:
        """Expected (duration_s, distance_km) from zone id `origin` to `dest` in a bucket."""
        ...

    def kernel(self, start_day_of_year: int = 0) -> Any:
        """Numba-friendly NamedTuple of arrays (see module docstring) for a run starting on that day."""
        ...
