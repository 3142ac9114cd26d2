"""A run killed (SIGKILL) mid-way and resumed with `evfleet run --resume` equals an uninterrupted run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest


@pytest.mark.slow
def test_killed_run_resumes_identically(tmp_path: Path) -> None:
    """SIGKILL after a checkpoint, then --resume: the summary (but wall time) and every table match a full run."""
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    base = [sys.executable, "-m", "evfleet", "run", "--scenario", "demo", "--years", "1", "--checkpoint-every",
            "20", "--no-progress"]
    full, cut = tmp_path / "full", tmp_path / "cut"
    subprocess.run([*base, "--out", str(full)], env=env, check=True, capture_output=True, timeout=600)
    proc = subprocess.Popen([*base, "--out", str(cut)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    meta = cut / "checkpoint" / "meta.json"
    t0 = time.time()
    while time.time() - t0 < 300:
        if meta.is_file() and json.loads(meta.read_text())["t_s"] >= 100 * 86_400:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    if (cut / "summary.json").exists():
        pytest.skip("the run finished before it could be killed (machine too fast for this horizon)")
    subprocess.run([sys.executable, "-m", "evfleet", "run", "--resume", str(cut), "--no-progress"], env=env,
                   check=True, capture_output=True, timeout=600)
    a = json.loads((full / "summary.json").read_text())
    b = json.loads((cut / "summary.json").read_text())
    a.pop("wall_time_s")
    b.pop("wall_time_s")
    assert a == b
    for name in ("timeseries", "vehicles_daily", "jobs", "sessions", "strandings", "power_hist"):
        assert pq.read_table(full / f"{name}.parquet").equals(pq.read_table(cut / f"{name}.parquet")), name
