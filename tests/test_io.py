"""The I/O module: atomic publication, umask modes, temp cleanup, folder locks, the run-file registry."""

from __future__ import annotations

import multiprocessing as mp
import os
import stat
from pathlib import Path

import pytest

from evfleet import io
from evfleet.errors import ConfigError


def test_atomic_write_failure_keeps_the_old_file_and_no_temp(tmp_path: Path) -> None:
    """A writer that fails half-way leaves the previous content and no hidden temporary file."""
    target = tmp_path / "x.json"
    io.write_json(target, {"a": 1})
    with pytest.raises(RuntimeError), io.atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert target.read_text() == '{\n  "a": 1\n}\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.json"]


def test_files_follow_the_process_umask(tmp_path: Path) -> None:
    """Published files get 0666 & ~umask (mkstemp's 0600 is not used)."""
    old = os.umask(0o022)
    try:
        p = io.write_text(tmp_path / "a.txt", "x")
        q = io.write_rows([{"a": 1}], tmp_path / "t.parquet", tmp_path / "t.csv")
        del q
    finally:
        os.umask(old)
    for name in ("a.txt", "t.parquet", "t.csv"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644, name
    assert p.read_text() == "x"


def test_json_non_finite_becomes_null(tmp_path: Path) -> None:
    """NaN and inf are written as null (valid JSON), not as bare NaN."""
    p = io.write_json(tmp_path / "s.json", {"x": float("nan"), "y": [float("inf"), 1.5]})
    assert p.read_text().split() == ["{", '"x":', "null,", '"y":', "[", "null,", "1.5", "]", "}"]


def test_remove_temp_files_only_touches_temp_names(tmp_path: Path) -> None:
    """Leftover `.NAME.PID.RANDOM.tmp` files are removed (also in sub-folders); other files stay."""
    (tmp_path / "checkpoint").mkdir()
    left = [tmp_path / ".timeseries.parquet.1.ab.tmp", tmp_path / "checkpoint" / ".state.npz.2.cd.tmp"]
    for p in left:
        p.write_bytes(b"x")
    keep = [tmp_path / "summary.json", tmp_path / "notes.tmp", tmp_path / ".hidden"]
    for p in keep:
        p.write_bytes(b"x")
    assert sorted(io.remove_temp_files(tmp_path)) == sorted(left)
    assert all(p.exists() for p in keep) and not any(p.exists() for p in left)


def _try_lock(folder: str, q: mp.Queue) -> None:  # type: ignore[type-arg]
    try:
        with io.folder_lock(folder):
            q.put("locked")
    except io.FolderBusyError as exc:
        q.put(str(exc))


def test_folder_lock_refuses_a_second_process(tmp_path: Path) -> None:
    """While one process holds a folder's lock, another is refused with the owner's pid; after, it gets it."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    with io.folder_lock(tmp_path):
        p = ctx.Process(target=_try_lock, args=(str(tmp_path), q))
        p.start()
        p.join(30)
        msg = q.get(timeout=5)
    assert f"pid {os.getpid()}" in msg and str(tmp_path) in msg
    p = ctx.Process(target=_try_lock, args=(str(tmp_path), q))
    p.start()
    p.join(30)
    assert q.get(timeout=5) == "locked"


def test_clear_run_files_removes_registered_names_only(tmp_path: Path) -> None:
    """`--overwrite` clearing removes every registered run file and the checkpoint, and nothing else."""
    for f in io.RUN_FILES:
        if f.name == io.CHECKPOINT_DIR:
            (tmp_path / f.name).mkdir()
            (tmp_path / f.name / "state.npz").write_bytes(b"x")
        else:
            (tmp_path / f.name).write_bytes(b"x")
    (tmp_path / "mine.txt").write_text("user file")
    removed = io.clear_run_files(tmp_path)
    assert removed[0] == io.SUMMARY_FILE and set(removed) == io.run_file_names()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


def test_out_that_is_a_file_or_an_input_is_refused(tmp_path: Path) -> None:
    """An existing file as an output folder, an input as an output, and a run file as an output are refused."""
    f = tmp_path / "f.txt"
    f.write_text("x")
    with pytest.raises(ConfigError, match="exists and is a file"):
        io.check_out_dir_writable(f)
    with pytest.raises(ConfigError, match="is also an input"):
        io.refuse_overwrite_of(f, [tmp_path / "." / "f.txt"])
    (tmp_path / io.SUMMARY_FILE).write_text("{}")
    with pytest.raises(ConfigError, match="run folder"):
        io.refuse_overwrite_of(tmp_path / io.TIMESERIES_FILE, [])
    with pytest.raises(ConfigError, match="is a folder"):
        io.check_file_writable(tmp_path)


def test_read_only_folder_is_refused_before_work(tmp_path: Path) -> None:
    """A folder the process cannot write is refused up front (write bit removed; skipped as root, who may write)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as root: a removed write bit does not stop writes "
                        "(tests/experiments/test_run_ownership.py uses a read-only tmpfs instead)")
        with pytest.raises(ConfigError, match="cannot write"):
            io.check_out_dir_writable(ro / "run")
    finally:
        ro.chmod(0o755)


def test_summary_keys_are_defined_once() -> None:
    """The typed Summary of experiments.rundir and the search's numeric keys come from io.SUMMARY_KEYS."""
    import dataclasses

    from evfleet.config.sweep import SUMMARY_NUMERIC_KEYS
    from evfleet.experiments.rundir import Summary

    assert {f.name for f in dataclasses.fields(Summary)} - {"extra", "economics"} == set(io.SUMMARY_KEYS)
    assert "soh_yearly" not in SUMMARY_NUMERIC_KEYS and "revenue_total" in SUMMARY_NUMERIC_KEYS
