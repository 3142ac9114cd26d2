"""Golden runs: fingerprints of a few fixed short runs, compared with values stored before a refactor.

A fingerprint is every summary.json field (except the wall time) plus one sha256 per column of every
Parquet table of the run directory (values cast to float64/int64, so a narrower dtype with the same values
keeps its hash). Comparison is key by key over the stored keys: a new summary field or a new column does
not fail, a changed value does, and the message names the case and the keys that differ.

    from golden import CASES, fingerprint, run_case, diff     # (tests/sim is on sys.path in the tests)
    python tests/sim/golden.py --update                      # re-pin golden.json (never for paper scenarios)

Paper scenarios are a contract: re-pin only for a change whose issue says results move, and say so in the
commit message.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

GOLDEN_FILE = Path(__file__).with_name("golden.json")

#: summary.json fields that are not results (they vary from run to run).
VOLATILE_SUMMARY_KEYS = frozenset({"wall_time_s"})


@dataclass(frozen=True)
class GoldenCase:
    """A fixed short run: a built-in scenario, its horizon and dotted-path overrides."""

    builtin: str
    days: float
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def needs_data(self) -> bool:
        """The case reads real trip files (../shared/data)."""
        return self.builtin != "demo"


CASES: dict[str, GoldenCase] = {
    "paper-nyc-14d": GoldenCase("paper-nyc", 14.0, {"output.event_log": True}),
    "paper-nyc-14d-literal": GoldenCase("paper-nyc", 14.0, {"output.event_log": True, "policy.range_check": False}),
    "paper-nyc-14d-threshold": GoldenCase(
        "paper-nyc", 14.0,
        {"output.event_log": True, "policy.name": "threshold", "policy.low_soc": 0.3, "policy.high_soc": 0.9},
    ),
    "paper-nyc-7d-batch": GoldenCase("paper-nyc", 7.0, {"output.event_log": True, "policy.dispatch": "batch"}),
    "paper-chicago-1d": GoldenCase("paper-chicago", 1.0, {"output.event_log": True}),
    "demo": GoldenCase("demo", 7.0, {"output.event_log": True}),
    "demo-grid-limit-batch": GoldenCase(
        "demo", 3.0, {"output.event_log": True, "grid.limit_kw": 150.0, "policy.dispatch": "batch"}
    ),
}


def column_sha256(col: pa.ChunkedArray | pa.Array) -> str:
    """sha256 of a column's values: numbers as float64 or int64 (booleans as int64), text as UTF-8 lines."""
    arr = col.to_numpy(zero_copy_only=False) if hasattr(col, "to_numpy") else np.asarray(col)
    arr = np.asarray(arr)
    if arr.dtype.kind == "f":
        data = np.ascontiguousarray(arr, dtype=np.float64).tobytes()
    elif arr.dtype.kind in "iub":
        data = np.ascontiguousarray(arr, dtype=np.int64).tobytes()
    else:
        data = "\n".join(map(str, arr.tolist())).encode()
    return hashlib.sha256(data).hexdigest()


def fingerprint(run_dir: Path) -> dict[str, Any]:
    """{"summary.KEY": value, "FILE.parquet:COLUMN": sha256} of a finished run directory."""
    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    out: dict[str, Any] = {f"summary.{k}": v for k, v in sorted(summary.items()) if k not in VOLATILE_SUMMARY_KEYS}
    for path in sorted(run_dir.glob("*.parquet")):
        table = pq.read_table(path)
        out[f"{path.name}:#rows"] = table.num_rows
        for name in table.column_names:
            out[f"{path.name}:{name}"] = column_sha256(table.column(name))
    return out


def diff(expected: dict[str, Any], actual: dict[str, Any]) -> list[str]:
    """Lines naming every stored key whose value changed or disappeared (new keys are allowed)."""
    lines = []
    for key, want in expected.items():
        if key not in actual:
            lines.append(f"{key}: missing (was {want!r})")
        elif actual[key] != want:
            lines.append(f"{key}: {actual[key]!r} != stored {want!r}")
    return lines


def run_case(case: GoldenCase, out_dir: Path, *, data_dir: Path | None, cache_dir: Path,
             contexts: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run a golden case into out_dir (the `evfleet run` path) and return its fingerprint.

    Args:
        case: the case.
        out_dir: the run directory to write.
        data_dir: the real-data root (for cases that need it).
        cache_dir: traffic-model cache folder (fits are shared between cases of one city).
        contexts: a dict to reuse prepared inputs in (keyed by built-in name).
    """
    from evfleet.config import load_builtin
    from evfleet.experiments.runner import prepare, run_scenario

    # job rows on: the stored fingerprints include jobs.parquet (written by default before issue 18)
    over = {"clock.horizon_days": case.days, "traffic.cache_dir": str(cache_dir), "output.job_outcomes": True,
            **case.overrides}
    sc = load_builtin(case.builtin).with_overrides(over)
    contexts = {} if contexts is None else contexts
    if case.builtin not in contexts:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the fit reports zones without trips (expected for these data)
            contexts[case.builtin] = prepare(sc, data_dir)
    run_scenario(sc, out_dir, context=contexts[case.builtin])
    return fingerprint(out_dir)


def load_golden() -> dict[str, dict[str, Any]]:
    """The stored fingerprints, by case name."""
    return json.loads(GOLDEN_FILE.read_text(encoding="utf-8"))


def main(argv: list[str] | None = None) -> int:
    """Print (or with --update, store) the fingerprints of the golden cases."""
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[3] / "shared" / "data")
    ap.add_argument("--update", action="store_true", help=f"write {GOLDEN_FILE.name}")
    ap.add_argument("cases", nargs="*", help="case names (default: all)")
    args = ap.parse_args(argv)
    names = args.cases or list(CASES)
    stored = load_golden() if GOLDEN_FILE.is_file() else {}
    contexts: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            fp = run_case(CASES[name], Path(tmp) / name, data_dir=args.data, cache_dir=Path(tmp) / "traffic",
                          contexts=contexts)
            bad = diff(stored.get(name, {}), fp)
            print(f"{name}: {'same' if not bad else f'{len(bad)} keys differ'}", file=sys.stderr)
            for line in bad:
                print("  " + line, file=sys.stderr)
            stored[name] = fp
    if args.update:
        GOLDEN_FILE.write_text(json.dumps(stored, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))
    raise SystemExit(main())
