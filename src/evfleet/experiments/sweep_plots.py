"""The Pareto plot of a sweep or policy search (matplotlib imported inside the functions only).

Points are runs (or search trials) on the indicators; the non-dominated ones are outlined and
reference policies (80-20, a learned PPO policy) are drawn as labelled stars. With three indicators
the figure has two panels sharing the first indicator as x axis (revenue vs median SoH, revenue vs
peak grid power), each coloured by the indicator it does not show.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from evfleet.arrays import B8, F64
from evfleet.errors import DependencyNotInstalled

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Axis labels of the usual summary keys.
AXIS_LABELS = {
    "revenue_total": "fleet revenue over the horizon",
    "soh_median_end": "median SoH at the horizon",
    "grid_peak_kw": "peak grid power (kW)",
    "grid_p95_kw": "95th-percentile grid power (kW)",
    "hours_above_limit": "hours above the grid limit",
    "jobs_completed": "jobs completed",
    "strandings": "strandings",
}


def _label(name: str, maximize: bool) -> str:
    return f"{AXIS_LABELS.get(name, name)} ({'higher' if maximize else 'lower'} is better)"


def plot_pareto(
    values: npt.ArrayLike,
    names: Sequence[str],
    maximize: Sequence[bool],
    front: npt.ArrayLike,
    ref_values: npt.ArrayLike | None = None,
    ref_labels: Sequence[str] = (),
    *,
    title: str = "",
) -> Figure:
    """Draw runs on 1 to 3 indicators with the Pareto front outlined and references starred.

    Args:
        values: shape (n_runs, n_objectives), the indicators of each completed run.
        names: the indicator (summary key) of each column.
        maximize: per column, True when larger is better.
        front: shape (n_runs,), True for the non-dominated runs.
        ref_values: shape (n_refs, n_objectives), reference policies' indicators.
        ref_labels: one label per reference row.
        title: figure title.

    Returns:
        The figure (object API, no pyplot state).
    """
    try:
        from matplotlib.figure import Figure
    except ImportError:
        raise DependencyNotInstalled("matplotlib", "plot") from None
    v = np.asarray(values, dtype=np.float64).reshape(-1, len(names))
    f = np.asarray(front, dtype=bool).reshape(-1)
    rv = np.zeros((0, len(names))) if ref_values is None else np.asarray(ref_values, dtype=np.float64)
    rv = rv.reshape(-1, len(names))
    k = len(names)
    if k not in (1, 2, 3):
        raise ValueError(f"plot_pareto draws 1 to 3 indicators, got {k}")
    panels = [(0, 1, 2), (0, 2, 1)] if k == 3 else [(0, 1, None)] if k == 2 else [(None, 0, None)]
    fig = Figure(figsize=(6.4 * len(panels), 4.8), dpi=100, layout="constrained")
    for i, (xi, yi, ci) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1)
        _panel(fig, ax, v, f, rv, ref_labels, names, maximize, xi, yi, ci)
    if title:
        fig.suptitle(title)
    return fig


def _panel(
    fig: Figure, ax: Axes, v: F64, front: B8, rv: F64,
    ref_labels: Sequence[str], names: Sequence[str], maximize: Sequence[bool],
    xi: int | None, yi: int, ci: int | None,
) -> None:
    x = v[:, xi] if xi is not None else np.arange(len(v), dtype=np.float64)
    y = v[:, yi]
    rest = ~front
    kw: dict[str, object] = {}
    if ci is not None and len(v):
        kw = {"c": v[:, ci], "cmap": "viridis"}
        finite = v[:, ci][np.isfinite(v[:, ci])]
        if len(finite):
            kw.update(vmin=float(finite.min()), vmax=float(finite.max()))
    else:
        kw = {"color": "tab:blue"}

    def sub(mask: B8) -> dict[str, object]:
        return {key: (val[mask] if isinstance(val, np.ndarray) else val) for key, val in kw.items()}

    sc = None
    if rest.any():
        sc = ax.scatter(x[rest], y[rest], s=22, alpha=0.55, linewidths=0, label="run", **sub(rest))  # type: ignore[arg-type]
    if front.any():
        sc = ax.scatter(x[front], y[front], s=46, edgecolors="black", linewidths=1.2, label="Pareto front",
                        **sub(front))  # type: ignore[arg-type]
    if sc is not None and ci is not None:
        cb = fig.colorbar(sc, ax=ax)
        cb.set_label(_label(names[ci], maximize[ci]))
    for j, lab in enumerate(ref_labels[: len(rv)]):
        rx = rv[j, xi] if xi is not None else -1.0
        ax.scatter([rx], [rv[j, yi]], marker="*", s=240, color="tab:red", edgecolors="black", linewidths=0.8,
                   zorder=5, label=lab if j == 0 or lab != ref_labels[0] else None)
        ax.annotate(lab, (rx, rv[j, yi]), textcoords="offset points", xytext=(7, 7), fontsize=9, color="tab:red")
    ax.set_xlabel(_label(names[xi], maximize[xi]) if xi is not None else "trial")
    ax.set_ylabel(_label(names[yi], maximize[yi]))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)


def png_bytes(fig: Figure) -> bytes:
    """A figure (e.g. `plot_pareto`'s) rendered to PNG bytes (Agg canvas, no display needed)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


__all__ = ["AXIS_LABELS", "plot_pareto", "png_bytes"]
