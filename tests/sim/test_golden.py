"""Golden runs: fixed short runs give the stored figures on every platform, and the stored hashes on this one.

The figures (golden.json "figures": summary numbers, row counts, column sums) hold on every platform:
integers exactly, floats within `golden.REL_TOL`, so a case passes or fails everywhere and never skips
because a platform is new. The hashes (one record per platform, `golden.platform_key`) are the stricter
second check where this platform has a record: paper scenarios keep them bit for bit. Record with
`python tests/sim/golden.py --update` on the commit before a change, never to hide one (see golden.py).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from golden import CASES, diff, expected, figures, figures_diff, load_figures, platform_key, run_case


@pytest.fixture(scope="module")
def contexts() -> dict[str, Any]:
    """Prepared inputs shared by the cases of one built-in scenario."""
    return {}


@pytest.mark.parametrize("name", list(CASES))
def test_golden_run_unchanged(
    name: str, contexts: dict[str, Any], traffic_cache: Path, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    """A golden case gives the stored figures everywhere and, where its platform has a record, the stored hashes."""
    case = CASES[name]
    data = request.getfixturevalue("shared_data") if case.needs_data else None  # skips when absent
    stored = load_figures().get(name)
    assert stored, f"golden case {name} has no stored figures (python tests/sim/golden.py --update {name})"
    key = platform_key()
    mine, _ = expected(name, key)
    fp = run_case(case, tmp_path / name, data_dir=data, cache_dir=traffic_cache, contexts=contexts)
    moved = figures_diff(stored, figures(tmp_path / name))
    assert not moved, f"golden case {name}: figures changed (any platform):\n" + "\n".join(moved)
    if mine is not None:
        bad = diff(mine, fp)
        assert not bad, f"golden case {name} changed on platform {key}:\n" + "\n".join(bad)


def test_golden_cases_without_data_exist() -> None:
    """At least one golden case runs on the embedded demo city, so the golden test runs without real data."""
    assert any(not case.needs_data for case in CASES.values())


def test_figures_diff_is_exact_for_integers_and_relative_for_floats() -> None:
    """An integer figure off by one fails, a float within REL_TOL passes, one beyond it fails, a lost one fails."""
    stored = {"a": 10, "b": 1000.0, "c": 2.0, "d": 1}
    got = {"a": 11, "b": 1000.0 * (1 + 1e-9), "c": 2.0 * (1 + 1e-3)}
    assert [line.split(":")[0] for line in figures_diff(stored, got)] == ["a", "c", "d"]


def test_golden_diff_names_changed_and_missing_keys() -> None:
    """`diff` reports a changed value and a missing key, and ignores a new key."""
    stored = {"summary.a": 1, "summary.b": 2.5, "x.parquet:c": "ab"}
    got = {"summary.a": 1, "summary.b": 2.5000000000000004, "summary.new": 3}
    assert diff(stored, got) == ["summary.b: 2.5000000000000004 != stored 2.5", "x.parquet:c: missing (was 'ab')"]


def test_platform_key_is_stable_in_a_process() -> None:
    """The platform key is 16 hex digits and the same on every call."""
    key = platform_key()
    assert key == platform_key() and len(key) == 16 and int(key, 16) >= 0
