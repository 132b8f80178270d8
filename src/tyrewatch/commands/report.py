"""``tyrewatch report EST.mcap [--truth truth.csv] --out report.png``: plots of the estimates.

Reads ``/estimate/forces`` (and ``/estimate/status`` for the rollover level, when present)
from a tyrewatch MCAP log (INTERFACE.md section 5) and draws the figures of
``tyrewatch.plots``. With ``--truth`` the estimates are compared with a simulator's
truth.csv row by row where their times are equal (both lie on the estimator's 10 ms grid),
and the accuracy table of docs/accuracy.md is printed: ``tyrewatch.evaluate.summary``,
so its numbers are the ones the benchmarks and the accuracy tests use.
"""

from __future__ import annotations

import argparse
import math
import struct
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tyrewatch.names import OUTPUT_NAMES

# matplotlib, the mcap reader and the evaluation are imported where used: cli.py imports
# every command module, and `tyrewatch run` should not wait for matplotlib to load.
if TYPE_CHECKING:
    from tyrewatch.plots import ReportData

HELP = "plot the estimates of a tyrewatch MCAP log, and their error against a truth.csv"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report", help=HELP, description=HELP + ".",
        epilog="Writes OUT and OUT-vertical (same format: png, svg, pdf, ...). With --truth, prints "
               "per output the RMS and max error after the first 2 s: forces in % of their peak, "
               "vertical forces in % of the wheel's static load, LTR absolute.")
    p.add_argument("mcap", type=Path, metavar="EST.mcap",
                   help="a log with /estimate/forces, e.g. from `tyrewatch replay LOG --mcap EST.mcap`")
    p.add_argument("--truth", type=Path, metavar="CSV", help="truth.csv of `tyrewatch simulate`")
    p.add_argument("--out", required=True, type=Path, metavar="OUT",
                   help="the main figure, e.g. report.png; its folder must exist")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from tyrewatch import plots
    from tyrewatch.mcaplog import STATUS_TOPIC

    out = check_out(args.out)
    data, problems = read_estimates(args.mcap)
    n = len(data.time_ns)
    valid = 100.0 * float(np.mean(data.state == plots.STATE_NAMES.index("valid")))
    span = (data.time_ns[-1] - data.time_ns[0]) / 1e9
    print(f"{args.mcap}: {n} estimate cycles over {span:.2f} s, valid {valid:.1f} % of them")
    for problem in problems:
        # A crashed or cut log still has a report: say what was skipped, draw what was read.
        print(f"  damaged log: {problem}")
    if data.rollover is None:
        print(f"  no {STATUS_TOPIC} in the log: the rollover level is not shaded")
    if args.truth is not None:
        for line in compare(data, args.truth):
            print(line)
    if n > plots.MAX_POINTS:
        print(f"  {n} cycles: each line is drawn as the min and max of {plots.MAX_POINTS // 2} "
              "time buckets (peaks kept)")
    paths = plots.save(plots.figures(data), out)
    print(f"wrote {paths[0]} (lateral and longitudinal forces, LTR, state) and {paths[1]} "
          "(vertical force per wheel end): twenty outputs do not fit one readable figure")
    return 0


def check_out(out: Path) -> Path:
    from tyrewatch.cli import UsageError
    from tyrewatch.plots import supported_formats

    formats = supported_formats()
    fmt = out.suffix[1:].lower()
    if fmt not in formats:
        raise UsageError(f"--out {out}: unknown image format {out.suffix or '(no suffix)'!r}; "
                         f"use one of {', '.join('.' + f for f in sorted(formats))}")
    if not out.parent.is_dir():
        raise UsageError(f"--out {out}: folder {out.parent} does not exist")
    return out


def _number(v: Any) -> float | None:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    return float(v)


def read_estimates(path: Path) -> tuple[ReportData, list[str]]:
    """The estimates of ``path`` as arrays, and the damage the reader skipped (one sentence
    each). A file that is no estimate log, or a message breaking the contract, is a
    UsageError naming it."""
    from tyrewatch.cli import UsageError
    from tyrewatch.mcaplog import (
        DIAGNOSTICS_TOPIC,
        FORCES_TOPIC,
        ROLLOVER_NAMES,
        STATE_NAMES,
        STATUS_TOPIC,
        ReadStats,
        iter_messages,
    )
    from tyrewatch.plots import ReportData

    times: list[int] = []
    rows: list[list[float]] = []
    states: list[int] = []
    status_times: list[int] = []
    rollover: list[int] = []
    rough_times: list[int] = []
    rough: list[bool] = []
    if not path.exists():
        raise UsageError(f"{path}: no such file")
    if not path.is_file():
        raise UsageError(f"{path}: not a file")
    stats = ReadStats()
    try:
        for topic, t, body in iter_messages(path, (FORCES_TOPIC, STATUS_TOPIC, DIAGNOSTICS_TOPIC), stats):
            where = f"{path}: {topic} message at {t} ns"
            if topic == DIAGNOSTICS_TOPIC:
                # Only for the rough-road shading; a log from before the figure, or one whose
                # diagnostics are not as tyrewatch writes them, is drawn without it.
                flag = body.get("estimator", {}).get("rough_road") if isinstance(body, dict) else None
                if isinstance(flag, int | float) and not isinstance(flag, bool):
                    rough_times.append(t)
                    rough.append(flag >= 0.5)
                continue
            if not isinstance(body, dict):
                raise UsageError(f"{where} is not a JSON object")
            if topic == STATUS_TOPIC:
                if body.get("rollover") not in ROLLOVER_NAMES:
                    raise UsageError(f"{where}: rollover {body.get('rollover')!r} is not one of "
                                     f"{', '.join(ROLLOVER_NAMES)}")
                status_times.append(t)
                rollover.append(ROLLOVER_NAMES.index(body["rollover"]))
                continue
            row = []
            for name in OUTPUT_NAMES:
                if name not in body:
                    raise UsageError(f"{where} has no {name}")
                v = _number(body[name])
                if v is None:
                    raise UsageError(f"{where}: {name} {body[name]!r} is neither a number nor null")
                row.append(v)
            if body.get("state") not in STATE_NAMES:
                raise UsageError(f"{where}: state {body.get('state')!r} is not one of "
                                 f"{', '.join(STATE_NAMES)}")
            times.append(t)
            rows.append(row)
            states.append(STATE_NAMES.index(body["state"]))
    except OSError as exc:  # the reader raises only when the file cannot be opened
        raise UsageError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not times:
        if stats.problems:  # e.g. not an MCAP file at all, or cut before the first chunk
            first = stats.problems[0]
            raise UsageError(f"{path}: no {FORCES_TOPIC} messages; {first[:1].lower()}{first[1:]}")
        raise UsageError(f"{path}: no {FORCES_TOPIC} messages (a `tyrewatch simulate` drive.mcap has "
                         "only CAN frames: replay it with `tyrewatch replay ... --mcap EST.mcap`)")
    # The reader yields in file order; a log's messages are in time order per channel
    # only by convention, and the plots and the matching need it.
    order = np.argsort(np.array(times, dtype=np.int64), kind="stable")
    time_ns = np.array(times, dtype=np.int64)[order]
    table = np.array(rows, dtype=np.float64)[order]
    status_order = np.argsort(np.array(status_times, dtype=np.int64), kind="stable")
    firsts = [int(time_ns[0])] + ([min(status_times)] if status_times else [])
    start = log_start(path)
    data = ReportData(
        title=path.name,
        t0_ns=min(firsts) if start is None else min(start, *firsts),
        time_ns=time_ns,
        values={name: table[:, i] for i, name in enumerate(OUTPUT_NAMES)},
        state=np.array(states, dtype=int)[order],
        status_time_ns=np.array(status_times, dtype=np.int64)[status_order] if status_times else None,
        rollover=np.array(rollover, dtype=int)[status_order] if status_times else None,
    )
    if rough_times:
        rough_order = np.argsort(np.array(rough_times, dtype=np.int64), kind="stable")
        data.rough_time_ns = np.array(rough_times, dtype=np.int64)[rough_order]
        data.rough = np.array(rough, dtype=bool)[rough_order]
    return data, stats.problems


def log_start(path: Path) -> int | None:
    """The first message time of any topic, from the file's summary; None when it has no
    readable summary (a crashed or cut log), and the estimates' first time is used.

    The time axis starts at the log, not at the first estimate, so that a report lines up
    with the CAN frames and diagnostics of the same recording.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        with path.open("rb") as f:
            summary = make_reader(f).get_summary()
    except (McapError, OSError, ValueError, EOFError, struct.error):
        return None
    if summary is None or summary.statistics is None or summary.statistics.message_count == 0:
        return None
    return summary.statistics.message_start_time


def read_truth(path: Path) -> dict[str, np.ndarray]:
    from tyrewatch.cli import UsageError
    from tyrewatch.sim.output import read_truth_csv

    if not path.exists():
        raise UsageError(f"--truth {path}: no such file")
    if not path.is_file():
        raise UsageError(f"--truth {path}: not a file")
    try:
        truth = read_truth_csv(path)
    except (ValueError, IndexError) as exc:  # UnicodeDecodeError is a ValueError
        raise UsageError(f"--truth {path}: not a truth.csv ({type(exc).__name__}: {exc})") from None
    except OSError as exc:
        raise UsageError(f"--truth {path}: cannot be read ({exc.strerror or exc})") from None
    missing = [n for n in OUTPUT_NAMES if n not in truth]
    if missing:
        raise UsageError(f"--truth {path}: no column {', '.join(missing)}")
    if len(truth["time_ns"]) == 0:
        raise UsageError(f"--truth {path}: no rows")
    return truth


def compare(data: ReportData, truth_path: Path) -> list[str]:
    """Align ``data`` with the truth (filling its truth fields); the lines to print."""
    from tyrewatch.cli import UsageError
    from tyrewatch.evaluate import SETTLE, Run, summary

    truth = read_truth(truth_path)
    t_truth = truth["time_ns"]
    _, i_est, i_truth = np.intersect1d(data.time_ns, t_truth, return_indices=True)
    if len(i_est) == 0:
        raise UsageError(
            f"--truth {truth_path}: none of its {len(t_truth)} row times "
            f"({t_truth[0]}..{t_truth[-1]} ns) equals an estimate time "
            f"({data.time_ns[0]}..{data.time_ns[-1]} ns): not the truth of this drive")
    data.truth, data.matched = truth, (i_est, i_truth)
    lines = [f"{truth_path}: {len(i_truth)} of its {len(t_truth)} rows matched an estimate time exactly "
             f"({len(data.time_ns) - len(i_est)} of the {len(data.time_ns)} estimate cycles unmatched)"]
    # evaluate.Run holds the estimates on the truth's rows, NaN where none or not valid.
    n = len(t_truth)
    estimate = {name: np.full(n, np.nan) for name in OUTPUT_NAMES}
    for name in OUTPUT_NAMES:
        estimate[name][i_truth] = data.values[name][i_est]
    state = np.zeros(n, dtype=int)
    state[i_truth] = data.state[i_est]
    run = Run(truth, estimate, state, np.zeros(n, dtype=int), {})
    data.settle_end_ns = int(t_truth[0] + SETTLE * 1e9)
    counted = int(np.count_nonzero(t_truth[i_truth] >= data.settle_end_ns))
    if counted == 0:
        return [*lines, f"  no matched row after the first {SETTLE:g} s of the truth: no accuracy table"]
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        # An output never valid after the settling time, or a truth that is zero throughout,
        # has no figure: it is printed as n/a rather than warned about.
        warnings.simplefilter("ignore", RuntimeWarning)
        table = summary(run)
    data.accuracy = table
    data.units = {name: unit_of(name) for name in OUTPUT_NAMES}
    lines += [f"accuracy over the {counted} matched rows after the truth's first {SETTLE:g} s "
              "(error = estimate − truth, cycles without a valid estimate left out):",
              "", "| output | RMS | max | unit |", "|---|---|---|---|"]
    for name in OUTPUT_NAMES:
        rms, peak = table[name]
        lines.append(f"| {name} | {_cell(name, rms)} | {_cell(name, peak)} | {data.units[name]} |")
    return [*lines, ""]


def unit_of(name: str) -> str:
    if name.startswith("fz_"):
        return "% of static load"
    if name.startswith("ltr_"):
        return "absolute"
    return "% of peak"


def _cell(name: str, value: float) -> str:
    if not math.isfinite(value):
        return "n/a"
    return f"{value:.4f}" if name.startswith("ltr_") else f"{value:.2f}"
