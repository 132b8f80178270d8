"""``tyrewatch diag``: bus load, per-PG timing verdicts, input plausibility, the J1939
network, the JSON report and its schema, exit statuses, and the live bus.

One simulated recording (6 s of the double lane change) is made once; every faulty
recording is derived from it by editing frames, so each verdict has one known cause.
"""

from __future__ import annotations

import contextlib
import io
import json
import random
import re
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import can
import jsonschema
import pytest
from can.interfaces import virtual

from tyrewatch.cli import main
from tyrewatch.config import load_config
from tyrewatch.diag.analysis import Analyzer, InputRow, Report
from tyrewatch.diag.busload import BusLoad, crc15, exact_bits, frame_fields, stuff_bits, worst_case_bits
from tyrewatch.diag.inputs import REQUIRED, SignalReport
from tyrewatch.diag.report_schema import schema
from tyrewatch.diag.timing import Stream, judge
from tyrewatch.j1939 import transport
from tyrewatch.j1939.address_claim import PGN_ADDRESS_CLAIMED, PGN_REQUEST, Name, address_claimed
from tyrewatch.j1939.codec import GLOBAL, database, make_id, parse_id
from tyrewatch.j1939.dm1 import Dm1, Dtc
from tyrewatch.logs import open_log

FX = ["fx_front", "fx_rear", "fx_trailer", "fx_hitch"]


# ----------------------------------------------------------------------------- helpers


@pytest.fixture(scope="module")
def drive(simulated: Callable[..., Path]) -> Path:
    return simulated("dlc", "--duration", "6")


@pytest.fixture(scope="module")
def frames(drive: Path) -> list[can.Message]:
    return list(open_log(drive / "drive.log"))


def pgn_of(name: str) -> int:
    return database().group(name).pgn


def is_group(msg: can.Message, name: str) -> bool:
    return parse_id(msg.arbitration_id).pgn == pgn_of(name)


def copy(msg: can.Message, **changes: Any) -> can.Message:
    fields = dict(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id, is_extended_id=True,
                  data=bytes(msg.data), is_rx=True)
    fields.update(changes)
    return can.Message(**fields)


def with_source(msg: can.Message, source: int, **changes: Any) -> can.Message:
    ident = parse_id(msg.arbitration_id)
    return copy(msg, arbitration_id=make_id(ident.pgn, source, ident.priority), **changes)


def set_bytes(msg: can.Message, at: int, raw: bytes) -> can.Message:
    """``raw`` written from byte ``at`` (0-based) of the data."""
    data = bytearray(msg.data)
    data[at:at + len(raw)] = raw
    return copy(msg, data=bytes(data))


def write_log(path: Path, messages: Iterable[can.Message]) -> Path:
    with can.CanutilsLogWriter(path, channel="can0") as writer:
        for msg in sorted(messages, key=lambda m: m.timestamp):
            writer.on_message_received(msg)
    return path


def config_with(drive: Path, tmp: Path, bus: str) -> Path:
    """The simulated vehicle with a [bus] table of its own."""
    path = tmp / "vehicle.toml"
    path.write_text((drive / "vehicle.toml").read_text() + "\n[bus]\n" + bus + "\n")
    return path


def analyse(messages: Iterable[can.Message], config: Path | None = None) -> Report:
    a = Analyzer(load_config(config) if config is not None else None)
    a.feed_all(messages)
    return a.report({"kind": "log", "path": "test"})


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def cli(*args: str, tty: bool = False) -> tuple[int, str, str]:
    """``tyrewatch diag ARGS`` in this process (``tty``: standard error is a terminal)."""
    out, err = io.StringIO(), Terminal() if tty else io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["diag", *args])
    return code, out.getvalue(), err.getvalue()


def diag_json(*args: str) -> tuple[int, dict[str, Any]]:
    code, out, err = cli(*args, "--json")
    assert err == ""
    report = json.loads(out)
    jsonschema.validate(report, schema())
    return code, report


def row(report: Report, group: str) -> InputRow:
    return next(r for r in report.inputs if r.group == group)


def signal(report: Report, group: str, name: str) -> SignalReport:
    return next(s for s in row(report, group).signals if s.name == name)


def problems(report: Report) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for f in report.findings:
        if f.level == "problem":
            out.setdefault(f.subject, []).append(f.text)
    return out


# ------------------------------------------------------------------------- bus load


def test_crc15_is_the_can_crc() -> None:
    # The CRC catalogue's check value of CRC-15/CAN for the ASCII bytes "123456789".
    assert crc15(int.from_bytes(b"123456789", "big"), 72) == 0x059E


def test_frame_bits_against_a_hand_count() -> None:
    # 11-bit ID 0, DLC 0: SOF..DLC are 19 zeros and their CRC is 0, so 34 zero bits get
    # a stuff bit after every five (6), and the 13 unstuffed tail bits follow: 53.
    std = can.Message(arbitration_id=0, is_extended_id=False, dlc=0, data=b"")
    assert exact_bits(std) == 34 + 6 + 13
    # 29-bit 0x18FEF100 (CCVS1 from 0x00), eight zero bytes. Its bits, SOF to CRC:
    #   0 | 11000111111 | 1 1 | 101111000100000000 | 0 | 00 | 1000 | 64 × 0 | CRC 0x71B0
    # Runs needing stuff bits: nine 1s (ID-A end, SRR, IDE, ID-B's first) → 1; eleven 0s
    # (ID-B end, RTR, r1, r0) → 2; 67 0s (DLC end and the data) → 13; none in the CRC
    # 111000110110000. 118 + 16 + 13 = 147; the worst case is 118 + 29 + 13 = 160.
    ext = can.Message(arbitration_id=0x18FEF100, is_extended_id=True, data=bytes(8))
    value, n = frame_fields(0x18FEF100, True, False, 8, bytes(8))
    assert n == 103 and crc15(value, n) == 0x71B0
    assert stuff_bits((value << 15) | 0x71B0, 118) == 16
    assert exact_bits(ext) == 147
    assert worst_case_bits(ext) == 160 and worst_case_bits(std) == 55
    # A remote frame carries no data bits whatever its DLC.
    rtr = can.Message(arbitration_id=0, is_extended_id=False, is_remote_frame=True, dlc=8)
    assert worst_case_bits(rtr) == 55


def test_stuffing_matches_the_bit_by_bit_rule() -> None:
    def reference(value: int, nbits: int) -> int:
        count, last, run = 0, -1, 0
        for i in range(nbits - 1, -1, -1):
            b = (value >> i) & 1
            run = run + 1 if b == last else 1
            last = b
            if run == 5:
                count, last, run = count + 1, b ^ 1, 1
        return count

    rng = random.Random(6)
    for _ in range(3000):
        n = rng.randint(1, 160)
        v = rng.getrandbits(n) & rng.getrandbits(n)  # sparse ones: long runs of zeros
        assert stuff_bits(v, n) == reference(v, n)


def test_bus_load_of_a_known_mix_against_the_configured_bitrate(drive: Path, tmp_path: Path) -> None:
    # 2 s, one frame per ms alternating the two hand-counted frames above, at 250 kbit/s:
    # each second 500 × 147 + 500 × 53 = 100000 bits → 40 % (worst case 500 × 215 → 43 %).
    t0 = 1_767_225_600.0
    ext = {"arbitration_id": 0x18FEF100, "is_extended_id": True, "data": bytes(8)}
    std = {"arbitration_id": 0, "is_extended_id": False, "dlc": 0}
    mix = [can.Message(timestamp=t0 + i / 1000, **(ext if i % 2 == 0 else std)) for i in range(2000)]
    mix.append(can.Message(timestamp=t0 + 0.5, is_error_frame=True))
    config = load_config(config_with(drive, tmp_path, "bitrate = 250000"))
    a = Analyzer(config, start=t0)
    a.feed_all(mix)
    load = a.report({"kind": "live", "interface": "virtual", "channel": "x", "seconds": 2.0},
                    end=t0 + 2.0).bus_load
    assert load.bitrate == 250000 and load.frames == 2000 and load.error_frames == 1
    assert load.bits == 1000 * 147 + 1000 * 53
    assert load.percent == pytest.approx(40.0)
    assert load.worst_case_percent == pytest.approx(43.0)
    per_second = (load.per_second_min, load.per_second_mean, load.per_second_max)
    assert per_second == pytest.approx((40.0, 40.0, 40.0))
    assert load.frames_per_second == pytest.approx(1000.0)


def test_per_second_load_shows_a_burst() -> None:
    bl = BusLoad(500000, start=0.0)
    for i in range(100):  # all in the second second
        bl.add(can.Message(timestamp=1.0 + i / 1000, arbitration_id=0, is_extended_id=False, dlc=0))
    f = bl.figures(3.0)
    assert f.per_second_min == 0.0 and f.per_second_max == pytest.approx(100 * 53 * 100 / 500000)
    assert f.per_second_mean == pytest.approx(f.per_second_max / 3)


# -------------------------------------------------------------------- timing verdicts


def stream_of(times: Iterable[float]) -> Stream:
    s = Stream(pgn=0xF009, source=0x0B)
    for t in times:
        s.add(t, 6, 0xFF)
    return s


@pytest.mark.parametrize(("times", "verdict", "reason"), [
    ([i * 0.010 for i in range(200)], "ok", None),
    ([i * 0.004 for i in range(500)], "ok", None),  # 2.5× the rate, steady: a sender's choice
    ([i * 0.0009 for i in range(2223)], "fast", "every 0.9 ms: 11.1× the expected rate (10 ms)"),
    ([i * 0.016 for i in range(125)], "slow", "every 16 ms, expected 10 ms"),
    # Every fourth frame 6 ms late: intervals 16, 4, 10, 10 ms.
    ([i * 0.010 + (0.006 if i % 4 == 1 else 0.0) for i in range(201)], "irregular",
     "jitter p99 6 ms on a 10 ms"),
    ([i * 0.010 for i in range(201) if not 50 <= i < 54], "irregular",
     "1 silence over 3 cycles (longest 50 ms)"),
    ([i * 0.010 for i in range(100)], "irregular", "1 silence over 3 cycles (longest 1010 ms)"),  # it stops
])
def test_timing_verdicts(times: list[float], verdict: str, reason: str | None) -> None:
    t = judge(stream_of(times), 0.010, (0.0, 2.0))
    assert t.verdict == verdict
    assert (reason is None and t.reasons == ()) or any(reason in r for r in t.reasons), t.reasons


def test_on_change_group_is_not_jittery_and_no_frame_is_missing() -> None:
    # A status sent every 100 ms and, on three changes, in between.
    times = sorted([i * 0.1 for i in range(20)] + [0.505, 1.02, 1.33])
    assert judge(stream_of(times), 0.1, (0.0, 1.95)).verdict == "irregular"
    assert judge(stream_of(times), 0.1, (0.0, 1.95), on_change=True).verdict == "ok"
    assert judge(None, 0.1, (0.0, 2.0)).verdict == "missing"
    assert judge(None, None, (0.0, 2.0)).verdict is None
    assert judge(stream_of([0.5]), 0.1, (0.0, 2.0)).verdict == "slow"


# ------------------------------------------------------------------------ recordings


def test_simulated_recording_is_healthy(drive: Path) -> None:
    code, report = diag_json(str(drive / "drive.log"), "--config", str(drive / "vehicle.toml"))
    assert code == 0 and report["healthy"] and report["exit_status"] == 0
    assert report["findings"] == []
    assert [r["group"] for r in report["inputs"]] == [*REQUIRED, "CCVS1"]
    assert all(r["healthy"] and r["present"] and r["rate_verdict"] == "ok" for r in report["inputs"])
    assert all(s["verdict"] == "ok" for r in report["inputs"] for s in r["signals"])
    verdicts = {(g["name"], g["source"]): g["verdict"] for g in report["parameter_groups"]}
    assert verdicts == {("VDC2", 0x0B): "ok", ("HRW", 0x0B): "ok", ("EEC1", 0x00): "ok", ("ETC2", 0x03): "ok",
                        ("EBC3", 0x0B): "ok", ("ASC4", 0x2F): "ok", ("CCVS1", 0x00): "ok",
                        ("TRLR_DYN", 0xA1): "ok", ("TRLR_WS", 0xA1): "ok", ("TRLR_SUSP1", 0xA1): "ok",
                        ("TRLR_SUSP2", 0xA1): "ok"}
    ebc3 = next(g for g in report["parameter_groups"] if g["name"] == "EBC3")
    # Five times faster than the DBC's 100 ms, steadily: ok.
    assert ebc3["expected_cycle_ms"] == 100 and ebc3["median_period_ms"] == pytest.approx(20, abs=0.1)
    assert ebc3["jitter_p99_ms"] < 1.0
    assert report["bus_load"]["bitrate"] == 500000 and 10 < report["bus_load"]["percent"] < 25
    assert report["bus_load"]["percent"] < report["bus_load"]["worst_case_percent"]


def test_recording_without_config_and_as_tables(drive: Path) -> None:
    code, out, err = cli(str(drive / "drive.log"))
    assert code == 0 and err == ""
    assert "exit 0: everything tyrewatch needs is present and healthy" in out
    for text in ("Inputs tyrewatch needs", "Parameter groups seen", "TRLR_SUSP2", "500 kbit/s", "Findings"):
        assert text in out


def test_missing_articulation_sensor_is_a_warning(frames: list[can.Message]) -> None:
    # What `tyrewatch simulate --no-articulation-sensor` sends: the angle field 0xFFFF.
    edited = [set_bytes(m, 6, b"\xff\xff") if is_group(m, "TRLR_DYN") else m for m in frames]
    report = analyse(edited)
    assert report.exit_status == 0
    s = signal(report, "TRLR_DYN", "ArticulationAngle")
    assert s.verdict == "not_available" and s.not_available_fraction == 1.0 and s.optional
    assert row(report, "TRLR_DYN").healthy
    assert any("integrated from the yaw rates" in f.text for f in report.findings if f.level == "warning")


def drop(name: str) -> Callable[[list[can.Message]], list[can.Message]]:
    return lambda fs: [m for m in fs if not is_group(m, name)]


def keep_every(name: str, n: int) -> Callable[[list[can.Message]], list[can.Message]]:
    def edit(fs: list[can.Message]) -> list[can.Message]:
        out, k = [], 0
        for m in fs:
            if is_group(m, name):
                k += 1
                if k % n:
                    continue
            out.append(m)
        return out
    return edit


def jitter(name: str, amplitude: float) -> Callable[[list[can.Message]], list[can.Message]]:
    def edit(fs: list[can.Message]) -> list[can.Message]:
        rng = random.Random(3)
        return [copy(m, timestamp=m.timestamp + rng.uniform(-amplitude, amplitude))
                if is_group(m, name) else m for m in fs]
    return edit


def silence(name: str, start: float, seconds: float) -> Callable[[list[can.Message]], list[can.Message]]:
    def edit(fs: list[can.Message]) -> list[can.Message]:
        t0 = fs[0].timestamp + start
        return [m for m in fs if not (is_group(m, name) and t0 <= m.timestamp < t0 + seconds)]
    return edit


def fill(name: str, at: int, raw: bytes) -> Callable[[list[can.Message]], list[can.Message]]:
    return lambda fs: [set_bytes(m, at, raw) if is_group(m, name) else m for m in fs]


def second_source(name: str, source: int) -> Callable[[list[can.Message]], list[can.Message]]:
    return lambda fs: fs + [with_source(m, source, timestamp=m.timestamp + 0.003)
                            for m in fs if is_group(m, name)]


def scale_speed(name: str, at: int, factor: float) -> Callable[[list[can.Message]], list[can.Message]]:
    def edit(fs: list[can.Message]) -> list[can.Message]:
        out = []
        for m in fs:
            if is_group(m, name):
                raw = int.from_bytes(m.data[at:at + 2], "little")
                m = set_bytes(m, at, round(raw * factor).to_bytes(2, "little"))
            out.append(m)
        return out
    return edit


def shorten(name: str, length: int) -> Callable[[list[can.Message]], list[can.Message]]:
    return lambda fs: [copy(m, data=bytes(m.data[:length])) if is_group(m, name) else m for m in fs]


# (edit, group, rate verdict, {signal: verdict}, words of the problem)
FAULTS = {
    "removed": (drop("ETC2"), "ETC2", "missing", {}, "missing: no frame received; no gear ratio"),
    "slowed": (keep_every("HRW", 3), "HRW", "slow", {}, "slow: every 60 ms, expected 20 ms"),
    "jittery": (jitter("TRLR_WS", 0.008), "TRLR_WS", "irregular", {}, "irregular: jitter p99"),
    "dropout": (silence("VDC2", 2.0, 0.2), "VDC2", "irregular", {}, "1 silence over 3 cycles (longest 2"),
    "not available": (fill("ASC4", 0, b"\xff" * 8), "ASC4", "ok",
                      {"BellowPressFrontAxleLeft": "not_available"},
                      "BellowPressFrontAxleLeft: not available: 100% of frames n/a or error"),
    "error codes": (fill("EEC1", 2, b"\xfe"), "EEC1", "ok", {"ActualEnginePercentTorque": "not_available"},
                    "100% of frames n/a or error (100% error)"),
    "two sources": (second_source("EBC3", 0x0C), "EBC3", "ok", {},
                    "sent by 2 sources (0x0B, 0x0C): the decoder keeps the first it hears (0x0B)"),
    "stuck": (fill("VDC2", 3, (32200).to_bytes(2, "little")), "VDC2", "ok", {"YawRate": "stuck"},
              "YawRate: stuck: held 0.01066 rad/s for 6.0 s while moving"),
    "disagrees": (scale_speed("HRW", 0, 1.3), "HRW", "ok", {"FrontAxleLeftWheelSpeed": "disagrees"},
                  "FrontAxleLeftWheelSpeed: disagrees: +30% against the CCVS1 vehicle speed"),
    "out of range": (fill("TRLR_SUSP1", 0, (15000).to_bytes(2, "little")), "TRLR_SUSP1", "ok",
                     {"Axle1LeftBellowPressure": "out_of_range"}, "1500..1500 kPa seen, plausible 0..1000"),
    "too short": (shorten("ETC2", 4), "ETC2", "ok", {}, "60 frames, none usable (short_dlc 60)"),
}


@pytest.mark.parametrize("fault", FAULTS)
def test_each_fault_has_its_verdict_and_nothing_else(frames: list[can.Message], fault: str) -> None:
    edit, group, rate, signal_verdicts, words = FAULTS[fault]
    report = analyse(edit(list(frames)))
    r = row(report, group)
    assert report.exit_status == 3
    assert list(problems(report)) == [group]
    assert not r.healthy and r.rate_verdict == rate
    assert any(words in p for p in r.problems), r.problems
    for name, verdict in signal_verdicts.items():
        assert signal(report, group, name).verdict == verdict
    others = [s.verdict for x in report.inputs for s in x.signals if x.group != group]
    assert set(others) == {"ok"}


def test_removed_group_says_what_the_estimate_loses(frames: list[can.Message]) -> None:
    report = analyse(drop("TRLR_DYN")(list(frames)))
    r = row(report, "TRLR_DYN")
    assert not r.present and r.frames == 0 and r.source_used is None
    assert "trailer lateral force cannot be estimated" in r.problems[0]
    assert len(r.lost_outputs) == 20  # a core input: the estimate goes to fault
    assert row(analyse(drop("ETC2")(list(frames))), "ETC2").lost_outputs == FX
    assert all(g.name != "TRLR_DYN" for g in report.parameter_groups)


def test_second_source_gets_its_own_row(frames: list[can.Message]) -> None:
    report = analyse(second_source("EBC3", 0x0C)(list(frames)))
    rows = [g for g in report.parameter_groups if g.name == "EBC3"]
    assert [(g.source, g.count, g.verdict) for g in rows] == [(0x0B, 300, "ok"), (0x0C, 300, "ok")]
    assert row(report, "EBC3").sources == [0x0B, 0x0C]
    assert report.decoder_rejections["conflicting_source"] == 300


def test_pinned_sensor_node_ignores_other_sources(drive: Path, frames: list[can.Message],
                                                  tmp_path: Path) -> None:
    config = config_with(drive, tmp_path, "sensor_node_address = 0xA1")
    report = analyse(second_source("TRLR_WS", 0xA2)(list(frames)), config)
    r = row(report, "TRLR_WS")
    assert report.exit_status == 0 and r.healthy and r.pinned_source == 0xA1 and r.sources == [0xA1, 0xA2]
    assert r.warnings == ["also sent by 0xA2: ignored (bus.sensor_node_address pins 0xA1)"]
    moved = [with_source(m, 0xA2) if is_group(m, "TRLR_WS") else m for m in frames]
    r = row(analyse(moved, config), "TRLR_WS")
    assert not r.present and r.problems[0].startswith(
        "missing from the pinned sensor node 0xA1 (sent only by 0xA2, ignored)")


def test_a_config_without_trailer_axle_3_does_not_need_its_bellows(drive: Path, frames: list[can.Message],
                                                                   tmp_path: Path) -> None:
    text = (drive / "vehicle.toml").read_text()
    # The last [[axle]] table is trailer3; the axle group's centre moves to the two left.
    text = text[:text.rindex("[[axle]]")]
    text = re.sub(r"(?m)^cog_to_axle_group = .*$", "cog_to_axle_group = 1.4022", text)
    config = tmp_path / "two_axles.toml"
    config.write_text(text)
    assert [a.name for a in load_config(config).axles] == ["front", "rear", "trailer1", "trailer2"]
    report = analyse(fill("TRLR_SUSP2", 0, b"\xff" * 4)(list(frames)), config)
    assert signal(report, "TRLR_SUSP2", "Axle3LeftBellowPressure").verdict == "unused"
    assert signal(report, "TRLR_SUSP2", "TrailerBrakePressure").verdict == "ok"
    assert row(report, "TRLR_SUSP2").healthy and report.exit_status == 0


def test_combined_faults_through_the_command_line(drive: Path, frames: list[can.Message],
                                                  tmp_path: Path) -> None:
    edited = list(frames)
    for name in ("removed", "slowed", "not available", "two sources"):
        edited = FAULTS[name][0](edited)
    log = write_log(tmp_path / "faulty.log", edited)
    code, report = diag_json(str(log), "--config", str(drive / "vehicle.toml"))
    assert code == 3 and not report["healthy"] and report["exit_status"] == 3
    status = {r["group"]: (r["present"], r["rate_verdict"], r["healthy"]) for r in report["inputs"]}
    assert status["ETC2"] == (False, "missing", False)
    assert status["HRW"] == (True, "slow", False)
    assert status["ASC4"] == (True, "ok", False)
    assert status["EBC3"] == (True, "ok", False)
    assert status["VDC2"] == (True, "ok", True)
    assert {f["subject"] for f in report["findings"] if f["level"] == "problem"} == {"ETC2", "HRW", "ASC4",
                                                                                     "EBC3"}
    asc4 = next(r for r in report["inputs"] if r["group"] == "ASC4")
    assert asc4["not_available_fraction"] == 1.0 and asc4["signals"][0]["min"] is None
    code, out, _ = cli(str(log), "--config", str(drive / "vehicle.toml"))
    assert code == 3 and "exit 3: 7 problems with what tyrewatch needs" in out


# --------------------------------------------------------------------------- network


def cm(source: int, destination: int, data: bytes, t: float) -> can.Message:
    return can.Message(timestamp=t, arbitration_id=make_id(transport.PGN_TP_CM, source, 7, destination),
                       is_extended_id=True, data=data)


def dt(source: int, destination: int, seq: int, chunk: bytes, t: float) -> can.Message:
    return can.Message(timestamp=t, arbitration_id=make_id(transport.PGN_TP_DT, source, 7, destination),
                       is_extended_id=True, data=bytes((seq,)) + chunk.ljust(7, b"\xff"))


def network_traffic(t0: float) -> list[can.Message]:
    brakes = Name(identity_number=11, function=9, vehicle_system=1)
    rival = Name(identity_number=99, function=9)
    orphan = Name(identity_number=7, function=60, arbitrary_address_capable=False)
    out = [address_claimed(brakes, 0x0B, t0 + 0.1), address_claimed(rival, 0x0B, t0 + 0.2),
           address_claimed(rival, 0x80, t0 + 0.5), address_claimed(orphan, 0xFE, t0 + 0.6),
           can.Message(timestamp=t0 + 0.05, arbitration_id=make_id(PGN_REQUEST, 0xF9, 6, GLOBAL),
                       is_extended_id=True, data=PGN_ADDRESS_CLAIMED.to_bytes(3, "little"))]
    # The brakes' DM1: two DTCs, so a BAM; one names the steering angle tyrewatch uses.
    dm1 = Dm1(0x0B)
    dm1.observe([Dtc(1807, 2), Dtc(100, 1)])
    dm1.observe([Dtc(1807, 2)])
    dm1.observe([Dtc(1807, 2), Dtc(100, 1)])
    out += dm1.frames(t0 + 1.0)
    # The engine's: one DTC in a single frame, amber lamp on (byte 1 bits 3-4 = 01).
    engine = Dm1(0x00)
    engine.observe([Dtc(110, 0)])
    frame = engine.frames(t0 + 1.5)[0]
    out.append(set_bytes(frame, 0, b"\x04"))
    # An RTS/CTS transfer of 20 bytes (3 packets) from 0x03 to 0x0B, acknowledged.
    pgn = 0xEF00
    body = bytes(range(20))
    out.append(cm(0x03, 0x0B, bytes((16, 20, 0, 3, 3)) + pgn.to_bytes(3, "little"), t0 + 2.0))
    out.append(cm(0x0B, 0x03, bytes((17, 3, 1, 0xFF, 0xFF)) + pgn.to_bytes(3, "little"), t0 + 2.01))
    out += [dt(0x03, 0x0B, k + 1, body[7 * k:7 * k + 7], t0 + 2.02 + 0.01 * k) for k in range(3)]
    out.append(cm(0x0B, 0x03, bytes((19, 20, 0, 3, 0xFF)) + pgn.to_bytes(3, "little"), t0 + 2.1))
    # One RTS the receiver aborts, one BAM that stops after its first packet.
    out.append(cm(0x03, 0x0B, bytes((16, 30, 0, 5, 5)) + pgn.to_bytes(3, "little"), t0 + 3.0))
    out.append(cm(0x0B, 0x03, bytes((255, 1, 0xFF, 0xFF, 0xFF)) + pgn.to_bytes(3, "little"), t0 + 3.01))
    out.append(cm(0x2F, GLOBAL, bytes((32, 16, 0, 3, 0xFF)) + (0xFEE0).to_bytes(3, "little"), t0 + 3.5))
    out.append(dt(0x2F, GLOBAL, 1, bytes(7), t0 + 3.55))
    return [copy(m) for m in out]


def test_network_claims_requests_dm1_and_transport(frames: list[can.Message]) -> None:
    report = analyse(list(frames) + network_traffic(frames[0].timestamp))
    net = report.network
    claims = [(c.address, c.fields["identity_number"], c.conflict) for c in net.address_claims]
    assert claims == [(0x0B, 11, True), (0x0B, 99, True), (0x80, 99, False), (0xFE, 7, False)]
    assert net.address_claims[0].fields["function"] == 9
    assert list(net.conflicts) == ["0x0B"] and len(net.conflicts["0x0B"]) == 2
    assert net.cannot_claim == [str(Name(identity_number=7, function=60, arbitrary_address_capable=False))]
    assert [(r.requester, r.destination, r.pgn, r.pgn_name, r.count) for r in net.requests] == [
        (0xF9, 0xFF, 60928, "AC", 1)]
    brakes, engine = (next(d for d in net.dm1 if d.source == sa) for sa in (0x0B, 0x00))
    assert brakes.multi_packet == 1 and brakes.lamps["amber_warning"] == "off"
    assert [(d.spn, d.fmi, d.occurrence, d.active, d.used_by) for d in brakes.dtcs] == [
        (100, 1, 2, True, None), (1807, 2, 1, True, "VDC2.SteerWheelAngle")]
    assert engine.multi_packet == 0 and engine.lamps["amber_warning"] == "on"
    assert [(d.spn, d.fmi) for d in engine.dtcs] == [(110, 0)]
    bam, rts = net.transport
    assert (bam.started, bam.completed, bam.timed_out, bam.incomplete) == (2, 1, 0, 1)
    assert bam.completed_by_pgn == {"65226": 1}
    assert (rts.started, rts.completed, rts.aborted) == (2, 1, 1) and rts.completed_by_pgn == {str(0xEF00): 1}
    # The steering angle's DTC makes VDC2 unhealthy; the rest are warnings.
    assert problems(report) == {"VDC2": ["0x0B reports DTC SPN 1807 (SteerWheelAngle) FMI 2 (occurrence 1) "
                                         "in its DM1"]}
    warnings = {f.text for f in report.findings if f.level == "warning"}
    assert "lamp on: amber warning" in warnings
    assert any(w.startswith("0x0B claimed by 2 NAMEs") for w in warnings)
    assert "1 of 2 sessions not completed" in warnings


def test_network_tables_and_json(drive: Path, frames: list[can.Message], tmp_path: Path) -> None:
    log = write_log(tmp_path / "network.log", list(frames) + network_traffic(frames[0].timestamp))
    code, report = diag_json(str(log))
    assert code == 3 and len(report["network"]["address_claims"]) == 4
    code, out, _ = cli(str(log))
    assert code == 3
    for text in ("Address claims", "CONFLICT", "DM1 (active DTCs) by source",
                 "1807/2 ×1 = VDC2.SteerWheelAngle", "Transport protocol sessions", "Requests (PGN 59904)"):
        assert text in out


# ------------------------------------------------------------------------ usage, errors


@pytest.mark.parametrize(("args", "message"), [
    ([], "tyrewatch diag: error: give a LOG to analyse, or --config F to listen to its bus"),
    (["x.log", "--seconds", "3"], "tyrewatch diag: error: --seconds: only when listening to a live bus"),
    (["nothere.log"], "tyrewatch diag: error: nothere.log: no such file"),
    (["--config", "nothere.toml", "--seconds", "0"],
     "tyrewatch diag: error: --seconds 0: must be more than 0"),
])
def test_bad_usage_exits_2_with_one_line(args: list[str], message: str) -> None:
    code, out, err = cli(*args)
    assert code == 2 and out == ""
    assert err.startswith(message) and err.count("\n") == 1


def test_a_log_without_frames_and_a_bad_config_exit_2(drive: Path, tmp_path: Path) -> None:
    empty = tmp_path / "empty.log"
    empty.write_text("not a frame\n")
    code, _, err = cli(str(empty))
    assert code == 2 and err.startswith(f"tyrewatch diag: error: {empty}: no CAN frames found")
    bad = tmp_path / "bad.toml"
    bad.write_text("[bus]\nbitrate = 3\n")
    code, _, err = cli(str(drive / "drive.log"), "--config", str(bad))
    assert code == 2 and err.count("\n") == 1 and "bus.bitrate" in err


def test_schema_option_prints_the_schema() -> None:
    code, out, _ = cli("--schema")
    assert code == 0 and json.loads(out) == schema()
    jsonschema.Draft202012Validator.check_schema(schema())


# ---------------------------------------------------------------------------- live bus


class Sender(threading.Thread):
    """Plays frames onto a python-can virtual channel at their pace (stamped on sending),
    from the moment ``listeners`` buses (itself included) are on the channel."""

    def __init__(self, channel: str, frames: list[can.Message], seconds: float, listeners: int) -> None:
        super().__init__(daemon=True)
        self.channel = channel
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.frames = frames
        self.seconds = seconds
        self.listeners = listeners
        self.sent = 0

    def run(self) -> None:
        deadline = time.monotonic() + 30.0
        while len(virtual.channels.get(self.channel, ())) < self.listeners and time.monotonic() < deadline:
            time.sleep(0.005)
        t0, log0 = time.monotonic(), self.frames[0].timestamp
        for msg in self.frames:
            due = msg.timestamp - log0
            if due > self.seconds:
                break
            delay = t0 + due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.bus.send(msg)
            self.sent += 1
        self.bus.shutdown()


def test_live_diag_listens_without_sending(drive: Path, frames: list[can.Message], tmp_path: Path) -> None:
    channel = f"tw-diag-{id(tmp_path)}"
    config = config_with(drive, tmp_path, f'interface = "virtual"\nchannel = "{channel}"')
    observer = can.Bus(interface="virtual", channel=channel)
    # Everything but the trailer's sensor node, a bus error and a bus-off.
    traffic = [copy(m) for m in frames if parse_id(m.arbitration_id).source != 0xA1]
    t = traffic[0].timestamp
    traffic += [can.Message(timestamp=t + 0.2, is_error_frame=True, arbitration_id=0x088),
                can.Message(timestamp=t + 0.3, is_error_frame=True, arbitration_id=0x040)]
    # Diag listens 1.5 s of these 3 s from when it opens the bus: the first 1.5 s are heard.
    traffic.sort(key=lambda m: m.timestamp)
    sender = Sender(channel, traffic, seconds=3.0, listeners=3)  # itself, the observer and diag
    try:
        sender.start()
        code, out, err = cli("--config", str(config), "--seconds", "1.5", "--json", tty=True)
        sender.join(5.0)
        seen = 0
        while observer.recv(0.0) is not None:
            seen += 1
    finally:
        observer.shutdown()
    assert code == 3
    assert f"listening on virtual {channel}" in err  # the progress bar, on a terminal only
    report = json.loads(out)
    jsonschema.validate(report, schema())
    assert report["source"] == {"kind": "live", "interface": "virtual", "channel": channel, "seconds": 1.5}
    # Every frame on the channel was the sender's: diag sent nothing.
    assert seen == sender.sent
    status = {r["group"]: r["present"] for r in report["inputs"]}
    assert status == {**dict.fromkeys(REQUIRED, True), "CCVS1": True,
                      **dict.fromkeys(("TRLR_DYN", "TRLR_WS", "TRLR_SUSP1", "TRLR_SUSP2"), False)}
    assert report["error_frames"] == {"bus_error": 1, "bus_off": 1, "protocol": 1}
    assert report["bus_off"] == 1
    bus_problems = [f["text"] for f in report["findings"]
                    if f["subject"] == "bus" and f["level"] == "problem"]
    assert bus_problems == ["1 bus-off event(s): the controller left the bus and frames were lost"]
    assert 0 < report["bus_load"]["frames"] <= sender.sent
    assert report["bus_load"]["seconds"] == pytest.approx(1.5, abs=0.05)


def test_live_diag_of_a_bus_that_cannot_be_opened(drive: Path, tmp_path: Path) -> None:
    config = config_with(drive, tmp_path, 'interface = "socketcan"\nchannel = "twnone0"')
    code, out, err = cli("--config", str(config), "--seconds", "0.2")
    assert code == 1 and out == ""
    assert err.startswith("tyrewatch diag: error: cannot open socketcan twnone0") and err.count("\n") == 1


def test_frames_without_a_usable_time_stamp_are_a_counted_warning(frames: list[can.Message]) -> None:
    """A log reader may hand over a frame whose time is NaN or infinite (a damaged BLF):
    diag does not fail on it, and says how many of the group's frames it could not use."""
    bad = [copy(m, timestamp=t) for m, t in zip([m for m in frames if is_group(m, "ETC2")][:2],
                                                (float("nan"), float("inf")), strict=True)]
    report = analyse(list(frames) + bad)
    r = row(report, "ETC2")
    assert report.decoder_rejections["bad_timestamp"] == 2
    assert "2 of 62 frames without a usable time stamp (not decoded)" in r.warnings
    assert r.healthy and report.exit_status == 0
