"""A run killed (SIGKILL) mid-way and resumed with `evfleet run --resume` equals an uninterrupted run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

#: Child process: `evfleet run` that SIGKILLs itself right after writing its first checkpoint at or past day
#: 20, so the kill always lands mid-run, whatever the machine's speed (a timed kill from outside can miss).
_KILL_AFTER_CHECKPOINT = """
import os, signal, sys
import evfleet.experiments.runner as runner
from evfleet.cli import main
from evfleet.units import SECONDS_PER_DAY

write = runner.write_checkpoint

def write_then_die(out_dir, sim, *args, **kwargs):
    write(out_dir, sim, *args, **kwargs)
    if sim.t_s - sim.start_s >= 20 * SECONDS_PER_DAY:
        os.kill(os.getpid(), signal.SIGKILL)

runner.write_checkpoint = write_then_die
sys.exit(main(sys.argv[1:]))
"""

#: The paper's rule (stateless, compiled), the two forecast-driven LP policies (their hour-of-week forecasts,
#: running totals and plan in force are the policy state a resume must restore) and the shipped PPO model.
POLICIES = ["eighty-twenty", "cap-lp", "valley-lp", "ppo:paper-nyc-per-vehicle"]


@pytest.mark.slow
@pytest.mark.parametrize("policy", POLICIES)
def test_killed_run_resumes_identically(policy: str, tmp_path: Path) -> None:
    """SIGKILL after a checkpoint, then --resume: the summary (but wall time) and every table match a full run."""
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    args = ["run", "--scenario", "demo", "--days", "50", "--policy", policy, "--checkpoint-every", "20",
            "--no-progress"]
    full, cut = tmp_path / "full", tmp_path / "cut"
    subprocess.run([sys.executable, "-m", "evfleet", *args, "--out", str(full)], env=env, check=True,
                   capture_output=True, timeout=900)
    proc = subprocess.run([sys.executable, "-c", _KILL_AFTER_CHECKPOINT, *args, "--out", str(cut)], env=env,
                          capture_output=True, timeout=900)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    assert not (cut / "summary.json").exists()
    assert json.loads((cut / "checkpoint" / "meta.json").read_text())["t_s"] >= 20 * 86_400
    subprocess.run([sys.executable, "-m", "evfleet", "run", "--resume", str(cut), "--no-progress"], env=env,
                   check=True, capture_output=True, timeout=900)
    a = json.loads((full / "summary.json").read_text())
    b = json.loads((cut / "summary.json").read_text())
    a.pop("wall_time_s")
    b.pop("wall_time_s")
    assert a == b
    tables = sorted(p.name for p in full.glob("*.parquet"))
    assert tables == sorted(p.name for p in cut.glob("*.parquet")) and "timeseries.parquet" in tables
    for name in tables:
        assert pq.read_table(full / name).equals(pq.read_table(cut / name)), name
