"""Vehicle statuses, their legal transitions, and the fleet state blocks."""

from __future__ import annotations

import numpy as np
import pytest

from evfleet.errors import SimulationError
from evfleet.fleet import LEGAL_VEHICLE_MATRIX, VehicleStatus, check_vehicle_transition, fleet_views, new_fleet
from evfleet.fleet.status import LEGAL_VEHICLE_TRANSITIONS
from evfleet.sim import kernel as K

S = VehicleStatus


def test_paper_state_diagram_transitions() -> None:
    """Only IDLE vehicles start a job or a trip to a charger; a passenger is never taken to a charger."""
    assert (S.IDLE, S.TO_PICKUP) in LEGAL_VEHICLE_TRANSITIONS
    assert (S.IDLE, S.TO_CHARGER) in LEGAL_VEHICLE_TRANSITIONS
    for bad in [(S.WITH_PASSENGER, S.CHARGING), (S.WITH_PASSENGER, S.WAITING), (S.RETIRED, S.IDLE),
                (S.RECOVERY, S.TO_PICKUP), (S.TO_PICKUP, S.TO_CHARGER), (S.CHARGING, S.WITH_PASSENGER)]:
        assert not LEGAL_VEHICLE_MATRIX[bad], bad
    for st in (S.TO_PICKUP, S.WITH_PASSENGER, S.TO_CHARGER):
        assert LEGAL_VEHICLE_MATRIX[st, S.RECOVERY], "any leg may strand"


def test_illegal_transition_names_vehicle() -> None:
    """An illegal transition raises SimulationError naming both statuses and the vehicle."""
    check_vehicle_transition([S.IDLE, S.CHARGING], [S.TO_PICKUP, S.IDLE])
    with pytest.raises(SimulationError, match="illegal vehicle transition RETIRED -> IDLE for vehicle 4"):
        check_vehicle_transition([S.IDLE, S.RETIRED], [S.TO_CHARGER, S.IDLE], vehicles=[3, 4])


def test_kernel_literals_match_enums() -> None:
    """The compiled engine's status and job-state literals equal the enums' values."""
    from evfleet.demand.jobs import JobState

    assert [K.IDLE, K.TO_PICKUP, K.WITH_PASSENGER, K.TO_CHARGER, K.WAITING, K.CHARGING, K.RECOVERY,
            K.RETIRED, K.REPOSITIONING, K.MAINTENANCE] == [int(s) for s in S]
    assert [K.J_ARRIVED, K.J_ASSIGNED, K.J_IN_PROGRESS, K.J_COMPLETE, K.J_REJECTED, K.J_FAILED] == [
        int(s) for s in JobState]


def test_new_fleet_views_share_memory() -> None:
    """A new fleet is IDLE at its depots, and the named views write through to the blocks."""
    b = new_fleet(np.array([2, 7, 7]), np.full(3, 0.8), np.ones(3), t_s=60.0)
    f = fleet_views(b)
    assert f.status.tolist() == [0, 0, 0] and f.zone.tolist() == [2, 7, 7] and (f.cursor_s == 60.0).all()
    assert np.isnan(f.target_soc).all() and np.isinf(f.rate_kw).all() and f.idle_pos.tolist() == [0, 1, 2]
    f.soc[1] = 0.5
    assert b.vf[12, 1] == 0.5
