"""Charging stations, ports, queues and power allocation under site and grid limits."""

from evfleet.charging.power import SHARING_NAMES, SharingRule, allocate_kw, headroom_factor
from evfleet.charging.stations import StationArrays, StationBlocks, make_stations, station_views

__all__ = [
    "SHARING_NAMES", "SharingRule", "StationArrays", "StationBlocks", "allocate_kw", "headroom_factor",
    "make_stations", "station_views",
]
