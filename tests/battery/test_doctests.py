"""The >>> examples in the battery modules' docstrings run and give the printed results."""

from __future__ import annotations

import doctest
from types import ModuleType

import pytest

from evfleet.battery import arrays, presets, state


@pytest.mark.parametrize("module", [arrays, presets, state], ids=lambda m: m.__name__)
def test_docstring_examples(module: ModuleType) -> None:
    """Every docstring example of the module passes under doctest."""
    result = doctest.testmod(module, raise_on_error=False, verbose=False)
    assert result.attempted > 0
    assert result.failed == 0
