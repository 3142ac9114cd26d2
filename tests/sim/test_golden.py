"""Golden runs: fixed short runs give the summary and output-table hashes stored before any refactor.

The stored values (golden.json) were taken on main before the kernel-state refactor, one record per
platform (`golden.platform_key`: results are bit-identical on a machine, not across CPUs and library
versions); paper scenarios must keep them bit for bit. Record a platform with `python tests/sim/golden.py
--update` on the commit before a change, never to hide one (see golden.py).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from golden import CASES, diff, expected, platform_key, run_case


@pytest.fixture(scope="module")
def contexts() -> dict[str, Any]:
    """Prepared inputs shared by the cases of one built-in scenario."""
    return {}


@pytest.mark.parametrize("name", list(CASES))
def test_golden_run_unchanged(
    name: str, contexts: dict[str, Any], traffic_cache: Path, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    """A golden case's summary fields and output-table column hashes equal the stored ones."""
    case = CASES[name]
    data = request.getfixturevalue("shared_data") if case.needs_data else None  # skips when absent
    key = platform_key()
    mine, every = expected(name, key)
    fp = run_case(case, tmp_path / name, data_dir=data, cache_dir=traffic_cache, contexts=contexts)
    if mine is not None:
        bad = diff(mine, fp)
        assert not bad, f"golden case {name} changed on platform {key}:\n" + "\n".join(bad)
    elif not any(not diff(other, fp) for other in every):
        pytest.skip(f"golden case {name}: no record for platform {key} and no other platform's matches; record "
                    "one on the commit before a change (python tests/sim/golden.py --update)")


def test_golden_diff_names_changed_and_missing_keys() -> None:
    """`diff` reports a changed value and a missing key, and ignores a new key."""
    stored = {"summary.a": 1, "summary.b": 2.5, "x.parquet:c": "ab"}
    got = {"summary.a": 1, "summary.b": 2.5000000000000004, "summary.new": 3}
    assert diff(stored, got) == ["summary.b: 2.5000000000000004 != stored 2.5", "x.parquet:c: missing (was 'ab')"]


def test_platform_key_is_stable_in_a_process() -> None:
    """The platform key is 16 hex digits and the same on every call."""
    key = platform_key()
    assert key == platform_key() and len(key) == 16 and int(key, 16) >= 0
