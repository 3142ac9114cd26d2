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


@pytest.fixture(scope="module")
def finished_sweep(scenario_file: Path) -> Path:
    """A finished one-run sweep of the tiny scenario, run in this process."""
    sw = scenario_file.parent / "one.toml"
    sw.write_text(f'name = "one"\nbase = "{scenario_file}"\n[grid]\nseed = [1]\n', encoding="utf-8")
    out = scenario_file.parent / "sweep"
    assert main(["sweep", str(sw), "--out", str(out), "--workers", "0", "--quiet"]) == 0
    return out


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("extra", [[], ["--overwrite"]])
def test_run_into_a_sweep_folder_is_refused(
    extra: list[str], finished_sweep: Path, scenario_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`run --out SWEEP_DIR` is refused naming the sweep, also with --overwrite, and the sweep stays as it was."""
    before = _tree(finished_sweep)
    assert main(["run", str(scenario_file), "--out", str(finished_sweep), "--no-progress", *extra]) == 1
    assert "holds a sweep (sweep.json)" in _err(capsys)
    assert _tree(finished_sweep) == before


def test_sweep_into_a_run_folder_is_refused(
    finished_sweep: Path, scenario_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A sweep, search or reproduction into a folder holding a run is refused, naming the run, even with --resume."""
    run = next(p for p in (finished_sweep / "runs").iterdir() if (p / "summary.json").is_file())
    assert main(["sweep", str(finished_sweep / "sweep.toml"), "--out", str(run), "--resume", "--workers", "0",
                 "--quiet"]) == 1
    assert "holds a run (scenario.toml)" in _err(capsys)
    assert main(["reproduce", "paper", "--out", str(finished_sweep), "--quick"]) == 1
    assert "holds a sweep (sweep.json)" in _err(capsys)


def test_folder_markers_are_the_files_each_kind_writes() -> None:
    """The markers `evfleet.io.folder_kind` reads are the index files the sweep, search and reproduction write."""
    from evfleet.experiments.reproduce import INDEX_FILE
    from evfleet.experiments.search import SEARCH_FILE
    from evfleet.experiments.sweep import SWEEP_FILE
    from evfleet.io import FOLDER_MARKERS

    assert FOLDER_MARKERS == {SWEEP_FILE: "sweep", SEARCH_FILE: "search", INDEX_FILE: "reproduction"}
