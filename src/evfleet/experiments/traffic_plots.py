"""Plots of a travel-model evaluation: observed vs sampled travel times of the busiest pairs, error by bucket."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from evfleet.errors import DependencyNotInstalled
from evfleet.traffic.evaluate import PairSamples


def plot_traffic_evaluation(
    pairs: Sequence[PairSamples],
    mape_by_bucket: Mapping[str, float | None],
    out_dir: str | Path,
    *,
    title: str = "",
) -> list[Path]:
    """Write observed-vs-sampled travel-time histograms of `pairs` and the error per bucket as PNGs.

    Args:
        pairs: busiest pairs with their held-out and sampled durations (from `evaluate_model`).
        mape_by_bucket: median absolute percentage error of the expected duration per bucket label.
        out_dir: folder for the files (created).
        title: prefix of the figure titles (e.g. the model and held-out file names).

    Returns:
        Paths of the files written (`traffic_pairs.png`, `traffic_bucket_error.png`).

    Raises:
        DependencyNotInstalled: matplotlib is missing (install the `plot` extra).
    """
    try:
        from matplotlib.figure import Figure
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise DependencyNotInstalled("matplotlib", "plot") from None
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    n = max(len(pairs), 1)
    cols = min(4, n)
    rows = math.ceil(n / cols)
    fig: Any = Figure(figsize=(3.6 * cols, 2.8 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, p in zip(axes.ravel(), pairs, strict=False):
        obs_min = p.observed_s / 60.0
        sam_min = p.sampled_s / 60.0
        hi = float(np.quantile(np.r_[obs_min, sam_min], 0.99))
        bins = np.linspace(0.0, max(hi, 1.0), 40)
        ax.hist(obs_min, bins=bins, density=True, alpha=0.5, label=f"observed (n={obs_min.size})")
        ax.hist(sam_min, bins=bins, density=True, histtype="step", linewidth=1.5, label="sampled")
        ax.set_title(f"{p.origin} -> {p.dest}  KS {p.ks_duration:.3f}", fontsize=9)
        ax.set_xlabel("travel time (min)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7)
    for ax in axes.ravel()[len(pairs):]:
        ax.set_visible(False)
    fig.suptitle(f"{title} observed vs sampled travel times, busiest pairs".strip(), fontsize=10)
    path = out / "traffic_pairs.png"
    fig.savefig(path, dpi=110)
    written.append(path)

    labels = list(mape_by_bucket)
    values = [np.nan if mape_by_bucket[k] is None else 100.0 * float(mape_by_bucket[k] or 0.0) for k in labels]
    fig2: Any = Figure(figsize=(max(6.0, 0.6 * len(labels) + 2), 3.6), layout="constrained")
    ax2 = fig2.subplots()
    ax2.bar(range(len(labels)), values, color="tab:blue")
    ax2.set_xticks(range(len(labels)), labels, rotation=60, ha="right", fontsize=7)
    ax2.set_ylabel("median |E[duration] - mean| / mean (%)", fontsize=8)
    ax2.set_title(f"{title} expected-duration error by time bucket".strip(), fontsize=10)
    path2 = out / "traffic_bucket_error.png"
    fig2.savefig(path2, dpi=110)
    written.append(path2)
    return written
