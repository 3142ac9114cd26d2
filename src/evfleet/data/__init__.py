"""Raw trip and zone files -> canonical trip/zone tables; cleaning reports; downloads; the demo city.

Public API: `load_trips`, `write_trips`, `read_canonical`, `DataQualityReport`, `DropReason`,
`load_zones`, `valid_zone_ids`, `sha256_file` (schemas in `evfleet.data.schema`; downloads in
`evfleet.data.download`).
"""

from evfleet.data.quality import DataQualityReport, DropReason, SourceReport
from evfleet.data.trips import load_trips, quality_report_path, read_canonical, write_trips
from evfleet.data.zones import load_zones, valid_zone_ids
from evfleet.io import sha256_file

__all__ = [
    "DataQualityReport", "DropReason", "SourceReport", "load_trips", "load_zones", "quality_report_path",
    "read_canonical", "sha256_file", "valid_zone_ids", "write_trips",
]
