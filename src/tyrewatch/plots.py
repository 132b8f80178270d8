"""The figures of ``tyrewatch report``: numbers in, matplotlib figures out, no file reading.

Two figures, because twenty outputs with their truth and errors do not fit one readable page:

- the main one: lateral and longitudinal forces per axle group and at the hitch, the
  units' load transfer ratios against the estimator's rollover thresholds, and the
  estimator's state as a coloured band;
- ``-vertical``: the vertical force of every wheel end, one panel per axle, left and right,
  shaded where the log's diagnostics call the road rough (the loads miss the axles' hop).

With truth, each value panel gets an error panel (estimate − truth) beside it and the truth
is drawn dashed over the estimate. Forces are in kN, time in seconds from the log's start.

Figures are built on ``matplotlib.figure.Figure`` with an Agg canvas and never through
pyplot, so no GUI backend or global figure state is involved: the vehicle PC and CI have no
screen, and reports made in one process (the tests) do not keep each other's figures alive.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from tyrewatch.estimator.vertical import AXLE_NAMES, CAUTION, WARNING, RolloverMonitor
from tyrewatch.mcaplog import STATE_NAMES, create_private

DPI = 100
MAIN_SIZE = (14.0, 10.0)  # inches: 1400 × 1000 px at DPI
VERTICAL_SIZE = (14.0, 12.0)  # 1400 × 1200 px

#: The estimator's own thresholds, so the figure moves with any retuning of vertical.py.
CAUTION_LTR, WARNING_LTR = RolloverMonitor().thresholds

STATE_COLOURS = ("#bdbdbd", "#9ecae1", "#74c476", "#fdae6b", "#de2d26")
ROLLOVER_COLOURS = {CAUTION: "#fdd0a2", WARNING: "#fcbba1"}
ROUGH_COLOUR = "#e8e4f0"  # the wheel-load panels where the diagnostics call the road rough

LATERAL = ("fy_front", "fy_rear", "fy_trailer", "fy_hitch")
LONGITUDINAL = ("fx_front", "fx_rear", "fx_trailer", "fx_hitch")
LTR = ("ltr_tractor", "ltr_trailer")
SIDES = ("left", "right")
GROUP_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")
TIME_LABEL = "time from the start of the log (s)"

# Above this many samples a line is drawn as the min and max of each of MAX_POINTS / 2
# buckets: a 25 s drive at 100 Hz (2500 samples) is drawn as recorded, an hour-long
# daemon log stays fast to render and keeps its peaks, which is what one looks for.
MAX_POINTS = 4000


@dataclass
class ReportData:
    """What the report draws. Times are ns since the epoch; values NaN where not valid."""

    title: str
    t0_ns: int  # start of the log: the time axis' zero
    time_ns: np.ndarray  # int64, one per estimator cycle
    values: dict[str, np.ndarray]  # the 20 output names, N or ratio
    state: np.ndarray  # int, index into STATE_NAMES (the TFE_STATUS code)
    status_time_ns: np.ndarray | None = None  # /estimate/status, when the log has it
    rollover: np.ndarray | None = None  # TFE_STATUS code: 0 none, CAUTION, WARNING
    truth: dict[str, np.ndarray] | None = None  # truth.csv columns (time_ns and the 20 names)
    matched: tuple[np.ndarray, np.ndarray] | None = None  # indices: estimate rows, truth rows
    settle_end_ns: int | None = None  # errors before this are not counted in the table
    accuracy: dict[str, tuple[float, float]] | None = None  # evaluate.summary's (RMS, max)
    units: dict[str, str] | None = None  # the accuracy's unit per output, for the legends
    # /diagnostics' estimator.rough_road (once a second), when the log has it: each sample
    # holds until the next one.
    rough_time_ns: np.ndarray | None = None
    rough: np.ndarray | None = None  # bool


def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` unchanged when short, else the min and max sample of each bucket in time order.

    NaN (not valid) stays a gap when a whole bucket is NaN; shorter gaps are bridged.
    """
    n = len(y)
    if n <= max_points:
        return t, y
    k = -(-n // (max_points // 2))  # samples per bucket
    buckets = -(-n // k)  # so the padding is shorter than one bucket and no bucket is all pad
    padded = np.concatenate([y, np.full(buckets * k - n, np.nan)]).reshape(buckets, k)
    nan = np.isnan(padded)
    lo = np.argmin(np.where(nan, np.inf, padded), axis=1)
    hi = np.argmax(np.where(nan, -np.inf, padded), axis=1)
    idx = (np.sort(np.stack([lo, hi], axis=1), axis=1) + (np.arange(buckets) * k)[:, None]).ravel()
    return t[idx], y[idx]


def _seconds(data: ReportData, time_ns: np.ndarray) -> np.ndarray:
    return (np.asarray(time_ns, dtype=np.int64) - data.t0_ns) / 1e9


def _runs(codes: np.ndarray, t: np.ndarray) -> list[tuple[int, float, float]]:
    """(code, start, width) of each run of equal codes; the last lasts one median step."""
    if len(codes) == 0:
        return []
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.01
    change = np.flatnonzero(np.diff(codes)) + 1
    starts = np.r_[0, change]
    ends_t = np.r_[t[change], t[-1] + step]
    return [(int(codes[s]), float(t[s]), float(e - t[s])) for s, e in zip(starts, ends_t, strict=True)]


def _plot(ax: Axes, t: np.ndarray, y: np.ndarray, **kw) -> None:
    ax.plot(*envelope(t, y), **kw)


def _state_band(ax: Axes, data: ReportData, t: np.ndarray) -> None:
    by_state: dict[int, list[tuple[float, float]]] = {}
    for code, start, width in _runs(data.state, t):
        by_state.setdefault(code, []).append((start, width))
    for code, ranges in by_state.items():
        ax.broken_barh(ranges, (0, 1), facecolors=STATE_COLOURS[code])
    ax.set_yticks([])
    ax.set_ylim(0, 1)
    ax.set_xlabel(TIME_LABEL)


def _rollover_shading(ax: Axes, data: ReportData) -> None:
    if data.rollover is None or data.status_time_ns is None:
        return
    t = _seconds(data, data.status_time_ns)
    for level in (CAUTION, WARNING):
        ranges = [(s, w) for code, s, w in _runs(data.rollover, t) if code == level]
        if ranges:
            # Spans the panel's height whatever its y-limits: x in data, y in axes units.
            ax.broken_barh(ranges, (0, 1), transform=ax.get_xaxis_transform(),
                           facecolors=ROLLOVER_COLOURS[level], zorder=0)


def rough_spans(data: ReportData) -> list[tuple[float, float]]:
    """(start, width) in s of the spans the diagnostics call a rough road; the last sample
    holds for one diagnostics period."""
    if data.rough is None or data.rough_time_ns is None or not len(data.rough):
        return []
    t = _seconds(data, data.rough_time_ns)
    period = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    ends = np.append(t[1:], t[-1] + period)
    spans: list[tuple[float, float]] = []
    for start, end, rough in zip(t, ends, data.rough, strict=True):
        if not rough:
            continue
        if spans and abs(spans[-1][0] + spans[-1][1] - start) < 1e-9:
            spans[-1] = (spans[-1][0], float(end) - spans[-1][0])
        else:
            spans.append((float(start), float(end - start)))
    return spans


def _rough_shading(ax: Axes, data: ReportData, label: bool) -> None:
    """Where the road was rough: there the wheel loads miss the axles' hop, which the
    bellow pressures do not carry (docs/vertical.md)."""
    spans = rough_spans(data)
    if not spans:
        return
    ax.broken_barh(spans, (0, 1), transform=ax.get_xaxis_transform(), facecolors=ROUGH_COLOUR, zorder=0)
    if label:
        ax.text(spans[0][0], 0.97, " rough road: the wheel loads miss the axles' hop",
                transform=ax.get_xaxis_transform(), ha="left", va="top", fontsize="x-small", color="0.35",
                zorder=1)


def _settle_shading(ax: Axes, data: ReportData) -> None:
    if data.settle_end_ns is not None:
        start = min(0.0, float(_seconds(data, data.time_ns[:1])[0]))
        end = float(_seconds(data, np.array([data.settle_end_ns]))[0])
        ax.axvspan(start, end, color="0.92", zorder=0)
        ax.text((start + end) / 2, 0.5, "not in the RMS", transform=ax.get_xaxis_transform(), rotation=90,
                ha="center", va="center", fontsize="x-small", color="0.4", zorder=1)


def _label(data: ReportData, name: str, short: str) -> str:
    """The legend entry; with truth it carries the table's RMS, so no error panel needs a legend
    (legends are the slowest artists to draw)."""
    if data.accuracy is None or name not in data.accuracy:
        return short
    rms, _ = data.accuracy[name]
    if not np.isfinite(rms):
        return f"{short} · RMS n/a"
    return f"{short} · RMS {rms:.2f} %" if not name.startswith("ltr_") else f"{short} · RMS {rms:.4f}"


def _panel(ax: Axes, err: Axes | None, data: ReportData, names: Sequence[str], labels: Sequence[str],
           colours: Sequence[str], scale: float, title: str, unit: str) -> None:
    """One group of outputs: estimate solid, truth dashed, and its error panel when there is truth."""
    t = _seconds(data, data.time_ns)
    for name, label, colour in zip(names, labels, colours, strict=True):
        _plot(ax, t, data.values[name] / scale, color=colour, lw=1.0, label=_label(data, name, label))
    # A fixed title height: placing titles clear of the tick labels is a large share of the
    # drawing time and there are no top tick labels to clear.
    ax.set_title(title, loc="left", fontsize="medium", y=1.0)
    ax.set_ylabel(unit)
    ax.grid(True, lw=0.3)
    if data.truth is None or data.matched is None or err is None:
        ax.legend(loc="upper right", fontsize="small", ncols=len(names))
        return
    tt = _seconds(data, data.truth["time_ns"])
    i_est, i_truth = data.matched
    for name, colour in zip(names, colours, strict=True):
        _plot(ax, tt, data.truth[name] / scale, color=colour, lw=0.8, ls="--")
        _plot(err, t[i_est], (data.values[name][i_est] - data.truth[name][i_truth]) / scale, color=colour,
              lw=0.8)
    handles, texts = ax.get_legend_handles_labels()
    ax.legend([*handles, Line2D([], [], color="k", ls="--", lw=0.8)], [*texts, "truth"],
              loc="upper right", fontsize="x-small", ncols=len(names) + 1)
    err.axhline(0.0, color="k", lw=0.5)
    _settle_shading(err, data)
    unit_of_rms = data.units[names[0]] if data.units else None
    what = "" if unit_of_rms is None else f", RMS (legend) in {unit_of_rms}" if unit_of_rms.startswith("%") \
        else f", RMS (legend) {unit_of_rms}"
    err.set_title(f"estimate − truth ({unit}){what}", loc="left", fontsize="medium", y=1.0)
    err.grid(True, lw=0.3)


def _ltr_panel(ax: Axes, err: Axes | None, data: ReportData) -> None:
    _rollover_shading(ax, data)
    # Labelled on the line rather than in the legend, which stays one row above the data.
    for value, colour, ls, name in ((CAUTION_LTR, "tab:orange", ":", "caution"),
                                    (WARNING_LTR, "tab:red", "--", "warning")):
        for sign in (1, -1):
            ax.axhline(sign * value, color=colour, ls=ls, lw=1.0)
            ax.text(0.005, sign * value, f"{name} {sign * value:+g}", transform=ax.get_yaxis_transform(),
                    color=colour, fontsize="x-small", va="bottom" if sign > 0 else "top")
    # LTR is bounded by ±1 (a whole side lifted): fixed limits keep the margin to the
    # thresholds readable at a glance, the error panel shows the detail.
    ax.set_ylim(-1.05, 1.05)
    shaded = "; shaded: rollover caution / warning (status)" if data.rollover is not None else ""
    _panel(ax, err, data, LTR, ("tractor", "trailer"), GROUP_COLOURS[:2], 1.0,
           f"load transfer ratio (ΣFz right − ΣFz left) / ΣFz per unit{shaded}", "ratio")


def _grid(fig: Figure, rows: int, with_truth: bool,
          ratios: Sequence[float]) -> tuple[list[Axes], list[Axes | None], Axes]:
    """Value axes, error axes (None without truth) and the state band under the values,
    all sharing time.

    Fixed margins rather than constrained layout: laying out twenty-odd axes by their
    text extents costs seconds per figure, and every report has the same text. For the
    same reason there are no more axes than needed (the state band is under the value
    column only) and at most five y intervals: tick objects are the next largest cost.
    """
    gs = fig.add_gridspec(rows + 1, 2 if with_truth else 1, height_ratios=[*ratios, 0.3],
                          width_ratios=[3, 2] if with_truth else [1], left=0.055, right=0.99,
                          top=0.93, bottom=0.085, hspace=0.32, wspace=0.1)
    first = fig.add_subplot(gs[0, 0])
    values = [first] + [fig.add_subplot(gs[r, 0], sharex=first) for r in range(1, rows)]
    errors: list[Axes | None] = [fig.add_subplot(gs[r, 1], sharex=first) if with_truth else None
                                 for r in range(rows)]
    band = fig.add_subplot(gs[rows, 0], sharex=first)
    for ax in values + errors:
        if ax is not None:
            ax.yaxis.set_major_locator(MaxNLocator(nbins=5))
            ax.tick_params(labelbottom=ax is errors[-1])
    if errors[-1] is not None:
        errors[-1].set_xlabel(TIME_LABEL)
    return values, errors, band


def _finish(fig: Figure, data: ReportData, first: Axes, band: Axes, what: str) -> None:
    t = _seconds(data, data.time_ns)
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.01
    first.set_xlim(min(0.0, float(t[0])), float(t[-1]) + step)
    _state_band(band, data, t)
    band.set_ylabel("state", rotation=0, ha="right", va="center")
    fig.legend(handles=[Patch(color=c, label=n) for n, c in zip(STATE_NAMES, STATE_COLOURS, strict=True)],
               ncols=len(STATE_NAMES), loc="lower center", fontsize="small", frameon=False)
    fig.suptitle(f"{data.title}: {what}", fontsize="large")


def figures(data: ReportData) -> list[tuple[str, Figure]]:
    """The report's figures, each with the suffix its file name gets ("" for the main one)."""
    with_truth = data.truth is not None
    main = Figure(figsize=MAIN_SIZE, dpi=DPI)
    FigureCanvasAgg(main)
    values, errors, band = _grid(main, 3, with_truth, [3, 3, 2.5])
    groups = ("front axle", "drive axle", "trailer axles", "hitch")
    _panel(values[0], errors[0], data, LATERAL, groups, GROUP_COLOURS, 1e3,
           "lateral force per axle group, and at the hitch (tractor on trailer)", "kN")
    _panel(values[1], errors[1], data, LONGITUDINAL, groups, GROUP_COLOURS, 1e3,
           "longitudinal force per axle group, and at the hitch (tractor on trailer)", "kN")
    _ltr_panel(values[2], errors[2], data)
    _finish(main, data, values[0], band, "tyre and hitch forces, load transfer, state")

    vertical = Figure(figsize=VERTICAL_SIZE, dpi=DPI)
    FigureCanvasAgg(vertical)
    values, errors, band = _grid(vertical, len(AXLE_NAMES), with_truth, [1.0] * len(AXLE_NAMES))
    for ax, err, axle in zip(values, errors, AXLE_NAMES, strict=True):
        _panel(ax, err, data, [f"fz_{axle}_{side}" for side in SIDES], SIDES, ("tab:blue", "tab:red"), 1e3,
               f"vertical force, {axle} axle wheel ends", "kN")
        _rough_shading(ax, data, label=axle == AXLE_NAMES[0])
    _finish(vertical, data, values[0], band, "vertical force per wheel end")
    return [("", main), ("-vertical", vertical)]


def output_paths(out: Path, suffixes: Sequence[str]) -> list[Path]:
    """report.png → report.png, report-vertical.png, ... (same folder, same format)."""
    return [out.with_name(f"{out.stem}{s}{out.suffix}") for s in suffixes]


def supported_formats() -> dict[str, str]:
    return FigureCanvasAgg(Figure()).get_supported_filetypes()


def save(figs: list[tuple[str, Figure]], out: Path) -> list[Path]:
    paths = output_paths(out, [s for s, _ in figs])
    for path, (_, fig) in zip(paths, figs, strict=True):
        # zlib level 1: a third less encoding time than the default (≈0.15 s a report) for
        # files ≈5 % larger.
        extra: dict[str, Any] = {"pil_kwargs": {"compress_level": 1}} if path.suffix.lower() == ".png" else {}
        # Through create_private: a report shows the truck's loads, 0640 as its logs are
        # (savefig on a name creates 0666 & ~umask). A file object needs the format named.
        with create_private(path) as f:
            fig.savefig(f, format=path.suffix[1:].lower(), dpi=DPI, **extra)
    return paths
