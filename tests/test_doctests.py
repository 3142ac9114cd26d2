"""Every >>> example in the package's docstrings runs and prints what it shows (numba-compiled functions included).

The modules are found by scanning the source for `>>>`, so a new module's examples join the suite without
a list to update; importing happens in the test, not at collection.
"""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

import evfleet

SRC = Path(evfleet.__file__).parent


def _modules_with_examples() -> list[str]:
    names = []
    for path in sorted(SRC.rglob("*.py")):
        if ">>>" in path.read_text(encoding="utf-8"):
            rel = path.relative_to(SRC.parent).with_suffix("")
            names.append(".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts))
    return names


MODULES = _modules_with_examples()


def test_the_scan_finds_the_modules() -> None:
    """The scan sees the package (a broken scan would pass every other test here by finding nothing)."""
    assert len(MODULES) >= 40 and "evfleet.io" in MODULES and "evfleet.battery.kernel" in MODULES


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name: str) -> None:
    """Every docstring example of the module passes under doctest, and the module has at least one."""
    module = importlib.import_module(name)
    result = doctest.testmod(module, raise_on_error=False, verbose=False, report=True)
    assert result.attempted > 0, f"{name}: `>>>` in the source but no example found by doctest"
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed (see stdout)"
