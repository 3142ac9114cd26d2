"""CI runs every tier: `.ci/run` holds the README's test command verbatim, then the slow tier."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_the_readme_command_then_the_slow_tier() -> None:
    """The README's test command is a line of .ci/run, and a later line runs `pytest -m slow`."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    command = next(ln.strip() for ln in readme.splitlines() if ln.strip().endswith("-m pytest"))
    lines = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()]
    assert command in lines, f".ci/run does not run the README's test command {command!r}"
    later = lines[lines.index(command) + 1:]
    assert any(re.search(r"-m pytest -m slow\b", ln) and not ln.startswith("#") for ln in later)
