"""Architecture: the import-layer contracts of pyproject.toml hold (STYLE.md section 1)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest


def test_import_layers_hold() -> None:
    """Imports point downward only and heavy libraries stay in their layers (import-linter contracts)."""
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    if not Path(exe).exists():
        pytest.skip("import-linter is not installed (pip install 'evfleet[dev]')")
    root = Path(__file__).resolve().parents[1]
    res = subprocess.run([exe, "--no-cache"], cwd=root, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
