"""The fleet report: one PNG of the fleet table (matplotlib, Agg canvas, no pyplot).

Four panels: the distribution of the recordings' peak |LTR| against the estimator's
rollover thresholds; overload events per truck, stacked by axle; the pavement-wear index
per truck, stacked by axle; recordings per truck, done and failed. Trucks are ordered by
their wear index; past :data:`MAX_TRUCKS` only the heaviest are drawn (the title says so),
since a bar per truck of a thousand-truck fleet is unreadable and the table has them all.
"""

from __future__ import annotations

import io
from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from tyrewatch.fleet.summary import Limits
from tyrewatch.sim.output import AXLE_NAMES

PNG = "fleet.png"
DPI = 100
SIZE = (14.0, 10.0)  # inches: 1400 × 1000 px
MAX_TRUCKS = 40
AXLE_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")


def _num(row: Mapping[str, Any], key: str) -> float:
    v = row.get(key)
    return float(v) if isinstance(v, int | float) and v == v else 0.0


def figure(rows: Sequence[Mapping[str, Any]], limits: Limits) -> Figure:
    fig = Figure(figsize=SIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    # Fixed margins, room for rotated truck names: a layout engine doubles the drawing time.
    fig.subplots_adjust(left=0.06, right=0.985, top=0.96, bottom=0.11, hspace=0.4, wspace=0.16)
    ax_ltr, ax_over, ax_wear, ax_status = fig.subplots(2, 2).ravel()
    done = [r for r in rows if r.get("status") == "done"]
    failed = len(rows) - len(done)

    peaks = np.array([r["peak_abs_ltr"] for r in done if r.get("peak_abs_ltr") is not None], dtype=float)
    if len(peaks):
        ax_ltr.hist(peaks, bins=np.linspace(0.0, max(1.0, float(peaks.max())), 41), color="tab:blue")
    for value, label, colour in ((limits.caution, "caution", "tab:orange"),
                                 (limits.warning, "warning", "tab:red")):
        ax_ltr.axvline(value, color=colour, linestyle="--", label=f"rollover {label} {value:g}")
    ax_ltr.set(title=f"peak |LTR| per recording ({len(peaks)} of {len(rows)})", xlabel="peak |LTR|",
               ylabel="recordings")
    ax_ltr.legend(loc="upper right")

    per_truck: dict[str, dict[str, float]] = defaultdict(lambda: defaultdict(float))
    for r in rows:
        t = per_truck[str(r.get("truck"))]
        t["done" if r.get("status") == "done" else "failed"] += 1
        for a in AXLE_NAMES:
            t[f"overloads_{a}"] += _num(r, f"overloads_{a}")
            t[f"wear_{a}"] += _num(r, f"wear_{a}")
    trucks = sorted(per_truck, key=lambda k: (-sum(per_truck[k][f"wear_{a}"] for a in AXLE_NAMES), k))
    shown = trucks[:MAX_TRUCKS]
    more = f" (the {len(shown)} of {len(trucks)} with most wear)" if len(trucks) > len(shown) else ""
    x = np.arange(len(shown))
    for ax, prefix, scale, title, unit in (
            (ax_over, "overloads_", 1.0, "overload events per truck", "events"),
            (ax_wear, "wear_", 1 / 3600, "pavement-wear index per truck, Σ (load/Fref)⁴ dt",
             "standard-axle hours")):
        bottom = np.zeros(len(shown))
        for a, colour in zip(AXLE_NAMES, AXLE_COLOURS, strict=True):
            h = np.array([per_truck[t][prefix + a] * scale for t in shown])
            if h.any():
                ax.bar(x, h, bottom=bottom, color=colour, label=a)
                bottom += h
        ax.set(title=title + more, ylabel=unit)
        _truck_axis(ax, x, shown)
        if bottom.any():
            ax.legend(loc="upper right")
    ok = np.array([per_truck[t]["done"] for t in shown])
    bad = np.array([per_truck[t]["failed"] for t in shown])
    ax_status.bar(x, ok, color="tab:green", label="done")
    ax_status.bar(x, bad, bottom=ok, color="tab:red", label="failed")
    ax_status.set(title=f"recordings per truck: {len(done)} done, {failed} failed{more}", ylabel="recordings")
    _truck_axis(ax_status, x, shown)
    ax_status.legend(loc="upper right")
    return fig


def _truck_axis(ax: Any, x: np.ndarray, trucks: Sequence[str]) -> None:
    ax.set_xticks(x, trucks, rotation=90 if len(trucks) > 8 else 0, fontsize=8 if len(trucks) > 20 else 10)


def png(rows: Sequence[Mapping[str, Any]], limits: Limits) -> bytes:
    fig = figure(rows, limits)
    out = io.BytesIO()
    # No software tag or date in the file: the same table draws the same bytes.
    fig.savefig(out, format="png", metadata={"Software": None})
    return out.getvalue()
