"""The env loads the same inputs (replay, travel model) as `evfleet run`, so both simulate the same city."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evfleet.config import Scenario, load_builtin
from evfleet.experiments.runner import prepare
from evfleet.rl.context import SimContext, load_context


def _same_inputs(a: SimContext, run_travel: object, run_replay: object) -> None:
    assert a.travel.equals(run_travel)  # type: ignore[attr-defined]
    np.testing.assert_array_equal(a.replay.jobs(0, 86_400).release_s, run_replay.jobs(0, 86_400).release_s)  # type: ignore[attr-defined]


def test_context_matches_runner_on_the_synthetic_city(tiny_scenario: Scenario, tiny_context: SimContext) -> None:
    """The env's travel model and demand replay equal the runner's for the synthetic city."""
    rc = prepare(tiny_scenario)
    _same_inputs(tiny_context, rc.travel, rc.replay(tiny_scenario))


def test_context_matches_runner_on_nyc(shared_data: Path, tmp_path: Path) -> None:
    """On the real NYC data (zone centroids included) the env's travel model is the runner's."""
    import dataclasses

    sc = load_builtin("paper-nyc")
    sc = dataclasses.replace(sc, traffic=dataclasses.replace(sc.traffic, cache_dir=None))
    ctx = load_context(sc, shared_data)
    rc = prepare(sc, shared_data)
    _same_inputs(ctx, rc.travel, rc.replay(sc))
