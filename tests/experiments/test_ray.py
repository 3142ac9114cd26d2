"""The Ray path: a loopback-only local Ray instance runs a sweep with the same results as the local pool."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from evfleet.config.sweep import SweepConfig
from evfleet.errors import DependencyNotInstalled
from evfleet.experiments.executor import LocalPoolExecutor, RayExecutor
from evfleet.experiments.sweep import run_sweep

#: Summary keys that depend on the machine, not on the simulation.
_TIMING_KEYS = ("wall_time_s",)


def test_missing_ray_gives_the_install_command(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without Ray, asking for the Ray executor says exactly which pip command installs it."""
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(DependencyNotInstalled, match=r'pip install "evfleet\[distributed\]"'):
        RayExecutor("auto")


@pytest.fixture(scope="module")
def ray_session() -> Iterator[Any]:
    """A local Ray instance with 2 CPUs bound to 127.0.0.1 (no dashboard), shut down after the module."""
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False,
             configure_logging=False)
    yield ray
    ray.shutdown()


def _summaries(res: Any) -> dict[int, dict[str, Any]]:
    return {i: {k: v for k, v in (o.summary or {}).items() if k not in _TIMING_KEYS} for i, o in res.outcomes.items()}


def test_ray_sweep_equals_local_pool(tmp_path: Path, ray_session: Any) -> None:
    """A 4-run sweep (2 seeds x 2 port counts) on Ray gives the local pool's summaries, run by run."""
    cfg = SweepConfig(
        name="ray-vs-pool", base="demo",
        overrides=(("clock.horizon_days", 1.0), ("fleet.size", 12), ("output.vehicle_daily", False)),
        grid=(("seed", (3, 4)), ("stations[0].ports", (2, 4))),
    )
    with RayExecutor() as ex:
        assert ex.n_workers == 2
        on_ray = run_sweep(cfg, tmp_path / "ray", executor=ex, progress=False)
    with LocalPoolExecutor(2) as pool:
        local = run_sweep(cfg, tmp_path / "pool", executor=pool, progress=False)
    assert on_ray.n_complete == local.n_complete == 4
    assert _summaries(on_ray) == _summaries(local)
    workers = {o.worker for o in on_ray.outcomes.values()}
    assert len(workers) >= 1 and all(w.split(":")[-1].isdigit() for w in workers)
    assert all((tmp_path / "ray" / "runs" / r.run_id / "summary.json").is_file() for r in on_ray.runs)
