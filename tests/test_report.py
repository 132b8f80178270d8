"""``tyrewatch report``: figures of an estimate log, and its accuracy against a truth.csv.

The estimate log is written here with the mcap Writer as INTERFACE.md section 5 lays it out
(jsonschema schemas, json messages, log time = estimate time), with signals chosen so that
every figure of the accuracy table can be worked out by hand: the truth is the estimate
plus a constant offset per output, and each force's peak and each wheel's static load are
round numbers.

Not here: the end-to-end check over a simulated drive (tests/conftest.py's ``simulated``)
needs ``tyrewatch replay LOG --mcap``, which writes the estimate log this command reads; it
belongs with that command's tests.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from matplotlib.colors import to_hex
from matplotlib.image import imread
from mcap.writer import Writer

from tyrewatch import plots
from tyrewatch.cli import main
from tyrewatch.commands.report import read_estimates
from tyrewatch.estimator.vertical import CAUTION, RolloverMonitor
from tyrewatch.mcaplog import (
    DIAGNOSTICS_SCHEMA,
    DIAGNOSTICS_TOPIC,
    FORCES_SCHEMA,
    FORCES_TOPIC,
    STATUS_SCHEMA,
    STATUS_TOPIC,
)
from tyrewatch.names import OUTPUT_NAMES
from tyrewatch.sim.output import write_truth_csv

EPOCH_NS = 1_767_225_600_000_000_000
STEP_NS = 10_000_000  # the estimator's 10 ms grid
CYCLES = 400  # 4 s of estimates
TRUTH_ROWS = 420  # the truth runs 0.2 s longer
DROPPED = 100  # the estimate cycle at 1.0 s is missing from the log
OFF_GRID_AFTER = 250  # an extra estimate 5 ms after this cycle, off the grid: never matched
CONVERGING = 30  # cycles with null estimates at the start

FORCES = OUTPUT_NAMES[:8]
WHEELS = [n for n in OUTPUT_NAMES if n.startswith("fz_")]
PEAK = 100_000.0  # N, the largest |truth| of every force
STATIC = 40_000.0  # N, every wheel's mean truth over the first 50 rows (0.5 s)
FORCE_OFFSET = {name: 500.0 * (i + 1) for i, name in enumerate(FORCES)}  # truth − estimate, N
WHEEL_OFFSET = {name: 100.0 * (j + 1) for j, name in enumerate(WHEELS)}
LTR_OFFSET = {"ltr_tractor": 0.01, "ltr_trailer": 0.02}
SPIKE_ROW, SPIKE = 300, 0.05  # ltr_trailer's one larger error, at 3.0 s
EARLY_ERROR = 0.5  # ltr_tractor's error before 1.5 s: inside the first 2 s, not counted


def estimate_signals(n: int) -> dict[str, np.ndarray]:
    """Whole newtons and four-decimal ratios, so truth.csv's 7 digits hold them exactly."""
    t = np.arange(n) * STEP_NS / 1e9
    out: dict[str, np.ndarray] = {}
    for name in FORCES:
        # 1 Hz: the sample at 0.25 s is the crest, so max |truth| = amplitude + offset = PEAK.
        out[name] = np.round((PEAK - FORCE_OFFSET[name]) * np.sin(2 * np.pi * t))
    for name in WHEELS:
        # 2 Hz: the first 50 rows are one whole period, whose rounded samples cancel in pairs.
        out[name] = STATIC - WHEEL_OFFSET[name] + np.round(2000.0 * np.sin(4 * np.pi * t))
    for name in LTR_OFFSET:
        out[name] = np.round(0.5 * np.sin(np.pi * t), 4)
    return out


def truth_table() -> dict[str, np.ndarray]:
    est = estimate_signals(TRUTH_ROWS)
    t = np.arange(TRUTH_ROWS) * STEP_NS
    table: dict[str, np.ndarray] = {"time_ns": EPOCH_NS + t}
    for name in OUTPUT_NAMES:
        offset = FORCE_OFFSET.get(name) or WHEEL_OFFSET.get(name) or LTR_OFFSET[name]
        table[name] = est[name] + offset
    table["ltr_tractor"][t < 1.5e9] = est["ltr_tractor"][t < 1.5e9] + EARLY_ERROR
    table["ltr_trailer"][SPIKE_ROW] = est["ltr_trailer"][SPIKE_ROW] + SPIKE
    table["speed"] = np.full(TRUTH_ROWS, 16.7)  # a debugging column, as simulate writes
    return table


def write_estimate_mcap(path: Path, *, status: bool = True, body_edit=None, status_edit=None,
                        topic: str = FORCES_TOPIC, chunk_size: int = 1 << 20,
                        diagnostics: dict[int, object] | None = None) -> Path:
    """The two estimate topics as INTERFACE.md section 5 has them, with the log's own schemas;
    ``diagnostics``: cycle → the /diagnostics estimator section's rough_road at it."""
    est = estimate_signals(CYCLES)
    with path.open("wb") as f:
        w = Writer(f, chunk_size=chunk_size)
        w.start(profile="", library="test_report")
        forces = w.register_channel(topic, "json", w.register_schema(
            FORCES_SCHEMA["title"], "jsonschema", json.dumps(FORCES_SCHEMA).encode()))
        stat = w.register_channel(STATUS_TOPIC, "json", w.register_schema(
            STATUS_SCHEMA["title"], "jsonschema", json.dumps(STATUS_SCHEMA).encode()))
        diag = w.register_channel(DIAGNOSTICS_TOPIC, "json", w.register_schema(
            DIAGNOSTICS_SCHEMA["title"], "jsonschema", json.dumps(DIAGNOSTICS_SCHEMA).encode()))
        for i in range(CYCLES):
            if i == DROPPED:
                continue
            t_ns = EPOCH_NS + i * STEP_NS
            state = "converging" if i < CONVERGING else "valid"
            body: dict = {n: None if state != "valid" else float(est[n][i]) for n in OUTPUT_NAMES}
            body["state"] = state
            status_body = {"state": state, "rollover": "caution" if 100 <= i < 150 else "none",
                           "stale_inputs": 0, "stale": [], "missed_deadlines": 0, "sequence": i % 16}
            if i == 0:  # the test log itself keeps the contract, until an edit breaks it
                jsonschema.validate(body, FORCES_SCHEMA)
                jsonschema.validate(status_body, STATUS_SCHEMA)
            if body_edit is not None:
                body_edit(body)
            if status_edit is not None:
                status_edit(status_body)
            w.add_message(forces, log_time=t_ns, publish_time=t_ns, data=json.dumps(body).encode())
            if status:
                w.add_message(stat, log_time=t_ns, publish_time=t_ns, data=json.dumps(status_body).encode())
            if diagnostics is not None and i in diagnostics:
                d_body = {"frames_received": i, "estimator": {"rough_road": diagnostics[i]}}
                w.add_message(diag, log_time=t_ns, publish_time=t_ns, data=json.dumps(d_body).encode())
            if i == OFF_GRID_AFTER:
                # Far off the truth: matched to a neighbouring row, it would be every output's max error.
                wild: dict = {n: 1e6 for n in OUTPUT_NAMES} | {"state": "degraded"}
                w.add_message(forces, log_time=t_ns + 5_000_000, publish_time=t_ns + 5_000_000,
                              data=json.dumps(wild).encode())
        w.finish()
    return path


def report(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["report", *args])
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def with_truth(tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, str, Path]:
    d = tmp_path_factory.mktemp("report")
    write_estimate_mcap(d / "est.mcap")
    write_truth_csv(truth_table(), d / "truth.csv")
    rc, out, err = report(str(d / "est.mcap"), "--truth", str(d / "truth.csv"), "--out", str(d / "r.png"))
    return rc, out, err, d


def test_report_with_truth_writes_two_pngs_of_the_figure_sizes(with_truth):
    rc, out, err, d = with_truth
    assert rc == 0, err
    for name, (w, h) in (("r.png", plots.MAIN_SIZE), ("r-vertical.png", plots.VERTICAL_SIZE)):
        image = imread(d / name)
        assert image.shape[:2] == (round(h * plots.DPI), round(w * plots.DPI))
        assert np.ptp(image[..., :3]) > 0.5  # drawn on, not a blank canvas
        assert str(d / name) in out  # the second file is announced, not left to be found


def test_accuracy_table_equals_the_hand_computed_errors(with_truth):
    _, out, _, _ = with_truth
    expected = [f"| {n} | {o / PEAK * 100:.2f} | {o / PEAK * 100:.2f} | % of peak |"
                for n, o in FORCE_OFFSET.items()]
    expected += [f"| {n} | {o / STATIC * 100:.2f} | {o / STATIC * 100:.2f} | % of static load |"
                 for n, o in WHEEL_OFFSET.items()]
    # 200 rows from 2.0 s to 3.99 s; the early error of ltr_tractor lies before them.
    spike_rms = math.sqrt((199 * LTR_OFFSET["ltr_trailer"] ** 2 + SPIKE**2) / 200)
    expected += ["| ltr_tractor | 0.0100 | 0.0100 | absolute |",
                 f"| ltr_trailer | {spike_rms:.4f} | {SPIKE:.4f} | absolute |"]
    assert expected[0] == "| fy_front | 0.50 | 0.50 | % of peak |"  # the arithmetic, spelled out once
    assert spike_rms == pytest.approx(0.020261, abs=1e-6)
    lines = out.splitlines()
    header = lines.index("| output | RMS | max | unit |")
    assert lines[header + 1] == "|---|---|---|---|"
    assert lines[header + 2: header + 2 + len(OUTPUT_NAMES)] == expected


def test_rows_are_matched_on_exact_times_only(with_truth):
    _, out, _, d = with_truth
    # 400 grid cycles less the dropped one; the off-grid cycle and the last 20 truth rows match nothing.
    assert f"{d / 'truth.csv'}: 399 of its {TRUTH_ROWS} rows matched an estimate time exactly " \
           "(1 of the 400 estimate cycles unmatched)" in out
    assert "accuracy over the 200 matched rows after the truth's first 2 s" in out
    assert f"{d / 'est.mcap'}: 400 estimate cycles over 3.99 s" in out  # the off-grid one counts


def test_a_cut_log_without_truth_or_status_reports_what_was_read_as_svg(tmp_path: Path):
    """A daemon that crashed leaves a log without footer: its report is still wanted."""
    whole = write_estimate_mcap(tmp_path / "whole.mcap", status=False, chunk_size=16_384)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole.read_bytes()[:whole.stat().st_size // 2])
    rc, out, err = report(str(cut), "--out", str(tmp_path / "plots.svg"))
    assert rc == 0, err
    cycles = int(out.split(" estimate cycles")[0].rsplit(" ", 1)[1])
    assert 50 < cycles < 350  # the complete chunks before the cut, not the whole drive
    assert "  damaged log: The file is cut inside" in out
    for name in ("plots.svg", "plots-vertical.svg"):
        assert "<svg" in (tmp_path / name).read_text()[:2000]
    assert "| output |" not in out
    assert "no /estimate/status in the log: the rollover level is not shaded" in out
    assert not list(tmp_path.glob("*.png"))


def _data(with_truth: bool) -> plots.ReportData:
    est = estimate_signals(CYCLES)
    time_ns = EPOCH_NS + np.arange(CYCLES) * STEP_NS
    data = plots.ReportData(title="t", t0_ns=EPOCH_NS - 500_000_000, time_ns=time_ns, values=est,
                            state=np.full(CYCLES, 2))
    if with_truth:
        data.truth = {"time_ns": time_ns, **est}
        data.matched = (np.arange(CYCLES), np.arange(CYCLES))
    return data


def axes_titled(fig, start: str):
    return [ax for ax in fig.axes if ax.get_title(loc="left").startswith(start)]


def test_ltr_panel_draws_the_estimators_rollover_thresholds_and_the_status_level():
    data = _data(False)
    data.status_time_ns = data.time_ns
    data.rollover = np.where((np.arange(CYCLES) >= 100) & (np.arange(CYCLES) < 150), CAUTION, 0)
    (_, main_fig), _ = plots.figures(data)
    (ltr,) = axes_titled(main_fig, "load transfer ratio")
    (shading,) = ltr.collections
    assert to_hex(shading.get_facecolor()[0]) == plots.ROLLOVER_COLOURS[CAUTION]
    (bar,) = shading.get_paths()
    x = bar.vertices[:, 0]
    assert (x.min(), x.max()) == pytest.approx((1.5, 2.0))  # 1.0-1.5 s of the drive, 0.5 s into the log
    horizontal = {float(line.get_ydata()[0]) for line in ltr.get_lines()
                  if len(set(line.get_ydata())) == 1 and len(line.get_ydata()) == 2}
    caution, warning = RolloverMonitor().thresholds
    assert horizontal == {caution, -caution, warning, -warning}
    # Time runs from the start of the log (0.5 s before the first estimate) in seconds.
    assert ltr.get_xlim()[0] == 0.0
    assert ltr.get_xlim()[1] == pytest.approx(0.5 + CYCLES * STEP_NS / 1e9)


def test_wheel_load_panels_are_shaded_where_the_diagnostics_call_the_road_rough(tmp_path: Path):
    """/diagnostics' estimator.rough_road (1 Hz; docs/vertical.md): each sample holds until
    the next, the shading spans every wheel-load panel's height and names what it means
    once; a sample that is not a number (an older log, another writer) is left out."""
    path = write_estimate_mcap(tmp_path / "e.mcap", diagnostics={0: 0.0, 110: 1.0, 200: 1.0, 300: 0.0,
                                                                   350: "yes"})
    data, problems = read_estimates(path)
    assert problems == []
    assert data.rough is not None and data.rough_time_ns is not None
    assert data.rough.tolist() == [False, True, True, False]
    assert plots.rough_spans(data) == [pytest.approx((1.1, 1.9))]  # 1.1-3 s from the log's start
    _, (_, vertical) = plots.figures(data)
    panels = axes_titled(vertical, "vertical force")
    assert len(panels) == 5
    for ax in panels:
        (shading,) = ax.collections
        assert to_hex(shading.get_facecolor()[0]) == plots.ROUGH_COLOUR
        x = shading.get_paths()[0].vertices[:, 0]
        assert (x.min(), x.max()) == pytest.approx((1.1, 3.0))
    labels = [t.get_text() for ax in panels for t in ax.texts]
    assert labels == [" rough road: the wheel loads miss the axles' hop"]
    # Without diagnostics (or never rough) nothing is shaded.
    plain = _data(False)
    _, (_, vertical) = plots.figures(plain)
    assert not [ax.collections for ax in axes_titled(vertical, "vertical force") if ax.collections]


def test_error_panels_only_with_truth_and_every_output_drawn_once():
    for with_truth in (False, True):
        figs = dict(plots.figures(_data(with_truth)))
        errors = [ax for fig in figs.values() for ax in axes_titled(fig, "estimate − truth")]
        assert len(errors) == (3 + 5 if with_truth else 0)
        values = [ax for fig in figs.values() for ax in fig.axes if ax.get_title(loc="left")
                  and ax not in errors]
        solid = sum(1 for ax in values for line in ax.get_lines()
                    if line.get_linestyle() == "-" and len(line.get_xdata()) == CYCLES)
        assert solid == len(OUTPUT_NAMES)  # 20 estimates; the truth is dashed
        assert len(values) == 3 + 5


def test_envelope_keeps_peaks_and_gaps_of_long_logs():
    n = 360_000  # an hour at 100 Hz
    t = np.arange(n) / 100.0
    y = np.sin(t)
    y[123_457] = 9.0
    y[200_000:210_000] = np.nan  # 100 s without a valid estimate
    te, ye = plots.envelope(t, y)
    assert len(ye) <= plots.MAX_POINTS
    assert np.nanmax(ye) == 9.0 and np.nanmin(ye) == pytest.approx(-1.0, abs=1e-6)
    assert np.all(np.diff(te) >= 0)
    gap = (te > 2001.0) & (te < 2099.0)
    assert gap.any() and np.isnan(ye[gap]).all()
    short = np.arange(2500.0)
    assert plots.envelope(short, short)[1] is short  # a 25 s drive is drawn as recorded


def _good(d: Path) -> Path:
    return write_estimate_mcap(d / "e.mcap")


def _frames_only(d: Path) -> Path:
    return write_estimate_mcap(d / "frames.mcap", status=False, topic="/can/frames")


def _bad_truth(text: str):
    def make(d: Path) -> Path:
        (d / "truth.csv").write_text(text)
        return d / "truth.csv"
    return make


def _shifted_truth(d: Path) -> Path:
    table = truth_table()
    table["time_ns"] = table["time_ns"] + 3_000_000  # off the grid, and off the off-grid estimate
    write_truth_csv(table, d / "truth.csv")
    return d / "truth.csv"


HEADER = "time_ns," + ",".join(OUTPUT_NAMES)


@pytest.mark.parametrize(
    ("mcap", "truth", "out", "needle"),
    [
        (lambda d: d / "none.mcap", None, "r.png", "none.mcap: no such file"),
        (lambda d: d, None, "r.png", ": not a file"),
        (lambda d: (d / "x.mcap").write_text("hello\n") and d / "x.mcap", None, "r.png",
         "x.mcap: no /estimate/forces messages; this is not an MCAP file"),
        (lambda d: (d / "x.mcap").write_bytes(write_estimate_mcap(d / "y.mcap").read_bytes()[:200])
         and d / "x.mcap", None, "r.png", "x.mcap: no /estimate/forces messages; the file is cut inside"),
        (_frames_only, None, "r.png", "no /estimate/forces messages"),
        (lambda d: write_estimate_mcap(d / "e.mcap", body_edit=lambda b: b.pop("fz_trailer3_right")), None,
         "r.png", f"/estimate/forces message at {EPOCH_NS} ns has no fz_trailer3_right"),
        (lambda d: write_estimate_mcap(d / "e.mcap", body_edit=lambda b: b.update(state="ok")), None,
         "r.png", "state 'ok' is not one of starting, converging, valid, degraded, fault"),
        (lambda d: write_estimate_mcap(d / "e.mcap", body_edit=lambda b: b.update(fy_hitch="12")), None,
         "r.png", "fy_hitch '12' is neither a number nor null"),
        (lambda d: write_estimate_mcap(d / "e.mcap", status_edit=lambda b: b.update(rollover="amber")),
         None, "r.png", "/estimate/status message at 1767225600000000000 ns: rollover 'amber' is not one of "
         "none, caution, warning"),
        (_good, lambda d: d / "no.csv", "r.png", "--truth {d}/no.csv: no such file"),
        (_good, _bad_truth(HEADER + "\n1,x" + ",0" * 19 + "\n"), "r.png",
         "truth.csv: not a truth.csv (ValueError"),
        (_good, _bad_truth("time_ns,fy_front\n1,2\n"), "r.png", "truth.csv: no column fy_rear, fy_trailer"),
        (_good, _bad_truth(HEADER + "\n"), "r.png", "truth.csv: no rows"),
        (_good, _shifted_truth, "r.png", "none of its 420 row times"),
        (_good, None, "missing/r.png", "--out {d}/missing/r.png: folder {d}/missing does not exist"),
        (_good, None, "r.txt", "unknown image format '.txt'"),
        (_good, None, "r", "unknown image format '(no suffix)'"),
    ],
)
def test_bad_input_exits_2_with_one_line_naming_it(tmp_path: Path, mcap, truth, out, needle):
    args = [str(mcap(tmp_path)), "--out", str(tmp_path / out)]
    if truth is not None:
        args += ["--truth", str(truth(tmp_path))]
    rc, _, err = report(*args)
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("tyrewatch report: error: ")
    assert needle.format(d=tmp_path) in err
    assert not list(tmp_path.rglob("r*.png")) and not list(tmp_path.rglob("r.txt"))


def test_missing_out_is_bad_usage(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    with pytest.raises(SystemExit) as exc:
        main(["report", str(write_estimate_mcap(tmp_path / "e.mcap"))])
    assert exc.value.code == 2
    assert "the following arguments are required: --out" in capsys.readouterr().err
