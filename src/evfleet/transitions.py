"""Legal state transitions: the boolean table of allowed (old, new) pairs and its vectorised check.

Shared by the vehicle statuses (`evfleet.fleet.status`) and the job states (`evfleet.demand.jobs`), which
each define their enum and the states each state may change to.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from enum import IntEnum
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from evfleet.arrays import B8
from evfleet.errors import SimulationError

S = TypeVar("S", bound=int)


def transition_pairs(successors: Mapping[S, Iterable[S]]) -> frozenset[tuple[S, S]]:
    """The allowed (old, new) pairs of a table that lists, for each state, the states it may change to.

    >>> sorted(transition_pairs({0: (1, 2), 1: (0,)}))
    [(0, 1), (0, 2), (1, 0)]
    """
    return frozenset((old, new) for old, news in successors.items() for new in news)


def legal_matrix(pairs: Iterable[tuple[int, int]], n_states: int) -> B8:
    """Boolean matrix m[old, new], True for the allowed pairs.

    >>> legal_matrix({(0, 1)}, 2).tolist()
    [[False, True], [False, False]]
    """
    m = np.zeros((n_states, n_states), dtype=np.bool_)
    for a, b in pairs:
        m[a, b] = True
    return m


def check_transitions(
    legal: B8, states: type[IntEnum], what: str, old: npt.ArrayLike, new: npt.ArrayLike,
    ids: npt.ArrayLike | None,
) -> None:
    """Raise SimulationError naming the first illegal old -> new transition (of a `what`, e.g. "job").

    Args:
        legal: `legal_matrix` of the states.
        states: the state enum, for the names in the message.
        what: the kind of thing that changes state, for the message.
        old: current states, shape (n,) or scalar.
        new: requested states, same shape.
        ids: ids for the message (None = positions).
    """
    o = np.atleast_1d(np.asarray(old, dtype=np.int64))
    n = np.atleast_1d(np.asarray(new, dtype=np.int64))
    ok = legal[o, n]
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        idx = np.arange(o.size) if ids is None else np.atleast_1d(np.asarray(ids))
        raise SimulationError(
            f"illegal {what} transition {states(o[i]).name} -> {states(n[i]).name} for {what} {idx[i]}"
        )


__all__ = ["check_transitions", "legal_matrix", "transition_pairs"]
