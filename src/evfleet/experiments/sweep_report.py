"""The sweep and search section of `evfleet report`: the table of runs and the Pareto plot, as HTML."""

from __future__ import annotations

import base64
import html
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evfleet.arrays import B8, F64
from evfleet.errors import DataError
from evfleet.experiments.pareto import pareto_mask
from evfleet.experiments.sweep import SWEEP_FILE, TABLE_COLUMNS, TABLE_STEM
from evfleet.io import SUMMARY_FILE, read_rows

#: The paper's three indicators and their directions: the axes of the sweep Pareto plot.
INDICATORS = (("revenue_total", True), ("soh_median_end", True), ("grid_peak_kw", False))


@dataclass(frozen=True)
class _Front:
    names: list[str]
    maximize: list[bool]
    values: F64
    front: B8
    labels: list[str]
    ref_values: F64
    ref_labels: list[str]


def _front_from_rows(rows: Sequence[Mapping[str, Any]], names: Sequence[str], maximize: Sequence[bool]) -> _Front:
    pts, labels, refs, ref_labels = [], [], [], []
    for r in rows:
        if r.get("status") != "complete":
            continue
        vals = [_num(r.get(n)) for n in names]
        if r.get("role") == "reference":
            refs.append(vals)
            ref_labels.append(str(r.get("label") or r.get("run_id")))
        else:
            pts.append(vals)
            labels.append(str(r.get("run_id")))
    v = np.asarray(pts, dtype=np.float64).reshape(-1, len(names))
    rv = np.asarray(refs, dtype=np.float64).reshape(-1, len(names))
    front = pareto_mask(v, maximize) if len(v) else np.zeros(0, dtype=bool)
    return _Front(list(names), list(maximize), v, front, labels, rv, ref_labels)


def _num(v: Any) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def _e(v: object) -> str:
    return html.escape(str(v), quote=True)


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return ""
        return f"{v:.4g}" if abs(v) < 1e4 else f"{v:,.0f}"
    return str(v)


def sweep_report_section(sweep_dir: str | os.PathLike[str], *, max_rows: int = 500) -> str:
    """An HTML fragment for `evfleet report`: the sweep (or search) table and the Pareto plot.

    Works on a sweep directory (sweep.json) and a search directory (search.json). The fragment is a
    `<section>` with an `<h2>`, a table of runs (overrides, status, indicators; Pareto members marked)
    and the Pareto figure as an embedded PNG (`sweep_plots.plot_pareto`), so it needs no other files.

    Args:
        sweep_dir: the sweep or search directory.
        max_rows: at most this many rows are shown (the Parquet/CSV table has them all).

    Raises:
        DataError: not a sweep or search directory, or its table is unreadable.
    """
    root = Path(sweep_dir)
    if (root / "search.json").is_file():
        meta = json.loads((root / "search.json").read_text(encoding="utf-8"))
        rows = read_rows(root / "trials.parquet")
        objectives = [(o["key"], o["direction"] == "maximize") for o in meta.get("objectives", [])]
        param_cols = list(meta.get("param_paths", []))
        kind = "search"
    elif (root / SWEEP_FILE).is_file():
        meta = json.loads((root / SWEEP_FILE).read_text(encoding="utf-8"))
        rows = read_rows(root / f"{TABLE_STEM}.parquet")
        objectives = list(INDICATORS)
        cols = [p if p not in TABLE_COLUMNS else f"override:{p}" for p in meta.get("override_paths", [])]
        # Show the overrides that differ between runs; the common ones are in sweep.toml.
        param_cols = [c for c in cols if len({json.dumps(r.get(c), sort_keys=True) for r in rows}) > 1]
        kind = "sweep"
    else:
        raise DataError(f"{root}: neither {SWEEP_FILE} nor search.json found; not a sweep or search directory")
    names = [n for n, _ in objectives]
    maxi = [m for _, m in objectives]
    fr = _front_from_rows(rows, names, maxi)
    on_front = {lab for lab, f in zip(fr.labels, fr.front, strict=True) if f}
    n_ok = sum(r.get("status") == "complete" for r in rows)
    n_fail = sum(r.get("status") == "failed" for r in rows)
    title = f"{'Policy search' if kind == 'search' else 'Sweep'}: {meta.get('name', root.name)}"
    parts = [f'<section id="{kind}"><h2>{_e(title)}</h2>']
    parts.append(
        f'<p class="meta">{len(rows)} runs: {n_ok} complete, {n_fail} failed'
        f"{', ' + str(len(rows) - n_ok - n_fail) + ' pending' if len(rows) - n_ok - n_fail else ''}; "
        f"{int(fr.front.sum())} on the Pareto front of {', '.join(_e(n) for n in names)}. "
        f"Executor: {_e(meta.get('executor', '?'))}.</p>"
    )
    if len(fr.values) or len(fr.ref_values):
        try:
            from evfleet.experiments.sweep_plots import plot_pareto, png_bytes

            png = png_bytes(plot_pareto(fr.values, fr.names, fr.maximize, fr.front, fr.ref_values, fr.ref_labels))
        except ImportError as exc:
            parts.append(f'<p class="note">Pareto plot not drawn: {_e(exc)}</p>')
        else:
            b64 = base64.b64encode(png).decode()
            parts.append(
                f'<figure><img alt="Pareto front" src="data:image/png;base64,{b64}"><figcaption>'
                f"{'Trials' if kind == 'search' else 'Runs'} on {', '.join(_e(n) for n in names)}; the Pareto "
                "front (non-dominated runs) is outlined"
                f"{'; reference policies are starred' if len(fr.ref_values) else ''}.</figcaption></figure>"
            )
    head = ["run", *param_cols, "status", *names, "Pareto", "error"]
    if kind == "search":
        head = ["run", "role", *param_cols, "status", *names, "Pareto", "error"]
    body = []
    for r in rows[:max_rows]:
        rid = str(r.get("run_id"))
        label = str(r.get("label") or rid)
        cells = [f'<td class="text">{_e(label)}</td>']
        if kind == "search":
            cells.append(f'<td class="text">{_e(r.get("role", ""))}</td>')
        cells += [f"<td>{_e(_cell(r.get(c)))}</td>" for c in param_cols]
        cells.append(f'<td class="text">{_e(r.get("status"))}</td>')
        cells += [f"<td>{_e(_cell(r.get(n)))}</td>" for n in names]
        cells.append(f"<td>{'&#9733;' if rid in on_front and r.get('role') != 'reference' else ''}</td>")
        err = r.get("error") or ""
        cells.append(f'<td class="text">{_e(err[:200])}</td>')
        body.append("<tr>" + "".join(cells) + "</tr>")
    parts.append("<table><thead><tr>" + "".join(f"<th>{_e(h)}</th>" for h in head) + "</tr></thead><tbody>"
                 + "".join(body) + "</tbody></table>")
    if len(rows) > max_rows:
        parts.append(f'<p class="meta">First {max_rows} of {len(rows)} rows; the full table is in '
                     f"{_e(kind)} Parquet/CSV files.</p>")
    parts.append("</section>")
    return "\n".join(parts)


def sweep_run_dirs(sweep_dir: str | os.PathLike[str], *, front_only: bool = False) -> list[Path]:
    """The finished run directories of a sweep or search, in table order (for `evfleet report`).

    Args:
        sweep_dir: the sweep or search directory.
        front_only: only the runs on the Pareto front of the three indicators (a search's own front,
            plus its reference policies).

    Raises:
        DataError: not a sweep or search directory.
    """
    root = Path(sweep_dir)
    if (root / "search.json").is_file():
        rows = read_rows(root / "trials.parquet")
        keep = [r for r in rows if r.get("status") == "complete"
                and (not front_only or r.get("pareto") or r.get("role") == "reference")]
    elif (root / SWEEP_FILE).is_file():
        rows = [r for r in read_rows(root / f"{TABLE_STEM}.parquet") if r.get("status") == "complete"]
        if front_only and rows:
            front = pareto_mask([[_num(r.get(n)) for n, _ in INDICATORS] for r in rows], [m for _, m in INDICATORS])
            rows = [r for r, f in zip(rows, front, strict=True) if f]
        keep = rows
    else:
        raise DataError(f"{root}: neither {SWEEP_FILE} nor search.json found; not a sweep or search directory")
    dirs = list(dict.fromkeys(root / str(r["run_dir"]) for r in keep if r.get("run_dir")))
    return [d for d in dirs if (d / SUMMARY_FILE).is_file()]


def is_sweep_dir(path: str | os.PathLike[str]) -> bool:
    """Whether `path` is a sweep or search directory (for `evfleet report` to pick the section)."""
    p = Path(path)
    return (p / SWEEP_FILE).is_file() or (p / "search.json").is_file()


__all__ = ["INDICATORS", "is_sweep_dir", "sweep_report_section", "sweep_run_dirs"]
