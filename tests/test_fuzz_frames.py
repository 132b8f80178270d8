"""Frame decoding and dispatch, fuzzed (issue 7, "Bad input, fuzzed"; docs/reliability.md).

Hypothesis draws frames the way a bus can garble them — 11- and 29-bit identifiers, every
parameter group of the DBC with payloads built field by field from random, n/a, error,
reserved and boundary codes, DLCs of 0-15 that may disagree with the data, remote and
error frames, timestamps that jump or are no number — and sends them through
``InputDecoder`` alone, then through ``tyrewatch.pipeline.replay_frames`` (decode,
``Estimator.handle``, ``step``, ``OutputEncoder``) with ``bench/fuzz_frames.py``'s
``Checks`` as the log, which checks every record: every frame accounted for, every
TFE_* field valid or n/a and n/a exactly where the estimate has none, no NaN or
infinity in an estimate, an input, a diagnostic or the estimator's state.

Deterministic: ``derandomize`` (examples derived from each test's name), no example
database, a fixed seed for the long run; the regression cases found by fuzzing are the
``@example``s. Bounded: a few seconds of CPU in all. ``python bench/fuzz_frames.py``
is the same check over 1 000 000 frames.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import can
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from tyrewatch.config import Config, load_config
from tyrewatch.estimator.core import Estimator, EstimatorParams
from tyrewatch.estimator.inputs import InputState
from tyrewatch.estimator.plausibility import Plausibility
from tyrewatch.estimator.vertical import BellowPressureFilter
from tyrewatch.j1939.codec import (
    INPUT_GROUPS,
    REJECTIONS,
    SENSOR_NODE_GROUPS,
    InputDecoder,
    database,
    make_id,
)
from tyrewatch.pipeline import Pipeline, replay_frames

ROOT = Path(__file__).resolve().parents[1]
T0 = 1_767_225_600.0
DB = database()
GROUPS = list(DB)
SPECIAL_BYTES = (0x00, 0x01, 0x7F, 0x80, 0xFA, 0xFB, 0xFD, 0xFE, 0xFF)

FUZZ = settings(derandomize=True, database=None, deadline=None, print_blob=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _bench() -> Any:
    spec = importlib.util.spec_from_file_location("fuzz_frames", ROOT / "bench" / "fuzz_frames.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


ff = _bench()


@pytest.fixture(scope="module")
def drive(simulated: Callable[..., Path]) -> Path:
    return simulated("dlc", "--duration", "8")  # the drive tests/test_logs.py reads too


@pytest.fixture(scope="module")
def recording(drive: Path) -> list[can.Message]:
    return list(can.LogReader(str(drive / "drive.log")))


@pytest.fixture(scope="module")
def config(drive: Path) -> Config:
    return load_config(drive / "vehicle.toml")


# ---------------------------------------------------------------------- strategies


@st.composite
def payloads(draw: st.DrawFn, size: int | None = None) -> bytes:
    n = draw(st.integers(0, 8)) if size is None else size
    return bytes(draw(st.lists(st.sampled_from(SPECIAL_BYTES) | st.integers(0, 255), min_size=n, max_size=n)))


@st.composite
def field_payload(draw: st.DrawFn, group_name: str) -> bytes:
    """Every field of the group one of: random, n/a, error, reserved, max, max + 1, 0."""
    g = DB.group(group_name)
    w = draw(st.integers(0, (1 << 8 * g.length) - 1))
    for s in g.signals:
        top = (1 << s.length) - 1
        codes = [top, 0, s.raw_max, min(s.raw_max + 1, top)]
        if s.length >= 8:
            codes += [0xFE << (s.length - 8), 0xFB << (s.length - 8), (0xFF << (s.length - 8)) - 1]
        elif s.length > 1:
            codes.append(top - 1)
        raw = draw(st.sampled_from(codes) | st.integers(0, top))
        w = (w & ~(top << s.start)) | (raw << s.start)
    return w.to_bytes(g.length, "little")


@st.composite
def frames(draw: st.DrawFn) -> dict[str, Any]:
    """One frame's fields (a dict: a can.Message is mutable, hypothesis wants values)."""
    kind = draw(st.sampled_from(("group", "group", "group", "group", "id29", "id11", "remote", "error")))
    data = draw(payloads())
    extended, remote, error = True, False, False
    if kind in ("group", "remote", "error"):
        g = draw(st.sampled_from(GROUPS))
        source = draw(st.sampled_from((g.source, 0xA0, 0xA1, 0xFE, 0xFF)) | st.integers(0, 255))
        destination = draw(st.sampled_from((0xFF, 0xA0)) | st.integers(0, 255)) if g.pdu1 else 0xFF
        can_id = make_id(g.pgn, source, draw(st.integers(0, 7)), destination)
        if kind == "group" and draw(st.booleans()):
            data = draw(field_payload(g.name))
        remote, error = kind == "remote", kind == "error"
        if remote:
            data = b""
    elif kind == "id29":
        can_id = draw(st.integers(0, (1 << 29) - 1))
    else:  # an 11-bit identifier, or one that is not even that with the 11-bit flag
        can_id = draw(st.integers(0, 0x7FF) | st.integers(0x800, (1 << 29) - 1))
        extended = False
    dlc = len(data) if draw(st.integers(0, 4)) else draw(st.integers(0, 15))  # a lying DLC now and then
    step = draw(st.sampled_from((0.0, 0.001, 0.005, 0.01, -0.2, 0.2)) | st.floats(-0.02, 0.02))
    bad_time = draw(st.sampled_from((None,) * 30 + (math.nan, math.inf, -math.inf)))
    return {"can_id": can_id, "extended": extended, "data": data, "dlc": dlc, "remote": remote,
            "error": error, "step": step, "bad_time": bad_time}


def messages(specs: list[dict[str, Any]], t0: float = T0) -> list[can.Message]:
    out, t = [], t0
    for f in specs:
        t += f["step"]
        m = can.Message(timestamp=t if f["bad_time"] is None else f["bad_time"], arbitration_id=f["can_id"],
                        is_extended_id=f["extended"], is_remote_frame=f["remote"], is_error_frame=f["error"],
                        data=f["data"], dlc=f["dlc"], check=False)
        out.append(m)
    return out


def spec(can_id: int, data: str, dlc: int | None = None, *, step: float = 0.01, extended: bool = True,
         remote: bool = False, error: bool = False, bad_time: float | None = None) -> dict[str, Any]:
    payload = bytes.fromhex(data)
    return {"can_id": can_id, "extended": extended, "data": payload,
            "dlc": len(payload) if dlc is None else dlc, "remote": remote, "error": error, "step": step,
            "bad_time": bad_time}


VDC2 = "00 7D 60 00 80 00 7E 82"
HRW = "00 3C 00 3C 00 3C 00 3C"

# ---------------------------------------------------------------------- the decoder alone


def _raw(group: Any, data: bytes, signal: Any) -> int:
    return (int.from_bytes(data[:group.length], "little") >> signal.start) & ((1 << signal.length) - 1)


@settings(FUZZ, max_examples=100)
@given(specs=st.lists(frames(), max_size=40), pinned=st.booleans())
@example(specs=[spec(0x18F0090B, VDC2, dlc=3)], pinned=False)  # DLC 3, 8 bytes: short, not decoded
@example(specs=[spec(0x18F0090B, VDC2[:8], dlc=8)], pinned=False)  # DLC 8, 3 bytes of data
@example(specs=[spec(0x18F0090B, VDC2 + " 01 02", dlc=10)], pinned=False)  # longer: the group's 8 bytes
@example(specs=[spec(0x18FE6E0B, HRW, bad_time=math.nan), spec(0x18FE6E33, HRW)], pinned=False)
@example(specs=[spec(0x18FF10A2, "00" * 8), spec(0x18FF10A1, "FF" * 8)], pinned=True)
def test_decoder_accepts_exactly_what_it_should(specs: list[dict[str, Any]], pinned: bool) -> None:
    dec = InputDecoder(dict.fromkeys(SENSOR_NODE_GROUPS, 0xA1) if pinned else None)
    for m in messages(specs):
        d = dec.decode(m)
        if d is None:
            continue
        g = DB.group(d.name)
        assert g.name in INPUT_GROUPS and not m.is_remote_frame and not m.is_error_frame and m.is_extended_id
        assert (m.arbitration_id >> 8) & (0x3FFFF if g.pgn & 0xFF else 0x3FF00) == g.pgn
        assert min(len(m.data), m.dlc) >= g.length and math.isfinite(d.timestamp)
        assert d.source == m.arbitration_id & 0xFF and d.priority == (m.arbitration_id >> 26) & 7
        assert list(d.values) == [s.name for s in g.signals]
        data = bytes(m.data)
        for s in g.signals:
            raw, value = _raw(g, data, s), d.values[s.name]
            assert isinstance(value, float)
            if raw <= s.raw_max and not (s.length > 1 and raw >= _missing_from(s)):
                assert value == pytest.approx(raw * s.scale + s.offset, rel=1e-12, abs=1e-12), s.name
            else:
                assert math.isnan(value), (s.name, raw)
            if s.length % 8 == 0:
                in_error = raw >> (s.length - 8) == 0xFE
            else:
                in_error = s.length > 1 and raw == (1 << s.length) - 2
            assert (s.name in d.errors) == in_error, (s.name, raw)
    assert sum(dec.decoded.values()) + sum(dec.counters.values()) == len(specs)
    assert set(dec.counters) <= set(REJECTIONS)


def _missing_from(s: Any) -> int:
    """The lowest J1939 error / n/a code of a field (its top byte 0xFE.. for whole bytes)."""
    return 0xFE << (s.length - 8) if s.length % 8 == 0 else (1 << s.length) - 2


# ---------------------------------------------------------------------- the pipeline


def _run(config: Config, msgs: list[can.Message]) -> Any:
    checks = ff.Checks()
    p = Pipeline(config, log=checks)
    for _ in replay_frames(msgs, p):
        pass
    checks.accounting(p, len(msgs))
    checks.state(p, "end")
    return p, checks


@settings(FUZZ, max_examples=40)
@given(specs=st.lists(frames(), max_size=60), pinned=st.booleans())
@example(specs=[spec(0x18FF40A0, VDC2), spec(0x18F009A0, VDC2), spec(0x18FF4517, VDC2)], pinned=False)
@example(specs=[spec(0x18F0090B, VDC2, bad_time=math.inf), spec(0x18F0090B, VDC2, step=-0.3)], pinned=False)
def test_pipeline_takes_any_frames(config: Config, specs: list[dict[str, Any]], pinned: bool) -> None:
    if pinned:
        config = replace(config, bus=replace(config.bus, sensor_node_address=0xA1))
    _, checks = _run(config, messages(specs))
    assert not checks.problems, checks.problems


@st.composite
def damage(draw: st.DrawFn, n: int) -> list[tuple[int, str, int]]:
    """Damage to a clean recording: (frame index, what, a number for it)."""
    what = st.sampled_from(("na", "error", "flip", "random", "cut", "dlc", "source", "time", "drop",
                            "repeat"))
    return draw(st.lists(st.tuples(st.integers(0, n - 1), what, st.integers(0, 2**32 - 1)), max_size=40))


def _damaged(recording: list[can.Message], n: int, hits: list[tuple[int, str, int]]) -> list[can.Message]:
    out = [can.Message(timestamp=m.timestamp, arbitration_id=m.arbitration_id, is_extended_id=True,
                       data=bytes(m.data), dlc=m.dlc) for m in recording[:n]]
    extra: list[can.Message] = []
    for i, what, x in hits:
        m = out[i]
        data = bytearray(m.data)
        if what in ("na", "error", "random") and data:
            data[x % len(data)] = 0xFF if what == "na" else 0xFE if what == "error" else (x >> 8) & 0xFF
        elif what == "flip" and data:
            data[x % len(data)] ^= 1 << ((x >> 8) % 8)
        elif what == "cut":
            data = data[:x % len(data)] if data else data
        elif what == "source":
            m.arbitration_id = (m.arbitration_id & ~0xFF) | (x & 0xFF)
        elif what == "time":
            m.timestamp += ((x % 4001) - 2000) / 1000.0  # ±2 s
        elif what == "drop":
            m.is_rx = False  # a frame the log marks as sent: replay skips it
        elif what == "repeat":
            extra.append(can.Message(timestamp=m.timestamp, arbitration_id=m.arbitration_id,
                                     is_extended_id=True, data=bytes(m.data)))
        m.data = data
        m.dlc = len(data) if what != "dlc" else x % 16
    return out + extra


@settings(FUZZ, max_examples=20)
@given(hits=damage(900))
def test_a_damaged_drive(config: Config, recording: list[can.Message],
                         hits: list[tuple[int, str, int]]) -> None:
    """The first 1.5 s of the drive (valid from 0.5 s on), damaged: the checks hold in
    every state the estimator goes through, valid included."""
    msgs = _damaged(recording, 900, hits)
    checks = ff.Checks()
    p = Pipeline(config, log=checks)
    for _ in replay_frames(msgs, p):
        pass
    checks.accounting(p, sum(m.is_rx for m in msgs))
    checks.state(p, "end")
    assert not checks.problems, checks.problems


def test_fuzz_run_with_storms_recovers(config: Config, recording: list[can.Message]) -> None:
    """bench/fuzz_frames.py's fuzzer over ≈ 4.5 s of a busy bus (15 000 frames, seed 7):
    calm 2 s, storm 1.5 s, calm; every check holds, and the estimate is valid again within
    ``RECOVERY_S`` of clean drive after the run."""
    fuzzer = ff.FrameFuzzer(recording, seed=7, calm=2.0, storm=1.5)
    report = ff.fuzz(config, (next(fuzzer) for _ in range(15_000)), recording, state_every=100,
                     phase_of=fuzzer.phase_of)
    assert report.ok, report.checks.problems
    assert report.states["valid"] > 50 and report.states["fault"] + report.states["degraded"] > 0
    # 0.3-2.4 s measured here; 7.7 s before the differentiator's and the observer's
    # restarts and the plausibility checks' clipped noise averages (docs/reliability.md).
    assert report.recovered_after is not None and report.recovered_after < 3.5
    d = report.pipeline.decoder
    assert {"conflicting_source", "short_dlc", "unknown_pgn", "remote", "error_frame"} <= set(d.counters)


def test_after_each_storm_the_estimate_is_valid_again_within_4_s(config: Config,
                                                                 recording: list[can.Message]) -> None:
    """The fuzzer's own rhythm (seed 3, 12 s calm, 4 s storm, 300 000 frames ≈ 90 s):
    every calm phase after a storm is valid again within 4 s (2.5-3.6 s measured).
    A storm's garbage is decoded and used; it wound the differentiator's and the
    super-twisting observer's integrals up far past anything a truck does, and they
    unwind at only their gains per second: 4.8 s, 6.1 s and two calm phases never
    valid again, before both restarted on such values (``RESET_X1``, the observer's
    limits). The plausibility checks' noise averages held the wheels erratic for 7-8 s
    before their samples were clipped (``NOISE_CLIP``)."""
    fuzzer = ff.FrameFuzzer(recording, seed=3)
    report = ff.fuzz(config, (next(fuzzer) for _ in range(300_000)), None, state_every=1000,
                     phase_of=fuzzer.phase_of)
    assert report.ok, report.checks.problems
    times = report.calm_recovery
    assert len(times) >= 4 and all(x is not None and x < 4.0 for x in times), times
    d = report.pipeline.estimate.diagnostics
    assert d["differentiator_restarts"] > 0 and d["observer_restarts"] > 0, d


# ---------------------------------------------------------------------- handle's fast path


def _inputmap_handle(est: Estimator, t: float, group: str, values: dict[str, float]) -> None:
    """What ``Estimator.handle`` did before its per-group handlers: ``InputMap.update``,
    and the bellow pressures queued for the filter (which is fed as ``step`` starts)."""
    from tyrewatch.estimator.core import _BELLOWS, _MAPPED_GROUPS

    if group in _MAPPED_GROUPS:
        est.map.update(est.inputs, group, t, values)
    bellows = _BELLOWS.get(group)
    if bellows is not None:
        axles, names = bellows
        est._queue_bellows((t, axles, *(values.get(n, math.nan) for n in names)))


def _state(est: Estimator) -> tuple[Any, ...]:
    est._feed_bellows()
    f = est.vertical.filter
    sig = [(k, s.value, s.time, s.count) for k, s in est.inputs.signals.items()]
    return (sig, dict(est.inputs.group_time), dict(est.inputs.group_period),
            [list(x) for x in f.s], list(f.t), list(f.p_ride), list(f.innovation_ms))


@st.composite
def group_values(draw: st.DrawFn) -> tuple[float, str, dict[str, float]]:
    g = draw(st.sampled_from([DB.group(n) for n in INPUT_GROUPS] + [DB.group("TFE_LAT")]))
    number = st.sampled_from((math.nan, math.inf, -math.inf, 0.0, -0.0)) | st.floats(-1e4, 1e4)
    values = {s.name: draw(number) for s in g.signals if draw(st.integers(0, 12))}  # one missing now and then
    if draw(st.integers(0, 10)) == 0:
        values["NotASignal"] = draw(number)
    return draw(st.floats(0.0, 0.05)), g.name, values


@pytest.fixture(scope="module")
def estimators(config: Config) -> tuple[Estimator, Estimator]:
    params = EstimatorParams.from_config(config)
    return Estimator(params), Estimator(params)


@settings(FUZZ, max_examples=100)
@given(steps=st.lists(group_values(), max_size=50))
@example(steps=[(0.0, "ASC4", {"BellowPressRearAxleLeft": 0.0, "BellowPressRearAxleRight": -203.0}),
                (0.0, "ASC4", {"BellowPressRearAxleLeft": 0.0, "BellowPressRearAxleRight": 0.0})])
def test_handle_matches_inputmap(estimators: tuple[Estimator, Estimator],
                                 steps: list[tuple[float, str, dict[str, float]]]) -> None:
    """The per-group handlers do what ``InputMap.update`` does, bit for bit, for any
    values (NaN, ±inf, ±0, missing or extra keys, an unknown group); the bellow filter
    takes any of them (regression: a pressure below vacuum raised a TypeError in it)."""
    fast, generic = estimators
    for est in estimators:  # fresh inputs and filter: the estimators are shared by the examples
        est.inputs = InputState()
        est.vertical.filter = BellowPressureFilter()
        est._bellow_queue = []
        # Fresh checks too: each example starts its clock at T0 again, which the previous
        # example's frames would make "back in time" (a new object rather than a patched
        # method, which a mypyc-compiled Plausibility would refuse).
        rp = est.p.rigid
        est.checks = Plausibility(est.p.axles, rp.rw, rp.rwt, rp.steering_ratio, est._loads)
    t = T0
    for dt, group, values in steps:
        t += dt
        fast.handle(t, group, values)
        _inputmap_handle(generic, t, group, values)
    a, b = _state(fast), _state(generic)
    assert repr(a) == repr(b)
