"""Never silently wrong, round two: every option, value and file is checked where it enters, in one clear line.

Each test states one class: options checked before any work, `scenario validate` making the checks `run`
makes, folder kinds that never mix, files read back verified.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from evfleet.cli import main
from evfleet.config import load_builtin


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The demo city, 6 vehicles for half a day, as a TOML file a user would pass (travel model cached)."""
    d = tmp_path_factory.mktemp("checked")
    sc = load_builtin("demo").with_overrides(
        {"clock.horizon_days": 0.5, "fleet.size": 6, "traffic.cache_dir": str(d / "cache")}
    )
    p = d / "tiny.toml"
    p.write_text(sc.to_toml(), encoding="utf-8")
    return p


def _err(capsys: pytest.CaptureFixture[str]) -> str:
    return capsys.readouterr().err


@pytest.mark.parametrize(("argv", "option"), [
    (["traffic", "evaluate", "M.npz", "T.parquet", "--samples-per-trip", "0"], "--samples-per-trip"),
    (["data", "download", "nyc", "--service", "yellow", "--month", "2019-01", "--timeout", "0"], "--timeout"),
    (["data", "download", "nyc", "--service", "yellow", "--month", "2019-01", "--retries", "-1"], "--retries"),
    (["sweep", "S.toml", "--out", "OUT", "--workers", "-1"], "--workers"),
    (["reproduce", "paper", "--out", "OUT", "--workers", "-1"], "--workers"),
    (["rl", "evaluate", "--model", "M.zip", "--episodes", "0"], "--episodes"),
    (["rl", "train", "--scenario", "demo", "--out", "OUT", "--n-envs", "0"], "--n-envs"),
    (["run", "demo", "--out", "OUT", "--days", "nan"], "--days"),
    (["run", "demo", "--out", "OUT", "--tick", "0"], "--tick"),
])
def test_options_are_checked_before_any_work(
    argv: list[str], option: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A count below its minimum or a timeout that is not positive exits 2 naming the option, writing nothing."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert f"argument {option}" in _err(capsys)
    assert list(tmp_path.iterdir()) == []


def test_validate_makes_the_checks_run_makes(
    scenario_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A share that thins away every trip fails `scenario validate` with the line `run` gives, not a traceback."""
    assert main(["scenario", "validate", str(scenario_file)]) == 0
    assert "19,967 trips per 14-day demand period" in capsys.readouterr().out
    bad = tmp_path / "thin.toml"
    bad.write_text(scenario_file.read_text(encoding="utf-8").replace("share = 1.0", "share = 1e-9"),
                   encoding="utf-8")
    assert main(["scenario", "validate", str(bad)]) == 1
    line = _err(capsys).strip()
    assert "demand.share = 1e-09 keeps none of the 19,967 trips" in line
    assert main(["run", str(bad), "--no-progress"]) == 1
    assert _err(capsys).strip().splitlines()[-1] == line
