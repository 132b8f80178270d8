"""``tyrewatch replay``: deterministic estimates from any log format, the CSV and MCAP
outputs, the summary, damaged logs, bad command lines and ``--to-bus``."""

from __future__ import annotations

import contextlib
import gzip
import io
import json
import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import can
import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from tyrewatch import __version__, faults
from tyrewatch.cli import main
from tyrewatch.j1939.codec import STALE_BIT, STATES
from tyrewatch.logs import open_log
from tyrewatch.names import OUTPUT_NAMES
from tyrewatch.sim.output import read_truth_csv

PERIOD_NS = 10_000_000


@dataclass
class Replay:
    code: int
    stdout: list[str]
    stderr: str
    csv: str


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def replay(log: Path, config: Path, out: Path, *options: str, tty: bool = False) -> Replay:
    """``tyrewatch replay LOG --config F --csv OUT ...`` in this process (``tty``: with
    standard error a terminal)."""
    stdout, stderr = io.StringIO(), Terminal() if tty else io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["replay", str(log), "--config", str(config), "--csv", str(out), *options])
    return Replay(code, stdout.getvalue().splitlines(), stderr.getvalue(),
                  out.read_text() if out.exists() else "")


def rows(csv: str) -> list[list[str]]:
    return [line.split(",") for line in csv.splitlines()[1:]]


def stamp(candump_line: str) -> float:
    return float(candump_line[1:candump_line.index(")")])


def line(out: list[str], label: str) -> str:
    (found,) = [s for s in out if s.startswith(f"  {label}")]
    return found


@pytest.fixture(scope="module")
def drive(simulated: Callable[..., Path]) -> Path:
    return simulated("dlc", "--duration", "8")


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("replay")


@pytest.fixture(scope="module")
def reference(drive: Path, work: Path) -> Replay:
    r = replay(drive / "drive.log", drive / "vehicle.toml", work / "ref.csv",
               "--mcap", str(work / "ref.mcap"))
    assert r.code == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def formats(drive: Path, work: Path) -> dict[str, Path]:
    """The drive as python-can writes it in the other formats (see test_logs.py)."""
    frames = list(open_log(drive / "drive.log"))
    files = {"log": drive / "drive.log", "mcap": drive / "drive.mcap"}
    for name, start in (("asc", math.floor(frames[0].timestamp)), ("shifted.asc", None)):
        files[name] = work / f"drive.{name}" if name == "asc" else work / name
        with can.ASCWriter(str(files[name])) as w:
            if start is not None:
                w.log_event("measurement start", start)  # the file's date: on a whole millisecond
            for m in frames:
                w.on_message_received(m)
    files["blf"] = work / "drive.blf"
    with can.BLFWriter(str(files["blf"])) as w:
        for m in frames:
            w.on_message_received(m)
    for name in ("asc", "blf", "mcap"):
        files[name + ".gz"] = work / f"drive.{name}.gz"
        files[name + ".gz"].write_bytes(gzip.compress(files[name].read_bytes(), mtime=0))
    return files


# ---------------------------------------------------------------------- outputs


def test_csv_has_truth_csv_estimate_columns_and_state(drive: Path, reference: Replay):
    truth_header = (drive / "truth.csv").read_text().split("\n", 1)[0].split(",")
    header = reference.csv.split("\n", 1)[0].split(",")
    assert header == ["time_ns", *[c for c in truth_header if c in OUTPUT_NAMES], "state"]
    assert sorted(header[1:-1]) == sorted(OUTPUT_NAMES)


def test_csv_rows_fall_on_truth_rows_one_per_cycle(drive: Path, reference: Replay):
    truth = read_truth_csv(drive / "truth.csv")
    table = rows(reference.csv)
    times = np.array([int(r[0]) for r in table])
    first_frame_ns = round(next(iter(open_log(drive / "drive.log"))).timestamp * 1e6) * 1000
    # On the absolute 10 ms grid, from the log's start.
    assert times[0] % PERIOD_NS == 0 and 0 <= times[0] - first_frame_ns < 2 * PERIOD_NS
    assert np.all(np.diff(times) == PERIOD_NS)
    # The last cycle comes after the last frame, which may be past truth's last row.
    assert np.isin(times[:-1], truth["time_ns"]).all()
    assert times[-1] <= truth["time_ns"][-1] + PERIOD_NS
    assert len(table) == 800
    states = [r[-1] for r in table]
    assert set(states) <= set(STATES) and states.count("valid") > 700
    for r in table:
        # Not valid: empty fields, never a number; a number is plain decimal text.
        empty = [f == "" for f in r[1:-1]]
        assert all(empty) if r[-1] in ("starting", "converging", "fault") else not any(empty)
        assert all(re.fullmatch(r"-?\d+(\.\d+)?(e[-+]\d+)?", f) for f in r[1:-1] if f)


def test_reruns_are_byte_identical(drive: Path, work: Path, reference: Replay):
    first_mcap = (work / "ref.mcap").read_bytes()
    again = replay(drive / "drive.log", drive / "vehicle.toml", work / "ref.csv",
                   "--mcap", str(work / "ref.mcap"))
    assert again.code == 0
    assert again.csv == reference.csv
    assert (work / "ref.mcap").read_bytes() == first_mcap
    assert not list(work.glob("*.partial"))


def test_mcap_carries_version_config_and_command_line(drive: Path, work: Path, reference: Replay):
    with (work / "ref.mcap").open("rb") as f:
        (meta,) = [m for m in make_reader(f).iter_metadata() if m.name == "tyrewatch"]
    assert meta.metadata["version"] == __version__
    assert meta.metadata["config"] == (drive / "vehicle.toml").read_text()
    assert meta.metadata["command_line"] == (
        f"tyrewatch replay {drive}/drive.log --config {drive}/vehicle.toml "
        f"--mcap {work}/ref.mcap --csv {work}/ref.csv")


def test_segments_split_the_estimate_log_by_log_time(drive: Path, work: Path, reference: Replay):
    # Together the segments hold every frame of the drive, as rx: a replay of them is the drive's.
    r = replay(drive / "drive.log", drive / "vehicle.toml", work / "seg.csv",
               "--mcap", str(work / "seg.mcap"), "--segment-seconds", "2.5", "--quiet")
    assert (r.code, r.stdout, r.csv) == (0, [], reference.csv)
    names = sorted(p.name for p in work.glob("seg-*.mcap"))
    assert names == ["seg-0001.mcap", "seg-0002.mcap", "seg-0003.mcap", "seg-0004.mcap"]
    rx = [m for n in names for m in open_log(work / n) if m.is_rx]
    assert [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in rx] == [
        (m.timestamp, m.arbitration_id, bytes(m.data)) for m in open_log(drive / "drive.log")]


def test_summary_reports_the_run(drive: Path, reference: Replay):
    out, table = reference.stdout, rows(reference.csv)
    assert reference.stderr == ""  # no progress bar: stderr is not a terminal
    assert len(out) <= 24  # one screen
    n_frames = len((drive / "drive.log").read_text().splitlines())
    assert out[0] == (f"replay {drive}/drive.log: 8.00 s, 2026-01-01 00:00:00.010 UTC "
                      "to 2026-01-01 00:00:08.000 UTC")
    assert line(out, "frames") == f"  frames       {n_frames} read, {n_frames} decoded"
    assert line(out, "rejected") == "  rejected     none"
    assert line(out, "skipped") == "  skipped      nothing skipped"
    states = [r[-1] for r in table]
    valid = 100 * states.count("valid") / len(table)
    assert line(out, "validity").startswith(f"  validity     valid {valid:.1f} % of {len(table)} cycles (")
    stale = " ".join(s for s in out if s.startswith(("  stale", "               ")))
    assert re.findall(r"(\w+) \d+\.\d\d \(\d+\.\d\)", stale) == list(STALE_BIT)
    header = reference.csv.split("\n", 1)[0].split(",")

    def peak(name: str) -> tuple[float, float]:
        i = header.index(name)
        values = [(abs(float(r[i])), float(r[i]), int(r[0])) for r in table if r[i]]
        top = max(values, key=lambda v: v[0])  # the first of equal magnitudes, as the summary
        return top[1], (top[2] - int(table[0][0])) / 1e9

    ltr = {n: peak(f"ltr_{n}") for n in ("tractor", "trailer")}
    assert line(out, "peak |LTR|") == "  peak |LTR|   " + "   ".join(
        f"{n} {v:.3f} ({t:.2f})" for n, (v, t) in ltr.items())
    fy = line(out, "  fy")
    for unit in ("front", "rear", "trailer", "hitch"):
        v, t = peak(f"fy_{unit}")
        assert f"{unit} {v / 1000:.1f} ({t:.2f})" in fy
    v, t = peak("fz_trailer3_right")
    assert f"/ {v / 1000:.1f} ({t:.2f})" in out[-1]


AXLES = ("front", "rear", "trailer1", "trailer2", "trailer3")


def test_summary_says_where_the_road_was_rough(simulated: Callable[..., Path], reference: Replay, work: Path):
    """The bellow pressures' roughness per axle (``/diagnostics``' bellow_roughness_*) is
    above the rough-road gate (6 kPa) under every axle of straight_rough (ISO 8608 B/C,
    15-80 kPa) and the summary says for how long: there the wheel loads miss the axles'
    hop (docs/vertical.md). The smooth lane change (1.5-3.3 kPa) has no such line."""
    assert not [s for s in reference.stdout if s.startswith("  rough road")]
    folder = simulated("straight_rough")  # the accuracy tests' run, simulated once
    r = replay(folder / "drive.log", folder / "vehicle.toml", work / "rough.csv",
               "--mcap", str(work / "rough.mcap"))
    assert r.code == 0, r.stderr
    with open(work / "rough.mcap", "rb") as f:
        diagnostics = [json.loads(m.data)["estimator"]
                       for _, _, m in make_reader(f).iter_messages(topics=["/diagnostics"])]
    assert len(diagnostics) >= 20
    for d in diagnostics[2:]:  # after 2 s; the plausibility checks use their rough-road limits
        assert min(d[f"bellow_roughness_{a}"] for a in AXLES) > 6.0 and d["rough_road"] == 1.0, d
    found = re.findall(r"(\w+) (\d+\.\d\d) \((\d+\.\d)\)", line(r.stdout, "rough road"))
    rough = {axle: (seconds, percent) for axle, seconds, percent in found}
    assert list(rough) == list(AXLES)
    cycles = len(rows(r.csv))
    for seconds, percent in rough.values():
        assert float(percent) >= 95.0
        # The same cycles twice: the % printed to 0.05 points, the seconds to 5 ms (0.02 points).
        assert 100 * float(seconds) / (cycles * 0.01) == pytest.approx(float(percent), abs=0.07)
    assert "miss the axles' hop" in r.stdout[r.stdout.index(line(r.stdout, "rough road")) + 1]


def test_summary_says_how_long_each_input_was_found_erratic(drive: Path, work: Path, reference: Replay):
    """A yaw rate frozen from 2 s to 6 s: VDC2 still arrives, so nothing is stale, and the
    validity alone would not say why the estimate went to fault. The summary names the
    signal the plausibility checks found wrong, and for how long: from STUCK_S after it
    froze (3.5 s of the 4 frozen) to HOLD_S (1 s) after the checks pass again, which takes
    the yaw-rate check's residual, low-passed and with hysteresis, a moment once the
    value moves (measured 4.88 s in all). The clean drive has no such line."""
    assert not [s for s in reference.stdout if s.startswith("  erratic")]
    frames = list(can.LogReader(str(drive / "drive.log")))
    t0 = frames[0].timestamp
    with can.Logger(str(work / "frozen.log")) as out:
        for m in faults.stuck(frames, "VDC2", "YawRate", start=t0 + 2.0, end=t0 + 6.0):
            out(m)
    r = replay(work / "frozen.log", drive / "vehicle.toml", work / "frozen.csv")
    assert r.code == 0, r.stderr
    said = line(r.stdout, "erratic")
    found = re.fullmatch(r"  erratic s\(%\) VDC2\.YawRate (\d+\.\d\d) \((\d+\.\d)\)", said)
    assert found is not None, said
    seconds, percent = float(found[1]), float(found[2])
    assert 4.4 <= seconds <= 5.2, seconds
    assert percent == pytest.approx(100 * seconds / 8.0, abs=0.1)
    stale = dict(re.findall(r"(\w+) (\d+\.\d\d) \(", line(r.stdout, "stale")))
    assert float(stale["VDC2"]) == 0.0


def test_a_noisy_bellow_is_an_erratic_input_not_a_rough_road(drive: Path, work: Path):
    """A trailer bellow at 10× its noise from 2 s to 6 s raises its own axle's roughness
    above the rough-road gate; the road is judged by the median axle, which stays smooth.
    The summary names the bellow erratic and says nothing of a rough road."""
    frames = list(can.LogReader(str(drive / "drive.log")))
    t0 = frames[0].timestamp
    with can.Logger(str(work / "noisy-bellow.log")) as out:
        for m in faults.noisy(frames, "TRLR_SUSP1", "Axle2LeftBellowPressure", faults.extra_noise(1.5, 10.0),
                              seed=1, start=t0 + 2.0, end=t0 + 6.0):
            out(m)
    r = replay(work / "noisy-bellow.log", drive / "vehicle.toml", work / "noisy-bellow.csv",
               "--mcap", str(work / "noisy-bellow.mcap"))
    assert r.code == 0, r.stderr
    assert line(r.stdout, "erratic").startswith("  erratic s(%) TRLR_SUSP1.Axle2LeftBellowPressure ")
    assert not [s for s in r.stdout if s.startswith("  rough road")], r.stdout
    with open(work / "noisy-bellow.mcap", "rb") as f:
        diagnostics = [json.loads(m.data)["estimator"]
                       for _, _, m in make_reader(f).iter_messages(topics=["/diagnostics"])]
    # The noisy axle's own roughness did pass the gate (the summary's line was for it).
    assert max(d["bellow_roughness_trailer2"] for d in diagnostics) > 6.0
    assert all(d["rough_road"] == 0.0 for d in diagnostics)
    # /estimate/status names it while the checks hold it (as DM1 does), valid to its schema.
    with open(work / "noisy-bellow.mcap", "rb") as f:
        reader = make_reader(f)
        status = [(m.log_time / 1e9 - t0, json.loads(m.data), schema)
                  for schema, _, m in reader.iter_messages(topics=["/estimate/status"])]
    for _, body, schema in status:
        jsonschema.validate(body, json.loads(schema.data))
    named = [t for t, body, _ in status if body["erratic"] == ["TRLR_SUSP1.Axle2LeftBellowPressure"]]
    assert all(body["erratic"] == [] for t, body, _ in status if t < 2.0 or t > 7.5)
    assert named and 2.0 < min(named) < 2.5 and 6.0 < max(named) < 7.5, (min(named), max(named))


def test_summary_counts_rejections_stale_time_and_sent_frames(drive: Path, work: Path, reference: Replay):
    lines = (drive / "drive.log").read_text().splitlines()
    t0 = stamp(lines[0])
    hrw = [i for i, s in enumerate(lines) if int(s.split()[2][:8], 16) >> 8 & 0x3FFFF == 0xFE6E]
    gap = [j for j, i in enumerate(hrw) if t0 + 3.0 <= stamp(lines[i]) < t0 + 4.0]
    before, after = stamp(lines[hrw[gap[0] - 1]]), stamp(lines[hrw[gap[-1] + 1]])
    dropped = {hrw[j] for j in gap}
    kept = [s for i, s in enumerate(lines) if i not in dropped]
    ts = f"({t0 + 5:.6f}) can0"
    extra = [f"{ts} 18FD00A5#0102030405060708 R", f"{ts} 18FD00A5#0102030405060708 R",
             f"{ts} 18FD00A5#0102030405060708 R", f"{ts} 18F00900#0102 R", f"{ts} 18F00900#0102 R",
             f"{ts} 123#00 R", f"{ts} 18FF40A0#FFFFFFFFFFFFFFFF T", f"{ts} 18FF45A0#02000000FFFFFFFF T"]
    at = next(i for i, s in enumerate(kept) if stamp(s) > t0 + 5)
    (work / "odd.log").write_text("\n".join(kept[:at] + extra + kept[at:]) + "\n")
    r = replay(work / "odd.log", drive / "vehicle.toml", work / "odd.csv")
    assert r.code == 0
    n = len(kept) + len(extra)
    assert line(r.stdout, "frames") == (f"  frames       {n} read, {len(kept)} decoded "
                                        "(2 marked sent in the log: not inputs)")
    # The own-output frames marked sent are not inputs at all: no "own_output" rejection.
    assert line(r.stdout, "rejected") == "  rejected     unknown_pgn 3, short_dlc 2, standard_id 1"
    # HRW is stale from 3 of its 20 ms periods after the last frame before the gap until
    # the first frame after it, on the 10 ms grid.
    stale = dict(re.findall(r"(\w+) (\d+\.\d\d) \(", " ".join(r.stdout)))
    assert float(stale["HRW"]) == pytest.approx(after - before - 0.060, abs=0.015)
    ref = dict(re.findall(r"(\w+) (\d+\.\d\d) \(", " ".join(reference.stdout)))
    assert {g: v for g, v in stale.items() if g != "HRW"} == {g: v for g, v in ref.items() if g != "HRW"}


# ---------------------------------------------------------------------- formats


@pytest.mark.parametrize("fmt", ["asc.gz", "blf", "mcap.gz"])
def test_every_format_gives_the_same_estimates(drive: Path, work: Path, formats, reference: Replay, fmt):
    r = replay(formats[fmt], drive / "vehicle.toml", work / f"{fmt}.csv", "--quiet")
    assert (r.code, r.stdout, r.stderr) == (0, [], "")
    assert r.csv == reference.csv


def test_asc_on_a_shifted_clock_gives_estimates_within_a_cycle_of_change(
        drive: Path, work: Path, formats, reference: Replay):
    """python-can's ASC starts at the first frame's millisecond, so every frame comes back
    early by the lost microseconds (881 µs in this drive). The cycles stay on absolute
    multiples of 10 ms, so each input is seen up to that much sooner and the frames
    stamped just after a cycle move into it: at worst the estimator sees an input one
    cycle early. The bound is therefore each estimate's own largest change from one cycle
    to the next (in the reference run), doubled because the sliding-mode terms switch on
    a sign and may flip one cycle apart; on average the difference must be a small part
    of that (a quarter, in rms). Measured: up to 0.7 of a cycle's change at peak (fz_front
    through the bellow filters), 0.14 in rms (fx_hitch); fx_trailer moves by 10 % of its
    peak, which is its own cycle-to-cycle noise, not a fault of the replay."""
    first = next(iter(open_log(drive / "drive.log"))).timestamp
    shift_us = round(first * 1e6) % 1000
    assert 0 < shift_us < 1000
    r = replay(formats["shifted.asc"], drive / "vehicle.toml", work / "shifted.csv", "--quiet")
    assert r.code == 0
    a, b = rows(reference.csv), rows(r.csv)
    assert [x[0] for x in a] == [x[0] for x in b]
    agree = sum(x[-1] == y[-1] for x, y in zip(a, b, strict=True))
    assert agree >= 0.99 * len(a)
    header = reference.csv.split("\n", 1)[0].split(",")
    for i, name in enumerate(header[1:-1], start=1):
        both = [(float(x[i]), float(y[i])) for x, y in zip(a, b, strict=True) if x[i] and y[i]]
        ref = np.array([p for p, _ in both])
        diff = np.array([abs(p - q) for p, q in both])
        step = float(np.max(np.abs(np.diff(ref))))
        assert diff.max() <= 2.0 * step, name
        assert np.sqrt(np.mean(diff ** 2)) <= 0.25 * step, name


# ---------------------------------------------------------------------- damage


@pytest.mark.parametrize("fmt", ["log", "asc", "blf", "mcap"])
def test_a_cut_log_gives_the_estimates_up_to_the_cut(drive: Path, work: Path, formats, reference: Replay,
                                                     fmt: str):
    data = formats[fmt].read_bytes()
    cut = work / f"cut.{fmt}"
    cut.write_bytes(data[: len(data) // 2 + 7])
    r = replay(cut, drive / "vehicle.toml", work / f"cut-{fmt}.csv")
    assert r.code == 0, r.stderr
    skipped = line(r.stdout, "skipped")
    assert "cut short" in skipped
    assert r.stdout[r.stdout.index(skipped) + 1].startswith("               ")  # where and how much
    got, ref = rows(r.csv), rows(reference.csv)
    assert 0.3 * len(ref) < len(got) < 0.7 * len(ref)
    # Every cycle before the last saw exactly the frames the whole log gave it.
    assert got[:-1] == ref[:len(got) - 1]


def test_garbage_lines_are_skipped_and_the_rest_estimated(drive: Path, work: Path, reference: Replay):
    lines = (drive / "drive.log").read_bytes().split(b"\n")
    bad = [b"\x00\xffjunk", b"not a frame"]
    (work / "garbage.log").write_bytes(b"\n".join([*lines[:900], *bad, *lines[900:]]))
    r = replay(work / "garbage.log", drive / "vehicle.toml", work / "garbage.csv", tty=True)
    assert r.code == 0
    # On a terminal, a progress bar by bytes of the file, on standard error only.
    size = (work / "garbage.log").stat().st_size
    bar = r.stderr.split("\r")
    assert any(b.startswith("replaying garbage.log:") and f"/{size / 1000:.0f}k" in b for b in bar), bar[:3]
    assert line(r.stdout, "skipped") == "  skipped      2 damaged lines; 19 bytes skipped"
    assert r.stdout[r.stdout.index(line(r.stdout, "skipped")) + 1:][:2] == [
        "               line 901: binary data", "               line 902: not a candump -L frame"]
    assert r.csv == reference.csv


# ------------------------------------------------------------ bad command lines


@pytest.fixture(scope="module")
def configs(drive: Path, work: Path) -> dict[str, Path]:
    text = (drive / "vehicle.toml").read_text()
    out = {"good": drive / "vehicle.toml", "listen": work / "listen.toml", "bad": work / "bad.toml"}
    out["listen"].write_text("[bus]\ntransmit = false\n\n" + text)
    assert "\nmass = 8000.0 " in text
    out["bad"].write_text(text.replace("\nmass = 8000.0 ", "\nmass = -1.0 ", 1).replace(
        "\ncog_height = ", "\ncog_height = -", 1))
    (work / "nothing.log").write_text("no frame\nat all\n")
    return out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["{log}", "--config", "{work}/none.toml"],
         "{work}/none.toml: cannot read: No such file or directory"),
        (["{log}", "--config", "{bad}"],
         "{bad}: tractor.mass: -1 kg is out of range 3000..25000 kg (and 1 more: "
         "tyrewatch check-config {bad} lists them)"),
        (["{work}/none.log", "--config", "{good}"], "{work}/none.log: no such file"),
        (["{drive}/truth.csv", "--config", "{good}"],
         "{drive}/truth.csv: unknown log format (.csv): expected .log (candump -L), .asc, .blf or .mcap, "
         "each optionally gzipped (.gz)"),
        (["{work}/nothing.log", "--config", "{good}"],
         "{work}/nothing.log: no CAN frames found (2 damaged lines; 16 bytes skipped)"),
        (["{log}", "--config", "{listen}", "--to-bus"],
         "{listen}: bus.transmit is false (listen only): --to-bus would send frames"),
        (["{log}", "--config", "{good}", "--to-bus", "--csv", "x.csv"],
         "--csv: not with --to-bus (it only plays the log)"),
        (["{log}", "--config", "{good}", "--segment-seconds", "5"], "--segment-seconds: needs --mcap"),
        (["{log}", "--config", "{good}", "--mcap", "x.mcap", "--segment-seconds", "0"],
         "--segment-seconds 0.0: must be more than 0"),
        (["{log}", "--config", "{good}", "--csv", "{log}"],
         "{log}: is LOG itself; choose another output file"),
        (["{log}", "--config", "{good}", "--csv", "x.out", "--mcap", "x.out"],
         "--csv and --mcap: both are x.out"),
        (["{log}", "--config", "{good}", "--mcap", "{work}"], "--mcap {work}: is a folder; give a file name"),
    ],
)
def test_bad_input_exits_2_with_one_line_naming_it(drive: Path, work: Path, configs, capsys, args, message):
    fill = {"log": drive / "drive.log", "drive": drive, "work": work, **configs}
    before = set(os.listdir(work))
    code = main(["replay", *[a.format(**fill) for a in args]])
    err = capsys.readouterr()
    assert code == 2
    assert err.err == f"tyrewatch replay: error: {message.format(**fill)}\n"
    assert err.out == ""
    assert set(os.listdir(work)) == before  # nothing written


@pytest.mark.parametrize(("args", "message"), [
    (["--config", "x.toml"], "the following arguments are required: LOG"),
    (["x.log"], "the following arguments are required: --config"),
    (["x.log", "--config", "x.toml", "--segment-seconds", "soon"],
     "argument --segment-seconds: invalid float value: 'soon'"),
])
def test_bad_usage_exits_2_naming_it(capsys, args, message):
    with pytest.raises(SystemExit) as stop:
        main(["replay", *args])
    assert stop.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1] == f"tyrewatch replay: error: {message}"


def test_unwritable_output_is_a_runtime_failure(drive: Path, work: Path, capsys):
    code = main(["replay", str(drive / "drive.log"), "--config", str(drive / "vehicle.toml"),
                 "--csv", str(work / "no" / "such" / "out.csv")])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "No such file or directory" in err


# ------------------------------------------------------------------------ to bus


def test_to_bus_plays_the_log_at_its_pace(drive: Path, work: Path, capsys):
    channel = f"tyrewatch-replay-{os.getpid()}"
    config = work / "virtual.toml"
    config.write_text(f'[bus]\ninterface = "virtual"\nchannel = "{channel}"\n\n'
                      + (drive / "vehicle.toml").read_text())
    lines = (drive / "drive.log").read_text().splitlines()[:400]
    sent = lines[10][:lines[10].index(")") + 1] + " can0 18FF40A0#FFFFFFFFFFFFFFFF T"
    (work / "short.log").write_text("\n".join([*lines[:11], sent, *lines[11:]]) + "\n")
    frames = list(open_log(work / "short.log"))
    rx_frames = [m for m in frames if m.is_rx]
    receiver = can.Bus(interface="virtual", channel=channel)
    try:
        code = main(["replay", str(work / "short.log"), "--config", str(config), "--to-bus"])
        got = []
        while (m := receiver.recv(0)) is not None:
            got.append(m)
    finally:
        receiver.shutdown()
    out = capsys.readouterr()
    assert code == 0, out.err
    assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in got] == [
        (m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in rx_frames]
    # The virtual bus stamps each frame when it is sent. Paced: sending takes as long as the
    # log (a player that did not pace would send them all at once) and every frame goes
    # out near its place in the log's schedule; on a busy, shared machine the scheduler may
    # hold the player up for tens of milliseconds.
    span = rx_frames[-1].timestamp - rx_frames[0].timestamp
    assert got[-1].timestamp - got[0].timestamp >= span - 0.01
    offset = np.array([g.timestamp - f.timestamp for g, f in zip(got, rx_frames, strict=True)])
    assert np.max(np.abs(offset - np.median(offset))) < 0.25
    played, counts = out.out.splitlines()[:2]
    m = re.fullmatch(rf"played {work}/short.log onto virtual {channel}: {len(rx_frames)} frames in "
                     rf"(\d+\.\d\d) s \(the log spans {span:.2f} s\)", played)
    assert m is not None, played
    assert float(m[1]) >= span - 0.01
    assert counts == f"  frames       {len(frames)} read, 1 not played (sent in the log, or error frames)"


# ---------------------------------------------------------------------- silences


def test_a_clock_that_jumped_forward_for_good_is_cut_not_stepped(drive: Path, work: Path):
    """A day's jump of the recorder's clock 4 s into the drive: replay steps the first
    MAX_SILENCE_NS of the silence (every input goes stale, the estimate to fault, as the
    daemon's did live), cuts the rest (it would be 8.6 million cycles of n/a), says so,
    and the estimate is valid again after the jump."""
    from helpers.logs import write_clock_jump
    from tyrewatch.commands.replay import _utc
    from tyrewatch.replay import MAX_SILENCE_NS

    day = 86_400.0
    jumped = work / "jumped.log"
    t0 = write_clock_jump(drive / "drive.log", jumped, 4.0, day)
    r = replay(jumped, drive / "vehicle.toml", work / "jumped.csv")
    assert r.code == 0, r.stderr
    times = np.array([int(row[0]) for row in rows(r.csv)])
    states = [row[-1] for row in rows(r.csv)]
    silence = MAX_SILENCE_NS // PERIOD_NS
    # 8 s of drive, plus the stepped part of the silence, plus one cycle before the frames resume.
    assert abs(len(times) - (800 + silence + 1)) <= 3, len(times)
    before, after = times < (t0 + 4.0) * 1e9 + MAX_SILENCE_NS + PERIOD_NS, times > (t0 + day) * 1e9
    assert before.sum() + after.sum() == len(times)
    gap = np.diff(times)
    assert sorted(set(gap.tolist()))[:1] == [PERIOD_NS] and (gap > PERIOD_NS).sum() == 1
    assert "fault" in {s for s, b in zip(states, before, strict=True) if b}  # stale inputs, as live
    tail = [s for s, a in zip(states, after, strict=True) if a]
    assert tail[-100:] == ["valid"] * 100, tail[-120:]  # back after the re-convergence
    assert all(math.isfinite(float(x)) for row in rows(r.csv) for x in row[1:-1] if x)
    cut = (times[after][0] - times[before][-1] - PERIOD_NS) / 1e9
    assert abs(cut - (day - MAX_SILENCE_NS / 1e9)) < 0.05
    assert line(r.stdout, "silences") == (
        f"  silences     1 without frames for over {MAX_SILENCE_NS / 1e9:g} s: {cut:.1f} s of cycles not "
        f"computed (the longest {cut:.1f} s from {_utc(int(times[before][-1]) + PERIOD_NS)})")
