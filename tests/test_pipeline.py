"""The pipeline shared by the daemon and replay: frames in, TFE_* frames and log records out."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest

from tyrewatch.config import load_config
from tyrewatch.evaluate import replay
from tyrewatch.j1939.codec import database, parse_id
from tyrewatch.names import OUTPUT_NAMES
from tyrewatch.pipeline import Pipeline, replay_frames

TFE = {database().group(n).pgn: n for n in ("TFE_LAT", "TFE_LON", "TFE_FZ1", "TFE_FZ2", "TFE_FZ3")}
STATUS_PGN = database().group("TFE_STATUS").pgn


class RecordingLog:
    """Stands in for the MCAP log: keeps every call."""

    def __init__(self) -> None:
        topics = ("frame", "inputs", "forces", "status", "diagnostics")
        self.calls: dict[str, list[tuple[Any, ...]]] = {k: [] for k in topics}

    def frame(self, *a: Any) -> None:
        self.calls["frame"].append(a)

    def inputs(self, *a: Any) -> None:
        self.calls["inputs"].append(a)

    def forces(self, *a: Any) -> None:
        self.calls["forces"].append(a)

    def status(self, *a: Any) -> None:
        self.calls["status"].append(a)

    def diagnostics(self, *a: Any) -> None:
        self.calls["diagnostics"].append(a)


@pytest.fixture(scope="module")
def dlc(simulated: Callable[..., Path]) -> Path:
    return simulated("dlc")


@pytest.fixture(scope="module")
def run(dlc: Path) -> tuple[Pipeline, RecordingLog, list[tuple[int, list[can.Message]]]]:
    log = RecordingLog()
    p = Pipeline(load_config(dlc / "vehicle.toml"), log=log)
    sent: list[tuple[int, list[can.Message]]] = []
    original = p.cycle

    def cycle(t_ns: int, missed: int = 0) -> list[can.Message]:
        out = original(t_ns, missed)
        sent.append((t_ns, out))
        return out

    p.cycle = cycle  # type: ignore[method-assign]
    for _ in replay_frames(can.LogReader(str(dlc / "drive.log")), p):
        pass
    return p, log, sent


def test_same_estimates_as_the_bare_estimator(dlc: Path, run) -> None:
    """The pipeline adds plumbing, not arithmetic: bit-equal to evaluate.replay."""
    _, log, _ = run
    ref = replay(dlc)
    index = {int(t): i for i, t in enumerate(ref.truth["time_ns"])}
    compared = 0
    for t_ns, values, _state in log.calls["forces"]:
        i = index.get(t_ns)
        if i is None:
            continue
        for name in OUTPUT_NAMES:
            got = np.nan if values[name] is None else values[name]
            assert got == ref.estimate[name][i] or (np.isnan(got) and np.isnan(ref.estimate[name][i]))
        compared += 1
    assert compared >= len(ref.truth["time_ns"]) - 2


def test_every_cycle_sends_the_five_estimate_frames_and_status_every_100_ms(run) -> None:
    _, _, sent = run
    status_times = []
    for t_ns, frames in sent:
        pgns = [parse_id(m.arbitration_id).pgn for m in frames]
        assert pgns[:5] == list(TFE)
        for m in frames:
            ident = parse_id(m.arbitration_id)
            assert (ident.priority, ident.source) == (6, 0xA0)
            assert m.is_extended_id and m.dlc == 8
        if STATUS_PGN in pgns:
            status_times.append(t_ns)
    gaps = np.diff(status_times)
    assert gaps.max() <= 100_000_000  # 100 ms at most, more often on change
    assert (gaps == 100_000_000).sum() > 0.5 * len(gaps)


def test_status_on_change_carries_a_sequence_counter(run) -> None:
    _, log, sent = run
    db = database()
    seqs, states = [], []
    for _, frames in sent:
        for m in frames:
            if parse_id(m.arbitration_id).pgn == STATUS_PGN:
                v = db.group("TFE_STATUS").message.decode(m.data, decode_choices=False)
                seqs.append(v["sequence_counter"])
                states.append(v["state"])
    assert seqs[:20] == [i % 16 for i in range(20)]
    assert states[0] == 0 and 2 in states  # starts, becomes valid
    # each state change is announced in the cycle it happens
    changes = [i for i in range(1, len(log.calls["forces"]))
               if log.calls["forces"][i][2] != log.calls["forces"][i - 1][2]]
    status_ns = {c[0] for c in log.calls["status"]}
    assert changes and all(log.calls["forces"][i][0] in status_ns for i in changes)


def test_sent_frames_decode_to_the_estimates_within_one_bit(run) -> None:
    _, log, sent = run
    db = database()
    forces = {c[0]: c[1] for c in log.calls["forces"]}
    resolution = {"TFE_LAT": 10.0, "TFE_LON": 10.0, "TFE_FZ1": 2.0, "TFE_FZ2": 2.0, "TFE_FZ3": 2.0}
    checked = 0
    for t_ns, frames in sent[-500:]:
        for m in frames[:5]:
            name = TFE[parse_id(m.arbitration_id).pgn]
            msg = db.group(name).message
            decoded = msg.decode(m.data, decode_choices=False)
            raw = msg.decode(m.data, decode_choices=False, scaling=False)
            for sig, value in decoded.items():
                if sig not in OUTPUT_NAMES:
                    continue
                est = forces[t_ns][sig]
                if est is None:
                    assert raw[sig] == (0xFF if sig.startswith("ltr") else 0xFFFF), sig
                    continue
                step = 0.01 if sig.startswith("ltr") else resolution[name]
                assert abs(value - est) <= step / 2 + 1e-9, (sig, value, est)
                checked += 1
    assert checked > 400 * 18


def test_log_gets_inputs_forces_each_cycle_and_diagnostics_each_second(run) -> None:
    p, log, sent = run
    assert len(log.calls["inputs"]) == len(log.calls["forces"]) == len(sent) == p.cycles
    t = [c[0] for c in log.calls["diagnostics"]]
    assert np.all(np.diff(t) == 1_000_000_000)
    last = log.calls["diagnostics"][-1][1]
    assert last["frames_received"] <= p.frames_received and last["decoded"]["VDC2"] > 0
    inputs = log.calls["inputs"][-1][1]
    assert len(inputs) > 20 and all(isinstance(v, float) for v in inputs.values())
    rx = sum(1 for c in log.calls["frame"] if c[4] == "rx")
    tx = sum(1 for c in log.calls["frame"] if c[4] == "tx")
    assert rx == p.frames_received and tx == p.frames_sent == sum(len(f) for _, f in sent)


def test_listen_only_sends_nothing_but_still_estimates_and_logs(dlc: Path) -> None:
    log = RecordingLog()
    p = Pipeline(load_config(dlc / "vehicle.toml"), log=log, transmit=False)
    frames = list(can.LogReader(str(dlc / "drive.log")))[:3000]
    outs = []
    for msg in frames:
        p.receive(msg)
    for k in range(50):
        outs.extend(p.cycle(round(frames[-1].timestamp * 1e9) + k * 10_000_000))
    assert outs == [] and p.frames_sent == 0
    assert len(log.calls["forces"]) == 50 and log.calls["status"]
    assert not [c for c in log.calls["frame"] if c[4] == "tx"]


def test_new_address_after_a_claim(dlc: Path) -> None:
    p = Pipeline(load_config(dlc / "vehicle.toml"))
    p.set_address(0x81)
    out = p.cycle(1_000_000_000)
    assert {parse_id(m.arbitration_id).source for m in out} == {0x81}
    own = can.Message(arbitration_id=out[0].arbitration_id, data=out[0].data, is_extended_id=True)
    p.receive(own)
    assert p.decoder.counters["own_output"] == 1


def test_recorded_tx_frames_are_not_inputs(dlc: Path) -> None:
    """A tyrewatch MCAP holds its own outputs as tx frames: replaying must not read them."""
    frames = list(can.LogReader(str(dlc / "drive.log")))[:2000]
    tx = [can.Message(timestamp=m.timestamp, arbitration_id=0x18FF40A0, data=bytes(8), is_extended_id=True,
                      is_rx=False) for m in frames[::10]]
    p = Pipeline(load_config(dlc / "vehicle.toml"))
    for _ in replay_frames(sorted(frames + tx, key=lambda m: m.timestamp), p):
        pass
    assert p.frames_received == len(frames)
    assert p.decoder.counters["own_output"] == 0


@pytest.mark.parametrize("stamp", [float("nan"), float("inf"), float("-inf"), 1e300])
def test_a_frame_without_a_usable_time_is_counted_not_raised(dlc: Path, stamp: float) -> None:
    """A reader or interface that hands over a frame with no finite time (a fuzzed BLF, a
    driver's bug): it cannot be applied at a time nor logged at one; counted and dropped."""
    log = RecordingLog()
    p = Pipeline(load_config(dlc / "vehicle.toml"), log=log)
    vdc2 = can.Message(arbitration_id=0x18F0090B, data=bytes(8), timestamp=stamp)
    p.receive(vdc2)
    assert p.decoder.counters["bad_timestamp"] == 1
    assert log.calls["frame"] == [] and sum(p.decoder.decoded.values()) == 0
    vdc2.timestamp = 100.0
    p.receive(vdc2)  # the next good frame is taken as usual
    assert len(log.calls["frame"]) == 1 and p.decoder.decoded["VDC2"] == 1
