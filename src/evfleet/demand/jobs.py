"""Job states and their legal transitions (paper Fig. "Job State Diagram")."""

from __future__ import annotations

from enum import IntEnum

import numpy.typing as npt

from evfleet.transitions import check_transitions, legal_matrix, transition_pairs


class JobState(IntEnum):
    """State of one ride request; values are stored as int8 in job arrays and tables."""

    ARRIVED = 0
    ASSIGNED = 1
    IN_PROGRESS = 2
    COMPLETE = 3
    REJECTED = 4
    FAILED = 5


#: Allowed (old, new) pairs, listed as the states each state may change to. ASSIGNED -> ASSIGNED is a
#: reassignment before pickup; ASSIGNED -> ARRIVED releases a job whose vehicle was re-tasked before pickup
#: (it keeps its release time and patience).
LEGAL_JOB_TRANSITIONS: frozenset[tuple[JobState, JobState]] = transition_pairs({
    JobState.ARRIVED: (JobState.ASSIGNED, JobState.REJECTED),
    JobState.ASSIGNED: (JobState.ASSIGNED, JobState.ARRIVED, JobState.IN_PROGRESS, JobState.FAILED),
    JobState.IN_PROGRESS: (JobState.COMPLETE, JobState.FAILED),
})

#: Boolean matrix LEGAL_JOB_MATRIX[old, new], for vectorised or compiled checks.
LEGAL_JOB_MATRIX = legal_matrix(LEGAL_JOB_TRANSITIONS, len(JobState))


def check_job_transition(old: npt.ArrayLike, new: npt.ArrayLike, jobs: npt.ArrayLike | None = None) -> None:
    """Raise SimulationError if any old -> new job transition is illegal.

    >>> check_job_transition(JobState.ARRIVED, JobState.ASSIGNED)
    >>> check_job_transition(JobState.COMPLETE, JobState.ARRIVED)
    Traceback (most recent call last):
    ...
    evfleet.errors.SimulationError: illegal job transition COMPLETE -> ARRIVED for job 0
    """
    check_transitions(LEGAL_JOB_MATRIX, JobState, "job", old, new, jobs)
