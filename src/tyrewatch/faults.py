"""Fault injectors: small pure functions over a recording's frames (``can.Message``).

Each takes a sequence of frames in log order and returns a new list; the frames given
are never modified (a changed frame is a copy), so one recording feeds every fault of a
campaign. Times (``start``, ``end``, ``at``) are in the frames' own clock: seconds, as
``can.Message.timestamp`` (epoch seconds in a candump log). A window is ``start <= t <
end``. Random faults take a ``seed`` and give the same frames for the same seed.

Groups are named as in the DBC (``"VDC2"``, ``"TRLR_DYN"`` ...) and matched by PGN, as
the decoder matches them (INTERFACE.md section 1); a signal is changed in its raw field,
so the frame carries exactly what a faulty ECU would put on the wire (quantised to the
field's resolution, clipped to its valid range, J1939 n/a as all ones).

Used by ``bench/fault_campaign.py`` (docs/reliability.md) and ``tests/test_faults.py``.
"""

from __future__ import annotations

import dataclasses
import math
import random
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import can

from tyrewatch.config import Config
from tyrewatch.j1939.codec import GroupDef, SignalDef, database, parse_id

#: A signal's new physical value from (frame time, its current physical value); None
#: sends the field as not available.
Transform = Callable[[float, float], float | None]


def copy_frame(msg: can.Message, **changes: Any) -> can.Message:
    """``msg`` with some attributes replaced (a new object: the original is shared)."""
    fields: dict[str, Any] = {
        "timestamp": msg.timestamp, "arbitration_id": msg.arbitration_id,
        "is_extended_id": msg.is_extended_id, "is_remote_frame": msg.is_remote_frame,
        "is_error_frame": msg.is_error_frame, "channel": msg.channel, "dlc": msg.dlc,
        "data": bytes(msg.data), "is_fd": msg.is_fd, "is_rx": msg.is_rx,
    }
    fields.update(changes)
    return can.Message(**fields)


def _group(name: str) -> GroupDef:
    return database().group(name)


def _pgn(msg: can.Message) -> int | None:
    if not msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
        return None
    return parse_id(msg.arbitration_id).pgn


def _pgns(groups: Iterable[str] | None) -> frozenset[int] | None:
    return None if groups is None else frozenset(_group(g).pgn for g in groups)


def _in(t: float, start: float, end: float) -> bool:
    return start <= t < end


# ------------------------------------------------------------------------ frame loss

def drop_random(frames: Sequence[can.Message], fraction: float, *, seed: int = 0,
                groups: Iterable[str] | None = None, start: float = -math.inf,
                end: float = math.inf) -> list[can.Message]:
    """Each frame (of ``groups``, default every frame) in the window is lost with
    probability ``fraction``, independently: a bus with random CRC errors or a receive
    queue that overflows now and then."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"fraction {fraction}: must be 0..1")
    rng = random.Random(seed)
    pgns = _pgns(groups)
    out = []
    for m in frames:
        hit = _in(m.timestamp, start, end) and (pgns is None or _pgn(m) in pgns)
        # One draw per frame whether or not it is eligible, so the losses of a seed do
        # not move when the window or the groups change.
        if rng.random() < fraction and hit:
            continue
        out.append(m)
    return out


def drop_window(frames: Sequence[can.Message], start: float, end: float, *,
                groups: Iterable[str] | None = None) -> list[can.Message]:
    """Every frame (of ``groups``, default all) in ``[start, end)`` is lost: an ECU or
    the sensor node that stops sending, a cable that comes loose."""
    pgns = _pgns(groups)
    return [m for m in frames if not (_in(m.timestamp, start, end) and (pgns is None or _pgn(m) in pgns))]


def drop_bursts(frames: Sequence[can.Message], length: float, period: float, *,
                start: float = -math.inf, end: float = math.inf,
                groups: Iterable[str] | None = None) -> list[can.Message]:
    """Bursts of loss: every frame (of ``groups``) within ``length`` s of the start of
    each ``period`` (counted from ``start``, or from the first frame) is lost, until
    ``end``: a loose connector, an overloaded gateway."""
    if not 0.0 < length <= period:
        raise ValueError(f"burst length {length} s, period {period} s: need 0 < length <= period")
    if not frames:
        return []
    origin = start if math.isfinite(start) else frames[0].timestamp
    pgns = _pgns(groups)
    out = []
    for m in frames:
        t = m.timestamp
        lost = (_in(t, start, end) and (t - origin) % period < length
                and (pgns is None or _pgn(m) in pgns))
        if not lost:
            out.append(m)
    return out


# ------------------------------------------------------------------------ timestamps

def jitter(frames: Sequence[can.Message], amplitude: float, *, seed: int = 0,
           start: float = -math.inf, end: float = math.inf, resort: bool = True) -> list[can.Message]:
    """Every timestamp in the window moved by a uniform random ±``amplitude`` s (frames
    queued behind others, a slow gateway). ``resort``: the log is put back in time order,
    as a receiver records frames in the order they arrive; False keeps the file order,
    so timestamps can step back by up to 2 × ``amplitude``."""
    rng = random.Random(seed)
    out = [copy_frame(m, timestamp=m.timestamp + rng.uniform(-amplitude, amplitude))
           if _in(m.timestamp, start, end) else m for m in frames]
    if resort:
        out.sort(key=lambda m: m.timestamp)  # stable: ties keep the log's order
    return out


def clock_jump(frames: Sequence[can.Message], at: float, jump: float) -> list[can.Message]:
    """The receiver's clock steps by ``jump`` s (forward if positive) at ``at``: every
    frame from then on is stamped ``jump`` later, in the same order (an NTP step of the
    wall clock that stamps SocketCAN frames; a backward jump makes the log's timestamps
    go back)."""
    return [copy_frame(m, timestamp=m.timestamp + jump) if m.timestamp >= at else m for m in frames]


# ------------------------------------------------------------------------ sources

def _with_source(can_id: int, source: int) -> int:
    if not 0 <= source <= 0xFD:
        raise ValueError(f"source address {source:#x}: must be 0..253")
    return (can_id & ~0xFF) | source


def change_source(frames: Sequence[can.Message], groups: Iterable[str], source: int, *,
                  start: float = -math.inf, end: float = math.inf) -> list[can.Message]:
    """Frames of ``groups`` in the window come from ``source`` instead: an ECU that lost
    its address in a J1939-81 contention and claimed another, or was re-flashed."""
    pgns = _pgns(groups)
    assert pgns is not None
    return [copy_frame(m, arbitration_id=_with_source(m.arbitration_id, source))
            if _in(m.timestamp, start, end) and _pgn(m) in pgns else m for m in frames]


def second_source(frames: Sequence[can.Message], group: str, source: int, *,
                  signals: Mapping[str, Transform] | None = None, delay: float = 0.0003,
                  lead: float = 0.0, start: float = -math.inf,
                  end: float = math.inf) -> list[can.Message]:
    """A second ECU sends ``group`` too, from ``source``: a copy of each of the group's
    frames in the window, ``delay`` s later, with ``signals`` changed (its own sensor,
    reading differently). ``lead`` > 0 also sends its first copy that long before the
    genuine sender's first frame of the window, so that it is the first source a
    receiver hears (a second ECU that boots faster)."""
    g = _group(group)
    out: list[can.Message] = []
    first = True
    for m in frames:
        if _pgn(m) == g.pgn and _in(m.timestamp, start, end):
            data = _apply(g, m, signals or {})
            clone = copy_frame(m, arbitration_id=_with_source(m.arbitration_id, source), data=data)
            if first and lead > 0.0:
                out.append(copy_frame(clone, timestamp=m.timestamp - lead))
            first = False
            out.append(m)
            out.append(copy_frame(clone, timestamp=m.timestamp + delay))
        else:
            out.append(m)
    out.sort(key=lambda m: m.timestamp)
    return out


# ------------------------------------------------------------------------ one signal

def raw_field(data: bytes | bytearray, sig: SignalDef) -> int:
    """The raw value of ``sig`` in a frame's data."""
    return (int.from_bytes(bytes(data), "little") >> sig.start) & ((1 << sig.length) - 1)


def _set_raw(data: bytes | bytearray, sig: SignalDef, raw: int) -> bytes:
    w = int.from_bytes(bytes(data), "little")
    mask = ((1 << sig.length) - 1) << sig.start
    w = (w & ~mask) | ((raw << sig.start) & mask)
    return w.to_bytes(len(data), "little")


def physical(raw: int, sig: SignalDef) -> float:
    """The physical value of a raw field; NaN for the J1939 error / n/a / reserved codes."""
    if raw > sig.raw_max:
        return math.nan
    return raw * sig.scale + sig.offset


def to_raw(value: float | None, sig: SignalDef) -> int:
    """The raw field for a physical value: quantised, clipped to the valid range (a
    sensor saturates, it does not wrap), n/a for None or NaN."""
    if value is None or not math.isfinite(value):
        return sig.not_available
    return min(max(round((value - sig.offset) / sig.scale), 0), sig.raw_max)


def _apply(g: GroupDef, m: can.Message, signals: Mapping[str, Transform]) -> bytes:
    data = bytes(m.data)
    for name, fn in signals.items():
        sig = g.signal(name)
        value = physical(raw_field(data, sig), sig)
        if not math.isfinite(value):
            continue  # already missing: a faulty sensor does not make it come back
        data = _set_raw(data, sig, to_raw(fn(m.timestamp, value), sig))
    return data


def modify_signal(frames: Sequence[can.Message], group: str, signal: str, fn: Transform, *,
                  start: float = -math.inf, end: float = math.inf) -> list[can.Message]:
    """Every frame of ``group`` in the window carries ``fn(t, value)`` in ``signal``
    (physical units of the DBC) instead of ``value``; fields already n/a stay so."""
    g = _group(group)
    g.signal(signal)  # unknown names fail here, not silently
    return [copy_frame(m, data=_apply(g, m, {signal: fn}))
            if _pgn(m) == g.pgn and _in(m.timestamp, start, end) and len(m.data) >= g.length else m
            for m in frames]


def stuck(frames: Sequence[can.Message], group: str, signal: str, *,
          start: float = -math.inf, end: float = math.inf) -> list[can.Message]:
    """``signal`` holds the value of the group's first frame in the window until ``end``
    (a frozen sensor whose ECU keeps sending its last reading)."""
    g = _group(group)
    sig = g.signal(signal)
    held: int | None = None
    out = []
    for m in frames:
        if _pgn(m) == g.pgn and _in(m.timestamp, start, end) and len(m.data) >= g.length:
            if held is None:
                held = raw_field(m.data, sig)
            m = copy_frame(m, data=_set_raw(m.data, sig, held))
        out.append(m)
    return out


def bias(frames: Sequence[can.Message], group: str, signal: str, offset: float, *,
         start: float = -math.inf, end: float = math.inf) -> list[can.Message]:
    """``signal`` reads ``offset`` (DBC units) too high: a drifted or mis-zeroed sensor."""
    return modify_signal(frames, group, signal, lambda _t, v: v + offset, start=start, end=end)


def noisy(frames: Sequence[can.Message], group: str, signal: str, sd: float, *, seed: int = 0,
          start: float = -math.inf, end: float = math.inf) -> list[can.Message]:
    """``signal`` carries extra white Gaussian noise of standard deviation ``sd`` (DBC
    units): a failing sensor or a loose ground. To make a sensor of noise σ "× k" noisy,
    pass ``sd = σ·√(k² − 1)`` (:func:`extra_noise`): the variances add."""
    rng = random.Random(seed)
    return modify_signal(frames, group, signal, lambda _t, v: v + rng.gauss(0.0, sd), start=start, end=end)


def extra_noise(sd: float, factor: float) -> float:
    """The noise to add to a signal of noise ``sd`` to make it ``factor`` times as noisy."""
    return sd * math.sqrt(max(factor * factor - 1.0, 0.0))


def not_available(frames: Sequence[can.Message], group: str, signal: str, *,
                  start: float = -math.inf, end: float = math.inf) -> list[can.Message]:
    """``signal`` is sent as J1939 *not available* (all ones) while the rest of the
    frame goes on: a sensor its ECU has declared failed, or a hitch-angle sensor that
    fails while the trailer node keeps running."""
    return modify_signal(frames, group, signal, lambda _t, _v: None, start=start, end=end)


# ------------------------------------------------------------------------ the config

def scale_mass(config: Config, unit: str, factor: float) -> Config:
    """``config`` with ``unit``'s mass (``"tractor"`` or ``"trailer"``) times ``factor``,
    nothing else changed: the configured mass is wrong (a payload entered wrongly, a
    trailer swapped), the truck is not."""
    if unit not in ("tractor", "trailer"):
        raise ValueError(f"unit {unit!r}: tractor or trailer")
    part = getattr(config, unit)
    return dataclasses.replace(config, **{unit: dataclasses.replace(part, mass=part.mass * factor)})


def scale_trailer_load(config: Config, factor: float) -> Config:
    """``config`` with the trailer's mass and yaw inertia times ``factor``: a config
    written for another loading of the trailer (its CoG where it was), as a user's one
    config is on every trip but one."""
    t = config.trailer
    return dataclasses.replace(config, trailer=dataclasses.replace(
        t, mass=t.mass * factor, yaw_inertia=t.yaw_inertia * factor))
