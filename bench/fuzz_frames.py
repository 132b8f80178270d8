"""Random and corrupted frames through decoding and dispatch, checked (issue 7, "Bad input, fuzzed").

    python bench/fuzz_frames.py [--frames 1000000] [--seed 1] [--pinned] [--cache DIR] [--quick]

The frames of a simulated drive (dlc, simulated once into ``--cache``, see
bench_replay.py), looped with shifted times as a clean stream, are interleaved with, and
replaced by, fuzzed frames (``FrameFuzzer``): random 11- and 29-bit identifiers, every
parameter group of the DBC (inputs, tyrewatch's outputs, RQST, AC, DM1) with payloads
built field by field from random, n/a, error, reserved and boundary codes, the clean
frames corrupted (bytes set to n/a or error codes, bits flipped, cut or padded, a DLC that
disagrees with the data, another priority or source address, flags set), remote and
error frames, and timestamps that jitter, jump back and forth, or are not numbers.
Everything goes through ``tyrewatch.pipeline.replay_frames`` — ``Pipeline.receive``
(``InputDecoder.decode``, ``Estimator.handle``) and, every 10 ms of log time,
``Pipeline.cycle`` (``Estimator.step``, ``OutputEncoder``) — with a log (``Checks``)
that checks every record the pipeline writes. ``--pinned`` pins the sensor node's
groups to its address (``bus.sensor_node_address``), as a truck with that node would.

Checked (``Checks.problems``; any problem is a FAIL, exit status 1):

- no exception escapes (the run stops at the first one and prints it);
- every frame is accounted for: each one given to the pipeline is decoded, rejected by
  the decoder with a reason (``InputDecoder.counters``: the frames the replay skips for
  a timestamp that is not a number are counted there too, as ``bad_timestamp``) or
  dropped as an imitation of tyrewatch (``Pipeline.imitation``);
- every TFE_* frame sent has each field valid or not available (never an error or
  reserved code, never a value out of its range) and a not-available field exactly where
  the estimate has no value; the estimates, the inputs and the diagnostics logged are
  numbers or None, never NaN or infinite;
- the estimator's integrating and filtering state (``FINITE_STATE``) holds no NaN or
  infinity, and no state +inf but the differentiator's gate, checked every
  ``--state-every`` cycles and at the end;
- then a clean stretch of the drive: the estimator must be valid again within
  ``RECOVERY_S`` and its estimates finite (nothing the fuzz did sticks).

Printed: frames and frames/s (the whole replay: decode, dispatch and the cycles with
their checks), the decoder's counts per rejection reason, accepted frames per group,
imitations, cycles per state, and PASS/FAIL.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import random
import re
import statistics
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import can
import numpy as np

from tyrewatch.config import Config, load_config
from tyrewatch.estimator.core import State
from tyrewatch.j1939.codec import INPUT_GROUPS, OUTPUT_GROUPS, STATUS_GROUP, GroupDef, database, make_id
from tyrewatch.names import OUTPUT_NAMES
from tyrewatch.pipeline import Pipeline, replay_frames

OWN_ADDRESS = 0xA0  # the bundled configs' preferred address
SENSOR_NODE = 0xA1
#: s of clean drive in which the estimate must be valid again: the plausibility checks
#: average the bellows' loads over 3 s (plausibility.LOAD_TAU), and a storm's garbage
#: pressures take ~8 s to leave that average.
RECOVERY_S = 15.0
#: The estimator's state that integrates or filters, and so must stay finite (one NaN
#: there would stay for good): path patterns in ``nonfinite_state``'s notation. Elsewhere
#: NaN means "missing" and -inf "never" (a signal's latest value, a time not yet seen, a
#: ride pressure before the first sample, plausibility.py's findings), by design.
FINITE_STATE = (
    r"^estimator\._theta$",
    r"^estimator\._residual_lp\[\d+\]$",
    r"^estimator\._bias_(1|t)\.bias$",
    r"^estimator\._roll\[\d\]\.(k|bias|_sxy|_sxx|_num|_den|_i_f|_i_m|_i_abs|_straight|_steady)$",
    r"^estimator\.observer\.(x|z|residual)\[\d+\]$",
    r"^estimator\.diff\._signals\[\d\]\.(xh|z|dz|last_y|age|since|acc\[\d\])$",
    r"^estimator\.vertical\.filter\.(s\[\d+\]\[\d\]|innovation_ms\[\d+\])$",
)
MUST_BE_FINITE = re.compile("|".join(f"(?:{p})" for p in FINITE_STATE))
#: +inf: only the differentiator's gate, whose ring starts full of it after a (re)start.
INF_ALLOWED = re.compile(r"^estimator\.diff\._signals\[\d\]\.(innov\[\d+\]|gate_rms)$")


# ---------------------------------------------------------------------------- frames


def _cycle_of(group: GroupDef) -> float:
    return (group.cycle_ms or 100) / 1000.0


def clean_stream(frames: Sequence[can.Message], start: float) -> Iterator[can.Message]:
    """``frames`` (a recording) looped forever, each loop shifted to follow the last, from
    ``start``: fresh ``can.Message`` objects (the pipeline rounds their timestamps)."""
    span = frames[-1].timestamp - frames[0].timestamp + 0.01
    shift = start - frames[0].timestamp
    while True:
        for m in frames:
            yield can.Message(timestamp=m.timestamp + shift, arbitration_id=m.arbitration_id,
                              is_extended_id=m.is_extended_id, dlc=m.dlc, data=bytes(m.data))
        shift += span


class FrameFuzzer:
    """An endless, reproducible (``seed``) mix of clean, corrupted and random frames.

    ``clean``: a recording, looped; its frames keep their rhythm (the fuzz clock is theirs,
    plus the jumps). After each, 0-9 fuzzed frames (4.5 on average: with the drive's 620
    frames/s, a bus of ~3 400 frames/s, nearly a loaded 500 kbit/s one): a DBC group with
    a field-by-field payload (55 %), a random 29-bit identifier (20 %), an 11-bit one
    (12 %), a remote or error frame (13 %).

    The fuzz clock alternates a ``calm`` phase of ``calm`` seconds and a ``storm`` of
    ``storm`` seconds:

    - calm: 2 % of the clean frames damaged in ways a receiver can see (``corrupt``),
      fuzzed frames of every group but the inputs (TFE_*, RQST, AC, DM1: they test the
      rejections), timestamps that jitter (±2 ms) or, rarely, are no number;
    - storm: 30 % of the clean frames damaged in any way, a third of the fuzzed
      input-group frames from the group's own sender (garbage that is decoded and
      used), and jumps of the clock back or forth by up to 2 s.

    ``phase_of(t)`` says which phase a time is in; a clean stretch after each storm shows
    whether the estimator recovers (``fuzz`` counts the calm phases that end valid).
    The run starts calm, so the drive's senders are the ones in use when the first storm
    comes (INTERFACE.md's first-source rule: a random node that speaks first would own
    the group)."""

    def __init__(self, clean: Sequence[can.Message], seed: int = 1, start: float | None = None,
                 calm: float = 12.0, storm: float = 4.0) -> None:
        self.rng = random.Random(seed)
        self.db = database()
        self.groups = list(self.db)
        self.others = [g for g in self.groups if g.name not in INPUT_GROUPS]
        self.start = clean[0].timestamp if start is None else start
        self.clean = clean_stream(clean, self.start)
        self.calm, self.storm_s = calm, storm
        self.offset = 0.0  # the jumps so far, added to the clean clock
        self.last = self.start
        self.storm = False
        self._pending: list[can.Message] = []

    def phase_of(self, t: float) -> str:
        """"calm" or "storm" at fuzz-clock time ``t`` (calm first)."""
        return "storm" if (t - self.start - self.offset) % (self.calm + self.storm_s) >= self.calm else "calm"

    def __iter__(self) -> Iterator[can.Message]:
        return self

    def __next__(self) -> can.Message:
        if self._pending:
            return self._pending.pop()
        rng = self.rng
        msg = next(self.clean)
        msg.timestamp += self.offset
        t = msg.timestamp
        self.storm = self.phase_of(t) == "storm"
        if rng.random() < (0.3 if self.storm else 0.02):
            msg = self.corrupt(msg)
        self.time(msg)
        for _ in range(rng.randrange(10)):
            x = rng.random()
            at = t + rng.uniform(0.0, 0.0016)
            if x < 0.55:
                extra = self.group_frame(at)
            elif x < 0.75:
                extra = can.Message(timestamp=at, arbitration_id=rng.getrandbits(29), is_extended_id=True,
                                    data=self.payload(rng.randrange(9)))
            elif x < 0.87:
                extra = can.Message(timestamp=at, arbitration_id=rng.getrandbits(11),
                                    is_extended_id=rng.random() < 0.1, data=self.payload(rng.randrange(9)))
            else:
                extra = self.flagged(self.group_frame(at))
            self.time(extra)
            self._pending.append(extra)
        self._pending.reverse()  # in time order
        return msg

    # ---------------------------------------------------------------- parts
    def payload(self, n: int) -> bytes:
        rng = self.rng
        return bytes(rng.choice((0xFF, 0xFE, 0x00, rng.randrange(256))) for _ in range(n))

    def field_payload(self, group: GroupDef) -> bytes:
        """Each field of ``group`` one of: random, n/a, error, the first reserved code,
        its maximum, one above, zero."""
        rng = self.rng
        w = rng.getrandbits(8 * group.length)  # bits no field covers stay random
        for s in group.signals:
            top = (1 << s.length) - 1
            choices = [rng.randrange(top + 1), top, 0, s.raw_max, min(s.raw_max + 1, top)]
            if s.length >= 8:
                low = s.length - 8  # the codes are in the top byte
                choices += [0xFE << low, (0xFE << low) | rng.randrange(1 << low), 0xFB << low]
            elif s.length > 1:
                choices.append(top - 1)
            raw = rng.choice(choices)
            w = (w & ~(top << s.start)) | (raw << s.start)
        return w.to_bytes(group.length, "little")

    def group_frame(self, t: float) -> can.Message:
        """A frame of any group of the DBC with a field-by-field payload, from its usual
        sender (a third), ours, the sensor node's or any address; in a storm only: when
        calm (and while settling) no input group's. A calm bus with other nodes sending
        the input groups would test the first-source rule (a group whose sender fell
        silent goes to whichever node speaks next), not the estimator's recovery."""
        rng = self.rng
        g = rng.choice(self.groups if self.storm else self.others)
        x = rng.random()
        source = OWN_ADDRESS if x < 0.2 else SENSOR_NODE if x < 0.4 else rng.randrange(256)
        if self.storm and rng.random() < 1 / 3:
            source = g.source
        destination = rng.choice((0xFF, OWN_ADDRESS, rng.randrange(256)))
        can_id = make_id(g.pgn, source, rng.randrange(8), destination if g.pdu1 else 0xFF)
        data = self.field_payload(g)
        msg = can.Message(timestamp=t, arbitration_id=can_id, is_extended_id=True, data=data)
        return self.lie(msg) if rng.random() < 0.1 else msg

    def corrupt(self, msg: can.Message) -> can.Message:
        """One kind of damage. Calm: only what a receiver can see (a byte at an odd
        offset, the top byte of every 16-bit field and any 8-bit one, set to n/a or
        error; cut or padded; a DLC that lies; a duplicate). In a storm also what it
        cannot: bits flipped, bytes set to reserved or random values, another identifier."""
        rng = self.rng
        data = bytearray(msg.data)
        how = rng.randrange(8) if self.storm else rng.choice((0, 2, 3, 7))
        if how == 0 and len(data) > 1:
            for _ in range(rng.randrange(1, 3)):
                data[rng.randrange(len(data) // 2) * 2 + 1] = rng.choice((0xFF, 0xFE))
        elif how == 1 and data:  # bits flipped
            for _ in range(rng.randrange(1, 4)):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
        elif how == 2:  # cut or padded
            data = data[:rng.randrange(len(data) + 1)] if rng.random() < 0.5 else \
                data + self.payload(rng.randrange(1, 9))
        elif how == 3:
            msg.data, msg.dlc = data, len(data)
            return self.lie(msg)
        elif how == 4:  # another priority or source address
            sa = rng.choice((OWN_ADDRESS, SENSOR_NODE, rng.randrange(256)))
            msg.arbitration_id = (msg.arbitration_id & ~0xFF) | sa if rng.random() < 0.6 else \
                (msg.arbitration_id & ~(7 << 26)) | (rng.randrange(8) << 26)
        elif how == 5:  # one identifier bit flipped (another PGN, data page, priority ...)
            msg.arbitration_id ^= 1 << rng.randrange(29)
        elif how == 6 and data:  # bytes reserved, boundary or random
            for i in range(len(data)):
                if rng.random() < 0.5:
                    data[i] = rng.choice((0xFB, 0xFD, 0xFA, 0x00, rng.randrange(256)))
        # else: the frame as it is (the caller sends it twice: a duplicate)
        msg.data, msg.dlc = data, len(data)
        return msg

    def lie(self, msg: can.Message) -> can.Message:
        """A DLC that is not the data's length (0-15: classic CAN's codes)."""
        dlc = self.rng.randrange(16)
        while dlc == len(msg.data):
            dlc = self.rng.randrange(16)
        msg.dlc = dlc
        return msg

    def flagged(self, msg: can.Message) -> can.Message:
        rng = self.rng
        if rng.random() < 0.5:
            msg.is_remote_frame, msg.data = True, bytearray()
            msg.dlc = rng.randrange(9)
        else:
            msg.is_error_frame = True
            msg.data = bytearray(self.payload(rng.randrange(9)))
            msg.dlc = len(msg.data)
        return msg

    def time(self, msg: can.Message) -> None:
        """Jitter (±2 ms), a jump back or forth that the clean clock then keeps, or a
        timestamp that is no number."""
        rng = self.rng
        x = rng.random()
        if x < 0.05:
            msg.timestamp += rng.uniform(-0.002, 0.002)
        elif x < 0.05005 and self.storm:  # every ~6 s of storm
            jump = rng.choice((-1.0, 1.0)) * rng.uniform(0.02, 2.0)
            self.offset += jump
            msg.timestamp += jump
        elif x < 0.0505:
            msg.timestamp = rng.choice((math.nan, math.inf, -math.inf))
        elif x < 0.0525:
            msg.timestamp = self.last  # a repeated timestamp
        if math.isfinite(msg.timestamp):
            self.last = msg.timestamp


# ---------------------------------------------------------------------------- checks


class Checks:
    """A pipeline log (``tyrewatch.pipeline.Log``) that checks every record and counts.

    ``frames_rx``: frames the pipeline received (``receive`` logs each one first);
    ``problems``: what failed, at most ``limit`` kept (``failures`` counts them all)."""

    def __init__(self, limit: int = 20) -> None:
        db = database()
        self.groups = {db.group(n).pgn: db.group(n) for n in (*OUTPUT_GROUPS, STATUS_GROUP)}
        self.frames_rx = 0
        self.frames_tx = 0
        self.failures = 0
        self.problems: list[str] = []
        self.kinds: Counter[str] = Counter()
        self.limit = limit
        self.states: Counter[str] = Counter()
        self._forces: dict[str, float | None] = {}

    def problem(self, text: str) -> None:
        """Counted by kind (the text without its numbers); the first of each kind kept."""
        self.failures += 1
        kind = re.sub(r"-?\d[\d.e+-]*|0x[0-9A-Fa-f]+", "#", text.split(": ", 1)[-1])
        if kind not in self.kinds and len(self.problems) < self.limit:
            self.problems.append(text)
        self.kinds[kind] += 1

    # ------------------------------------------------------------------ the Log protocol
    def frame(self, t_ns: int, arbitration_id: int, extended: bool, data: bytes, direction: str) -> None:
        if direction == "rx":
            self.frames_rx += 1
            return
        self.frames_tx += 1
        pgn = (arbitration_id >> 8) & 0x3FFFF
        group = self.groups.get(pgn)
        if group is None:
            self.problem(f"{t_ns}: sent a frame of PGN {pgn} (0x{arbitration_id:08X}), not a TFE_* group")
            return
        if arbitration_id & 0xFF != OWN_ADDRESS or not extended or len(data) != group.length:
            self.problem(f"{t_ns}: {group.name} sent as 0x{arbitration_id:08X} with {len(data)} bytes")
        w = int.from_bytes(data, "little")
        for s in group.signals:
            raw = (w >> s.start) & ((1 << s.length) - 1)
            na = raw == s.not_available
            if s.name == "Reserved" or (group.name != STATUS_GROUP and na):
                if not na:
                    self.problem(f"{t_ns}: {group.name}.{s.name} reserved field {raw:#x}")
                elif s.name in self._forces and self._forces[s.name] is not None \
                        and _encodable(s, self._forces[s.name]):
                    self.problem(f"{t_ns}: {group.name}.{s.name} sent n/a, the estimate is "
                                 f"{self._forces[s.name]}")
                continue
            if raw > s.raw_max:
                self.problem(f"{t_ns}: {group.name}.{s.name} raw {raw:#x} above its maximum {s.raw_max:#x}")
            value = raw * s.scale + s.offset
            if not math.isfinite(value):
                self.problem(f"{t_ns}: {group.name}.{s.name} = {value}")
            if s.name in self._forces:
                estimate = self._forces[s.name]
                if estimate is None:
                    self.problem(f"{t_ns}: {group.name}.{s.name} sent {value}, the estimate has none")
                elif not abs(value - estimate) <= s.scale / 2 * (1 + 1e-9):
                    self.problem(f"{t_ns}: {group.name}.{s.name} sent {value} for the estimate {estimate}")

    def inputs(self, t_ns: int, values: dict[str, float | None]) -> None:
        for k, v in values.items():
            if v is not None and not math.isfinite(v):
                self.problem(f"{t_ns}: input {k} = {v}")

    def forces(self, t_ns: int, values: dict[str, float | None], state: str) -> None:
        self.states[state] += 1
        if set(values) != set(OUTPUT_NAMES):
            self.problem(f"{t_ns}: estimate names {sorted(set(values) ^ set(OUTPUT_NAMES))}")
        for k, v in values.items():
            if v is not None and not (isinstance(v, float) and math.isfinite(v)):
                self.problem(f"{t_ns}: estimate {k} = {v!r}")
        # The cycle logs its estimate before the frames it sends (Pipeline.cycle).
        self._forces = dict(values)

    def status(self, t_ns: int, fields: dict[str, Any]) -> None:
        self._json(t_ns, "status", fields)

    def diagnostics(self, t_ns: int, counters: dict[str, Any]) -> None:
        self._json(t_ns, "diagnostics", counters)

    def _json(self, t_ns: int, what: str, record: dict[str, Any]) -> None:
        try:
            json.dumps(record, allow_nan=False)
        except ValueError as e:
            self.problem(f"{t_ns}: {what} not valid JSON: {e}")

    # ------------------------------------------------------------------ the pipeline
    def accounting(self, p: Pipeline, given: int) -> None:
        """Every frame given to ``replay_frames`` is decoded, rejected or an imitation."""
        d = p.decoder
        decoded, rejected, imitations = sum(d.decoded.values()), sum(d.counters.values()), p.imitation.frames
        total = decoded + rejected + imitations
        if total != given:
            self.problem(f"accounting: {given} frames given, {decoded} decoded + {rejected} rejected "
                         f"({dict(d.counters)}) + {imitations} imitations = {total}")
        unknown = set(d.counters) - set(_rejections())
        if unknown:
            self.problem(f"rejection reasons not in REJECTIONS: {sorted(unknown)}")

    def state(self, p: Pipeline, when: str) -> None:
        for path, value in nonfinite_state(p.estimator):
            if not _allowed(path, value):
                self.problem(f"{when}: estimator state {path} = {value}")


def _rejections() -> tuple[str, ...]:
    from tyrewatch.j1939.codec import REJECTIONS

    return REJECTIONS


def _encodable(signal: Any, value: float) -> bool:
    raw = round((value - signal.offset) / signal.scale)
    return 0 <= raw <= signal.raw_max


def _allowed(path: str, value: float) -> bool:
    if MUST_BE_FINITE.search(path):
        return False
    return not (value == math.inf and not INF_ALLOWED.search(path))


def nonfinite_state(obj: Any, path: str = "estimator") -> list[tuple[str, Any]]:
    """Every NaN or infinite float in the object graph of ``obj`` (tyrewatch objects,
    dicts, lists, tuples, numpy float arrays), with its path."""
    out: list[tuple[str, Any]] = []
    seen: set[int] = set()

    def walk(x: Any, where: str) -> None:
        if isinstance(x, float):
            if not math.isfinite(x):
                out.append((where, x))
            return
        if isinstance(x, (bool, int, str, bytes)) or x is None or id(x) in seen:
            return
        seen.add(id(x))
        if isinstance(x, np.ndarray):
            if x.dtype.kind in "fc":
                for i in np.flatnonzero(~np.isfinite(x)):
                    out.append((f"{where}.flat[{i}]", float(x.flat[i])))
            return
        if isinstance(x, dict):
            for k, v in x.items():
                walk(v, f"{where}[{k!r}]")
        elif isinstance(x, (list, tuple, set, frozenset)):
            for i, v in enumerate(x):
                walk(v, f"{where}[{i}]")
        elif (type(x).__module__ or "").startswith("tyrewatch") and not callable(x):
            fields = dict(getattr(x, "__dict__", {}))
            for cls in type(x).__mro__:
                for name in getattr(cls, "__slots__", ()):
                    if hasattr(x, name):
                        fields[name] = getattr(x, name)
            for k, v in fields.items():
                walk(v, f"{where}.{k}")

    walk(obj, path)
    return out


# ---------------------------------------------------------------------------- a run


class Report:
    def __init__(self, pipeline: Pipeline, checks: Checks, frames: int, cycles: int, seconds: float) -> None:
        self.pipeline, self.checks = pipeline, checks
        self.frames, self.cycles, self.seconds = frames, cycles, seconds
        self.recovered_after: float | None = None
        #: Per calm phase after a storm: seconds into it until the estimate was valid (None: never).
        self.calm_recovery: list[float | None] = []
        self.states: Counter[str] = Counter()
        self.decoded: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self.imitations: Counter[str] = Counter()
        self.sent = 0

    @property
    def ok(self) -> bool:
        return self.checks.failures == 0


def fuzz(config: Config, frames: Iterable[can.Message], clean: Sequence[can.Message] | None = None,
         state_every: int = 1000, phase_of: Callable[[float], str] | None = None) -> Report:
    """``frames`` through a pipeline of ``config`` with ``Checks``; then, with ``clean``
    (a recording), ``RECOVERY_S`` of it after the last frame: the estimate must be valid
    again. An exception from the pipeline propagates (that is a failure in itself).
    ``phase_of`` (``FrameFuzzer.phase_of``): the time to valid of each calm phase after a
    storm goes into ``Report.calm_recovery``."""
    checks = Checks()
    p = Pipeline(config, log=checks)
    given = 0
    cycles = 0
    last = -math.inf

    def counted() -> Iterator[can.Message]:
        nonlocal given, last
        for m in frames:
            given += 1
            if math.isfinite(m.timestamp):
                last = max(last, m.timestamp)
            yield m

    recovery: list[float | None] = []
    phase, calm_since, stormed = "calm", 0.0, False
    start = time.process_time()
    for t_ns, e in replay_frames(counted(), p):
        cycles += 1
        if cycles % state_every == 0:
            checks.state(p, f"cycle {cycles}")
        if phase_of is not None:
            t = t_ns / 1e9
            now = phase_of(t)
            if now != phase:
                phase = now
                if now == "calm":
                    calm_since = t
                    if stormed:
                        recovery.append(None)
                stormed = stormed or now == "storm"
            elif now == "calm" and recovery and recovery[-1] is None and e.state is State.VALID:
                recovery[-1] = t - calm_since
    seconds = time.process_time() - start
    checks.accounting(p, given)
    checks.state(p, "end")
    report = Report(p, checks, given, cycles, seconds)
    report.calm_recovery = recovery
    # The fuzz's own figures, before the recovery's frames and cycles add to them.
    report.states = Counter(checks.states)
    report.decoded = Counter(p.decoder.decoded)
    report.rejected = Counter(p.decoder.counters)
    report.imitations = Counter(p.imitation.counters)
    report.sent = checks.frames_tx
    if clean is not None:
        after = last + 0.5 if math.isfinite(last) else clean[0].timestamp
        stream = clean_stream(clean, after)
        tail = []
        for m in stream:
            if m.timestamp > after + RECOVERY_S:
                break
            tail.append(m)
        valid_at = None
        for t_ns, e in replay_frames(tail, p):
            if e.state is State.VALID and valid_at is None:
                valid_at = t_ns / 1e9 - after
                if any(v is None or not math.isfinite(v) for v in e.values.values()):
                    checks.problem(f"recovery: valid, but estimates {e.values}")
            if valid_at is not None and t_ns / 1e9 - after > valid_at + 0.5:
                break  # valid, and half a second of it checked
        if valid_at is None:
            e = p.estimate
            checks.problem(f"recovery: not valid within {RECOVERY_S} s of a clean drive after the fuzz "
                           f"({'no estimate' if e is None else f'state {e.state.name}, stale {e.stale:#x}'})")
        report.recovered_after = valid_at
        checks.state(p, "after recovery")
    return report


def print_report(r: Report) -> None:
    c = r.checks
    print(f"\n  frames        {r.frames:,} in {r.seconds:.1f} s CPU: {r.frames / r.seconds:,.0f} frames/s "
          f"(decode, dispatch, {r.cycles:,} cycles and the checks)")
    print(f"  decoded       {sum(r.decoded.values()):,}: "
          + ", ".join(f"{k} {v:,}" for k, v in sorted(r.decoded.items())))
    print(f"  rejected      {sum(r.rejected.values()):,}: "
          + ", ".join(f"{k} {v:,}" for k, v in r.rejected.most_common()))
    print(f"  imitations    {sum(r.imitations.values()):,}: "
          + ", ".join(f"{k} {v:,}" for k, v in r.imitations.most_common()))
    print(f"  sent          {r.sent:,} TFE_* frames; cycles by state: "
          + ", ".join(f"{k} {v:,}" for k, v in r.states.most_common()))
    if r.calm_recovery:
        times = sorted(x for x in r.calm_recovery if x is not None)
        after = f": after {statistics.median(times):.2f} s (median), {times[-1]:.2f} s (max)" if times else ""
        print(f"  calm phases   {len(r.calm_recovery)} after a storm, valid again in {len(times)}{after}")
    if r.recovered_after is not None:
        print(f"  recovery      valid {r.recovered_after:.2f} s into the clean drive after the fuzz")
    for text in c.problems:
        print(f"  PROBLEM       {text}")
    if c.kinds:
        print("  problems by kind: " + "; ".join(f"{n} × {k}" for k, n in c.kinds.most_common()))
    print(f"\n  {'PASS' if r.ok else 'FAIL'}: {c.failures} problems")


def main() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    # The imitation guard warns once per kind and source address: hundreds of lines here.
    logging.getLogger("tyrewatch.security").setLevel(logging.ERROR)
    from bench_replay import DEFAULT_CACHE, load_line, machine_line, scenario

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--pinned", action="store_true", help="pin the sensor node's groups to 0xA1")
    ap.add_argument("--state-every", type=int, default=1000, metavar="CYCLES")
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="simulated scenarios (reused)")
    ap.add_argument("--quick", action="store_true", help="100 000 frames")
    args = ap.parse_args()
    n = 100_000 if args.quick else args.frames
    folder = scenario("dlc", args.cache)
    config = load_config(folder / "vehicle.toml")
    if args.pinned:
        config = replace(config, bus=replace(config.bus, sensor_node_address=SENSOR_NODE))
    clean = list(can.LogReader(str(folder / "drive.log")))
    node = "pinned" if args.pinned else "free"
    print(f"# fuzz_frames: {n:,} frames, seed {args.seed}, sensor node {node}; "
          f"python {sys.version.split()[0]}, python-can {can.__version__}")
    print(f"# at start: {load_line()}; {machine_line()}", flush=True)
    fuzzer = FrameFuzzer(clean, args.seed)
    frames = (next(fuzzer) for _ in range(n))
    try:
        report = fuzz(config, frames, clean, args.state_every, fuzzer.phase_of)
    except Exception:
        import traceback

        traceback.print_exc()
        print("\n  FAIL: an exception escaped the pipeline")
        sys.exit(1)
    print_report(report)
    print(f"\n# at end: {load_line()}")
    sys.exit(0 if report.ok else 1)


if __name__ == "__main__":
    main()
