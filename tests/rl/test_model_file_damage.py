"""A model archive cut short or altered is one ModelFileError naming the file and what is wrong with it."""

from __future__ import annotations

from pathlib import Path

import pytest

from evfleet.cli import main
from evfleet.errors import ModelFileError
from evfleet.rl.modelfile import read_metadata, resolve_model_path

SHIPPED = resolve_model_path("paper-nyc-per-vehicle")


@pytest.mark.parametrize("keep", [0.1, 0.5, 0.9, 0.999])
def test_a_truncated_model_is_named_as_truncated(keep: float, tmp_path: Path) -> None:
    """A model zip cut to a share of its bytes is reported as truncated or damaged, never as another tool's file."""
    data = SHIPPED.read_bytes()
    cut = tmp_path / "cut.zip"
    cut.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(ModelFileError, match=r"cut\.zip: not a whole .*truncated or damaged\?"):
        read_metadata(cut)


def test_an_altered_model_fails_its_crc(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """One flipped byte in a member is found by the archive's CRC, and `rl evaluate` says so in one line."""
    data = bytearray(SHIPPED.read_bytes())
    data[1000] ^= 0xFF
    bad = tmp_path / "flip.zip"
    bad.write_bytes(bytes(data))
    read_metadata(SHIPPED)  # the shipped file itself passes
    assert main(["rl", "evaluate", "--model", str(bad), "--episodes", "1"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.endswith("flip.zip: damaged: member data fails its CRC check (truncated or altered)")
    assert len(err.splitlines()) == 1
