"""Demand replay: time-ordered job arrays from a canonical trip table (paper "Demand Model")."""

from evfleet.demand.jobs import LEGAL_JOB_MATRIX, LEGAL_JOB_TRANSITIONS, JobState, check_job_transition
from evfleet.demand.replay import JobTable, TripReplay
from evfleet.demand.source import DemandData, check_scenario_zones, load_demand, scenario_zone_ids

__all__ = [
    "LEGAL_JOB_MATRIX", "LEGAL_JOB_TRANSITIONS", "DemandData", "JobState", "JobTable", "TripReplay",
    "check_job_transition", "check_scenario_zones", "load_demand", "scenario_zone_ids",
]
