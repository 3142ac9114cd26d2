"""Charging stations as arrays: ports, their occupants, FIFO queues and the power drawn now.

Blocks for the compiled engine: `si` int64 rows (zone index, ports, busy ports, queue length, down, ports
down), `sf` float64 rows (port max kW, nominal limit kW, efficiency, limit in force now kW, power allocated at this
instant kW, power allocated at the tick start kW, grid energy since the last time-series row kWh),
`port` (n_stations, max_ports) vehicle in each port (-1 free), `queue` (n_stations, n_vehicles) FIFO of
waiting vehicles (first `queue_len` entries valid). All powers are grid side.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from evfleet.arrays import F64, I64
from evfleet.config.charging import StationConfig
from evfleet.errors import DataError

SI_ZONE, SI_PORTS, SI_BUSY, SI_QLEN, SI_DOWN = 0, 1, 2, 3, 4
SI_PDOWN = 5  # ports down now (port outages: the highest-numbered ports)
N_SI = 6
SF_PORTMAX, SF_MAX, SF_EFF, SF_LIMIT, SF_USED, SF_POWER, SF_ENERGY = 0, 1, 2, 3, 4, 5, 6
SF_DISMAX, SF_DEFF, SF_XUSED = 7, 8, 9  # vehicle-to-grid: port export max, efficiency, export now
N_SF = 10


class StationBlocks(NamedTuple):
    """si int64 (N_SI, m), sf float64 (N_SF, m), port int64 (m, max_ports), queue int64 (m, n_vehicles)."""

    si: I64
    sf: F64
    port: I64
    queue: I64


class StationArrays(NamedTuple):
    """Named row views of the station blocks, shape (n_stations,) each (see the module docstring)."""

    zone: I64
    n_ports: I64
    busy: I64
    queue_len: I64
    down: I64
    ports_down: I64
    port_max_kw: F64
    max_kw: F64
    efficiency: F64
    limit_kw: F64
    used_kw: F64
    power_kw: F64
    energy_kwh: F64
    discharge_max_kw: F64
    discharge_efficiency: F64
    export_kw: F64


def make_stations(
    configs: Sequence[StationConfig],
    zone_index: Callable[[npt.ArrayLike], I64],
    n_vehicles: int,
    names: Sequence[str] | None = None,
) -> StationBlocks:
    """Station blocks from the scenario's [[stations]] tables.

    Args:
        configs: the stations, in scenario order.
        zone_index: maps zone ids to the travel model's zone indices (raises DataError on unknown ids).
        n_vehicles: fleet size (queue capacity).
        names: station labels for error messages.

    Raises:
        DataError: a station stands in a zone the travel model does not know.
    """
    m = len(configs)
    labels = list(names) if names is not None else [c.name or f"station{i}" for i, c in enumerate(configs)]
    si = np.zeros((N_SI, m), dtype=np.int64)
    sf = np.zeros((N_SF, m), dtype=np.float64)
    for i, c in enumerate(configs):
        try:
            si[SI_ZONE, i] = int(zone_index([c.zone])[0])
        except DataError as exc:
            raise DataError(
                f"stations[{i}] ({labels[i]!r}): zone {c.zone} is not in the travel model's zone set ({exc})"
            ) from None
        si[SI_PORTS, i] = c.ports
        sf[SF_PORTMAX, i] = c.port_max_kw
        sf[SF_MAX, i] = c.max_kw
        sf[SF_EFF, i] = c.efficiency
        sf[SF_LIMIT, i] = c.max_kw
        sf[SF_DISMAX, i] = 0.0 if c.discharge_max_kw is None else c.discharge_max_kw
        sf[SF_DEFF, i] = c.efficiency if c.discharge_efficiency is None else c.discharge_efficiency
    max_ports = int(si[SI_PORTS].max()) if m else 0
    return StationBlocks(
        si=si, sf=sf, port=np.full((m, max_ports), -1, dtype=np.int64),
        queue=np.full((m, n_vehicles), -1, dtype=np.int64),
    )


def station_views(blocks: StationBlocks) -> StationArrays:
    """Named row views of the blocks (shared memory)."""
    return StationArrays(*([blocks.si[i] for i in range(N_SI)] + [blocks.sf[i] for i in range(N_SF)]))
