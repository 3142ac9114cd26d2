"""The engine's first compile: detected from numba's cache, announced once, and done ahead by `evfleet compile`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from evfleet.cli import main
from evfleet.experiments import compile as C


def _in_fresh_process(code: str, cache: Path) -> str:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return out.stdout.strip().splitlines()[-1]


def test_an_empty_cache_is_not_a_compiled_engine(tmp_path: Path) -> None:
    """With NUMBA_CACHE_DIR pointing at an empty folder, engine_cached() is False (and importing compiles nothing)."""
    code = "from evfleet.experiments.compile import engine_cached; print(engine_cached())"
    assert _in_fresh_process(code, tmp_path / "numba") == "False"
    assert not any((tmp_path / "numba").rglob("*.nbi"))


def test_a_warm_cache_is_a_compiled_engine() -> None:
    """After compile_engine (a no-op once this checkout has compiled), engine_cached() is True."""
    C.compile_engine()
    assert C.engine_cached()


@pytest.mark.parametrize("cached", [False, True])
def test_run_announces_the_compile_only_on_a_cold_cache(
    cached: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`evfleet run` prints the first-run line (before any progress) exactly when the engine is not cached."""
    C.compile_engine()  # the run itself must not compile: this test is about the notice
    monkeypatch.setattr(C, "engine_cached", lambda: cached)
    assert main(["run", "--scenario", "demo", "--days", "0.05", "--no-progress", "--out", str(tmp_path / "r")]) == 0
    err = capsys.readouterr().err
    assert (C.first_run_notice() in err) is not cached
    if not cached:
        assert err.startswith(C.first_run_notice())


@pytest.mark.slow
def test_compile_from_an_empty_cache_gives_one_specialisation_per_kernel_function(tmp_path: Path) -> None:
    """`compile_engine` on an empty cache compiles every kernel function once; a run afterwards finds it cached."""
    code = (
        "import json, sys\n"
        "from numba.core.dispatcher import Dispatcher\n"
        "from evfleet.experiments.compile import compile_engine, engine_cached\n"
        "from evfleet.sim import kernel\n"
        "seconds = compile_engine()\n"
        "sigs = {k: len(d.signatures) for k, d in vars(kernel).items() if isinstance(d, Dispatcher) and d.signatures}\n"
        "print(json.dumps({'cached': engine_cached(), 'seconds': seconds, 'sigs': sigs}))\n"
    )
    got = json.loads(_in_fresh_process(code, tmp_path / "numba"))
    assert got["cached"] and got["seconds"] > 0
    assert {k: n for k, n in got["sigs"].items() if n != 1} == {}
    assert len(got["sigs"]) >= 40
    code = "from evfleet.experiments.compile import engine_cached; print(engine_cached())"
    assert _in_fresh_process(code, tmp_path / "numba") == "True"
