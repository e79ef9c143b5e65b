"""The report's plots, as PNG bytes: accuracy per configuration and validation curves per epoch.

matplotlib is imported only to draw (an optional dependency, the ``report`` extra), so that importing
the report stays cheap: Hydra instantiates its callback for every run.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from .gains import paper_figures
from .results import Group, stats
from .text import crop_label
from ..utils import encode_png

_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
            "#bcbd22", "#17becf", "#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd"]
_DPI = 100


def _colour(i: int) -> str:
    return _COLOURS[i % len(_COLOURS)]


def _figure(width: float, height: float = 4.8):
    return Figure(figsize=(width, height), dpi=_DPI, layout="constrained")


def _png(fig) -> bytes:
    """The figure rendered by Agg to RGBA, encoded by :func:`src.utils.encode_png` (the one PNG encoder)."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return encode_png(np.asarray(canvas.buffer_rgba()))


def plot_accuracy(group: Group) -> bytes:
    """Mean (dot), ± std (bar), min–max (whiskers), every job (small dots), the paper's range."""
    rows = group.rows
    fig = _figure(min(24.0, max(6.4, 1.6 + 0.62 * len(rows))))
    ax = fig.subplots()
    shown_paper = False
    for i, row in enumerate(rows):
        c = _colour(i)
        vals = [100.0 * v for v in (j.value("val/acc") for j in row.jobs) if v is not None]
        if not vals:
            ax.plot([i], [0], marker="x", color="#d62728", markersize=10, linestyle="none")
            continue
        s = stats(vals)
        std = s["std"] if math.isfinite(s["std"]) else 0.0
        ax.bar(i, 2 * std, bottom=s["mean"] - std, width=0.42, color=c, alpha=0.3, edgecolor=c,
               label="± std" if i == 0 else None)
        ax.vlines(i, s["min"], s["max"], color=c, linewidth=1.5, label="min–max" if i == 0 else None)
        ax.hlines([s["min"], s["max"]], i - 0.12, i + 0.12, color=c, linewidth=1.5)
        ax.plot([i], [s["mean"]], marker="o", color=c, markersize=7, linestyle="none",
                label="mean" if i == 0 else None)
        jitter = [(k - (len(vals) - 1) / 2) * 0.05 for k in range(len(vals))]
        ax.scatter([i + 0.28 + x for x in jitter], vals, s=9, color="black", alpha=0.6, zorder=3,
                   label="jobs" if i == 0 else None)
        figures = paper_figures(row)
        if figures:
            lo, mean, hi = figures
            ax.errorbar([i - 0.3], [mean], yerr=[[mean - lo], [hi - mean]], fmt="D", color="#d62728",
                        capsize=3, markersize=5, label=None if shown_paper else "paper (Table II)")
            shown_paper = True
    ax.set_xticks(range(len(rows)))
    labels = [r.short_label(group.axes) for r in rows]
    labels = [x if len(x) <= 40 else x[:39] + "…" for x in labels]
    ax.set_xticklabels(labels, rotation=30 if len(rows) > 3 else 0,
                       ha="right" if len(rows) > 3 else "center", fontsize=8)
    ax.set_xlim(-0.7, len(rows) - 0.3)
    ax.set_ylim(0, 100)
    ax.set_ylabel("final validation accuracy (%)")
    xlabel = " / ".join(group.axes) if group.axes else "configuration"
    ax.set_xlabel(xlabel if len(xlabel) <= 120 else xlabel[:119] + "…")
    ax.grid(axis="y", alpha=0.3)
    crops = sorted({r.crop_center for r in rows})
    ax.set_title(f"{group.title}: accuracy per configuration ({'; '.join(crop_label(c) for c in crops)})",
                 fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="best")
    return _png(fig)


def plot_curves(group: Group) -> bytes:
    """Validation accuracy per epoch of every job, one colour per configuration."""
    fig = _figure(10.0)
    ax = fig.subplots()
    for i, row in enumerate(group.rows):
        labelled = False
        for j in row.jobs:
            points = [(int(h["epoch"]) + 1, 100.0 * float(h["val/acc"])) for h in j.history
                      if isinstance(h.get("val/acc"), (int, float)) and "epoch" in h]
            if not points:
                continue
            xs, ys = zip(*points)
            ax.plot(xs, ys, color=_colour(i), alpha=0.75, linewidth=1.2, marker="." if len(xs) < 8 else None,
                    label=None if labelled or len(group.rows) > 16 else row.short_label(group.axes))
            labelled = True
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("epoch")
    ax.set_ylabel("validation accuracy (%)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.set_title(f"{group.title}: validation accuracy of every job", fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), title=" / ".join(group.axes) or None,
                  title_fontsize=7)
    return _png(fig)
