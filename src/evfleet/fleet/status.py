"""Vehicle statuses (paper Fig. "Vehicle State Diagram") and their legal transitions."""

from __future__ import annotations

from enum import IntEnum

import numpy.typing as npt

from evfleet.arrays import B8
from evfleet.transitions import check_transitions, legal_matrix, transition_pairs


class VehicleStatus(IntEnum):
    """What a vehicle is doing; stored as int8 in fleet arrays and output tables.

    IDLE: parked in a zone, available to the dispatcher (unless held by an IDLE order).
    TO_PICKUP: driving to a job's pickup zone (the job is ASSIGNED).
    WITH_PASSENGER: driving a job from pickup to drop-off (the job is IN_PROGRESS).
    TO_CHARGER: driving to a charging station.
    WAITING: queued (FIFO) at a station with no free port.
    CHARGING: plugged into a port (possibly drawing 0 kW when full or throttled).
    RECOVERY: stranded with an empty battery; out of service until recovered full at its depot.
    RETIRED: left service for good (state of health below the retirement threshold).
    REPOSITIONING: driving empty to another zone to wait for work (policy.reposition; not dispatched
        until it arrives, since legs are never interrupted).
    MAINTENANCE: out of service for maintenance or a repair ([downtime] vehicle rules), where it stood
        when it came due (after finishing its leg and job); IDLE there again at the end.
    """

    IDLE = 0
    TO_PICKUP = 1
    WITH_PASSENGER = 2
    TO_CHARGER = 3
    WAITING = 4
    CHARGING = 5
    RECOVERY = 6
    RETIRED = 7
    REPOSITIONING = 8
    MAINTENANCE = 9


S = VehicleStatus

#: Allowed (old, new) pairs, listed as the statuses each status may change to. Legs are never interrupted (an
#: order that changes a moving vehicle's plan takes effect when its leg ends); any leg may end in RECOVERY
#: when the battery runs empty.
LEGAL_VEHICLE_TRANSITIONS: frozenset[tuple[VehicleStatus, VehicleStatus]] = transition_pairs({
    # a vehicle due for maintenance enters it at the instant it would become IDLE (the engine's reference
    # passes through IDLE)
    S.IDLE: (S.TO_PICKUP, S.TO_CHARGER, S.RETIRED, S.REPOSITIONING, S.MAINTENANCE),
    S.TO_PICKUP: (S.WITH_PASSENGER, S.RECOVERY),
    # TO_CHARGER: a deferred charge order, executed at drop-off
    S.WITH_PASSENGER: (S.IDLE, S.TO_CHARGER, S.RECOVERY),
    # TO_CHARGER: re-routed to another station on arrival; IDLE: the charge order was withdrawn while driving
    S.TO_CHARGER: (S.CHARGING, S.WAITING, S.TO_CHARGER, S.IDLE, S.RECOVERY),
    S.WAITING: (S.CHARGING, S.IDLE, S.TO_CHARGER, S.TO_PICKUP),
    # WAITING: one charging on a port that fails queues at the same station
    S.CHARGING: (S.IDLE, S.TO_CHARGER, S.TO_PICKUP, S.WAITING),
    S.RECOVERY: (S.IDLE,),
    # TO_CHARGER: a deferred charge order, or the event rule, at arrival
    S.REPOSITIONING: (S.IDLE, S.TO_CHARGER, S.RECOVERY),
    S.MAINTENANCE: (S.IDLE,),
})

#: Boolean matrix LEGAL_VEHICLE_MATRIX[old, new] for vectorised or compiled checks.
LEGAL_VEHICLE_MATRIX: B8 = legal_matrix(LEGAL_VEHICLE_TRANSITIONS, len(VehicleStatus))

#: Statuses of vehicles that are in service (not stranded, not retired).
IN_SERVICE = (S.IDLE, S.TO_PICKUP, S.WITH_PASSENGER, S.TO_CHARGER, S.WAITING, S.CHARGING, S.REPOSITIONING)
#: Statuses in which a vehicle is driving a leg.
MOVING = (S.TO_PICKUP, S.WITH_PASSENGER, S.TO_CHARGER, S.REPOSITIONING)
#: Statuses in which a vehicle is committed to a job (charge orders are deferred until drop-off).
ON_JOB = (S.TO_PICKUP, S.WITH_PASSENGER)


def check_vehicle_transition(old: npt.ArrayLike, new: npt.ArrayLike, vehicles: npt.ArrayLike | None = None) -> None:
    """Raise SimulationError if any old -> new vehicle transition is illegal.

    >>> check_vehicle_transition(VehicleStatus.IDLE, VehicleStatus.TO_PICKUP)
    >>> check_vehicle_transition(VehicleStatus.WITH_PASSENGER, VehicleStatus.CHARGING, vehicles=[7])
    Traceback (most recent call last):
    ...
    evfleet.errors.SimulationError: illegal vehicle transition WITH_PASSENGER -> CHARGING for vehicle 7
    """
    check_transitions(LEGAL_VEHICLE_MATRIX, VehicleStatus, "vehicle", old, new, vehicles)
