"""The J1939 codec: tyrewatch's inputs and outputs on the bus (INTERFACE.md sections 1-2).

Two layers, kept apart:

* the **database** (:class:`J1939Database`, :func:`database`): what a parameter group
  is — its name, PGN, length, default priority and sender, signals and their scaling —
  read from the project DBC (``tyrewatch.resources.dbc_path()``) through cantools, with a
  PGN index built on top (cantools' own frame-id lookup matches whole identifiers,
  which J1939 must not do);
* the **codec** (:class:`InputDecoder`, :class:`OutputEncoder`): how bytes map to
  values, and which frames are accepted.

Identifiers (J1939-21): priority (3 bits), EDP and DP bits, PDU format PF, PDU
specific PS and source address SA. The PGN is EDP, DP, PF and PS — except that a PDU1
group (PF < 240) carries a destination address in PS, which is not part of its PGN:
:func:`parse_id` returns it separately (``destination``; 0xFF for PDU2 broadcasts).

Matching inputs (INTERFACE.md section 1): by PGN only, any priority. The source
address is free unless pinned (``pinned_sources``, e.g. the TRLR_* groups to
``bus.sensor_node_address``). When it is free, **the first source seen for a PGN is
the one used**: frames of that PGN from any other source are ignored and counted as
``conflicting_source`` — two ECUs sending the same group would otherwise interleave
their values. The choice is released when the chosen source has sent nothing for
``source_timeout`` seconds (frame timestamps, default 1 s = 10 cycles of the slowest
input), so an ECU that re-claims another address is followed; :meth:`InputDecoder.reset`
releases every choice. A frame holds the shorter of its DLC and its data (a DLC that
disagrees with the data is believed where it says less); a frame whose timestamp is not a
finite number is rejected (``bad_timestamp``): its time would be filed as the group's.

Values: physical values in the DBC's units (km/h, kPa, rad, rad/s, m/s², %, rpm), as
floats; a field is ``math.nan`` — never a number — when its raw value is

* in the J1939 *error* or *not available* range: for fields of 8, 16, 24 or 32 bits
  the top byte 0xFE (error) or 0xFF (not available), i.e. 0xFE/0xFF, 0xFE00-0xFFFF,
  ...; for shorter fields the two highest codes (2-bit: 10 error, 11 n/a; 4-bit: 14,
  15), none for 1-bit fields;
* or above the DBC's maximum: the J1939 reserved and parameter-specific codes
  (0xFB00-0xFDFF, 0xFB-0xFD, e.g. gear 251 = park) are not measurements.

Names of the fields that were in the *error* range (as opposed to not available) are
in :attr:`Decoded.errors`, for diagnostics (DM1 FMI 2 against "not fitted").

Outputs (INTERFACE.md section 2): every field raw, unsigned little-endian, packed by
cantools from the DBC (``scaling=False, padding=True, strict=False``: bits no signal
covers are sent as 1s). A value that is None, NaN, infinite or outside the field's
valid range (after rounding to the nearest raw step) is sent as *not available*
(0xFFFF / 0xFF): INTERFACE.md sends n/a "whenever the value is not valid", and a
clamped number would be a wrong value that looks valid. Reserved fields are all ones.
"""

from __future__ import annotations

import math
import struct
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple

import can
import cantools

from tyrewatch.names import OUTPUT_NAMES  # noqa: F401 — re-exported
from tyrewatch.resources import dbc_path

# ---------------------------------------------------------------- the contract's groups

#: Input parameter groups, in the order of the TFE_STATUS stale-input bits (CCVS1 has none).
INPUT_GROUPS = ("VDC2", "HRW", "EEC1", "ETC2", "EBC3", "ASC4", "TRLR_DYN", "TRLR_WS",
                "TRLR_SUSP1", "TRLR_SUSP2", "CCVS1")
#: The proprietary inputs of the trailer sensor node (``bus.sensor_node_address`` pins them).
SENSOR_NODE_GROUPS = ("TRLR_DYN", "TRLR_WS", "TRLR_SUSP1", "TRLR_SUSP2")
#: TFE_STATUS bytes 2-3: bit number of each input group.
STALE_BIT = {name: bit for bit, name in enumerate(INPUT_GROUPS[:10])}
#: The cyclic estimate groups :meth:`OutputEncoder.encode` sends, in order.
OUTPUT_GROUPS = ("TFE_LAT", "TFE_LON", "TFE_FZ1", "TFE_FZ2", "TFE_FZ3")
STATUS_GROUP = "TFE_STATUS"
#: TFE_STATUS state codes (index = raw value).
STATES = ("starting", "converging", "valid", "degraded", "fault")
ROLLOVER_WARNINGS = ("none", "caution", "warning")
MISSED_DEADLINES_MAX = 250  # saturates below the J1939 error/n/a codes 0xFE/0xFF

PRIORITY_DEFAULT = 6
GLOBAL = 0xFF  # destination address "all"; PDU2 groups are always to all
NULL_ADDRESS = 0xFE

# ------------------------------------------------------------------------ identifiers


class J1939Id(NamedTuple):
    priority: int
    pgn: int
    source: int
    destination: int  # PS of a PDU1 group; GLOBAL for PDU2


def parse_id(can_id: int) -> J1939Id:
    """Split a 29-bit identifier into priority, PGN, source and destination address."""
    pf = (can_id >> 16) & 0xFF
    if pf < 240:
        return J1939Id((can_id >> 26) & 7, (can_id >> 8) & 0x3FF00, can_id & 0xFF, (can_id >> 8) & 0xFF)
    return J1939Id((can_id >> 26) & 7, (can_id >> 8) & 0x3FFFF, can_id & 0xFF, GLOBAL)


def make_id(pgn: int, source: int, priority: int = PRIORITY_DEFAULT, destination: int = GLOBAL) -> int:
    """The 29-bit identifier of ``pgn`` sent by ``source`` (to ``destination`` if PDU1)."""
    if not 0 <= pgn <= 0x3FFFF or not 0 <= source <= 0xFF or not 0 <= priority <= 7:
        raise ValueError(f"PGN {pgn:#x}, source {source:#x}, priority {priority}: out of range")
    if (pgn >> 8) & 0xFF < 240:
        if pgn & 0xFF:
            raise ValueError(f"PGN {pgn:#x} is PDU1: its low byte must be 0 (the destination is apart)")
        if not 0 <= destination <= 0xFF:
            raise ValueError(f"destination {destination:#x} out of range")
        pgn |= destination
    return (priority << 26) | (pgn << 8) | source


# --------------------------------------------------------------------------- database


def _invalid_from(length: int, raw_max: int) -> int:
    """Lowest raw value of a field that is not a number (error, n/a, reserved, > max)."""
    if length == 1:
        special = 2
    elif length % 8 == 0:
        special = 0xFE << (length - 8)
    else:
        special = (1 << length) - 2
    return min(special, raw_max + 1)


def _error_range(length: int) -> tuple[int, int]:
    """[low, high) of the J1939 error codes of a field of ``length`` bits."""
    if length == 1:
        return (2, 2)
    if length % 8 == 0:
        return (0xFE << (length - 8), 0xFF << (length - 8))
    return ((1 << length) - 2, (1 << length) - 1)


@dataclass(frozen=True)
class SignalDef:
    """One field of a parameter group: little-endian, unsigned, ``length`` bits at ``start``."""

    name: str
    start: int  # bit, from 0 = byte 1 bit 1
    length: int
    scale: float
    offset: float
    unit: str
    raw_max: int  # largest raw value that is a valid number (from the DBC maximum)
    spn: int | None

    @property
    def not_available(self) -> int:
        return (1 << self.length) - 1


@dataclass(frozen=True)
class GroupDef:
    """One parameter group of the DBC."""

    name: str
    pgn: int
    priority: int  # the DBC's (default) priority
    source: int  # the DBC's typical sender address
    length: int  # bytes
    cycle_ms: int | None
    pdu1: bool
    signals: tuple[SignalDef, ...]
    message: Any = field(repr=False, compare=False)  # cantools.database.can.Message

    def signal(self, name: str) -> SignalDef:
        for s in self.signals:
            if s.name == name:
                return s
        raise KeyError(f"{self.name} has no signal {name!r}")


class J1939Database:
    """The parameter groups of a DBC, indexed by PGN and by name."""

    def __init__(self, path: Path | str | None = None) -> None:
        self.path = Path(path) if path is not None else dbc_path()
        dbc = cantools.database.load_file(str(self.path))
        if not isinstance(dbc, cantools.database.Database):  # a .cdd gives a diagnostics database
            raise ValueError(f"{self.path}: not a CAN database")
        self.dbc = dbc
        self.by_pgn: dict[int, GroupDef] = {}
        self.by_name: dict[str, GroupDef] = {}
        for message in self.dbc.messages:
            ident = parse_id(message.frame_id)
            signals = []
            for s in message.signals:
                if s.byte_order != "little_endian" or s.is_signed or s.is_float or s.multiplexer_ids:
                    raise ValueError(f"{self.path}: {message.name}.{s.name}: only unsigned "
                                     "little-endian integer fields are J1939")
                raw_max = round((s.maximum - s.offset) / s.scale) if s.maximum is not None \
                    else (1 << s.length) - 1
                signals.append(SignalDef(s.name, s.start, s.length, float(s.scale), float(s.offset),
                                         s.unit or "", int(raw_max), s.spn))
            group = GroupDef(message.name, ident.pgn, ident.priority, ident.source, message.length,
                             message.cycle_time, (ident.pgn >> 8) & 0xFF < 240, tuple(signals), message)
            if ident.pgn in self.by_pgn:
                raise ValueError(f"{self.path}: {message.name} and {self.by_pgn[ident.pgn].name} "
                                 f"share PGN {ident.pgn}")
            self.by_pgn[ident.pgn] = group
            self.by_name[message.name] = group

    def group(self, name: str) -> GroupDef:
        try:
            return self.by_name[name]
        except KeyError:
            raise KeyError(f"no parameter group {name!r} in {self.path}") from None

    def __iter__(self):
        return iter(self.by_name.values())


@lru_cache(maxsize=1)
def database() -> J1939Database:
    """The project DBC (loaded once)."""
    return J1939Database()


# ------------------------------------------------------------------------- decoding


class Decoded(NamedTuple):
    """One accepted input frame (immutable; a NamedTuple rather than a frozen dataclass
    because it is made ~620 times a second and a frozen dataclass takes 3× as long).

    ``values``: every signal of the group by its DBC name, physical value in the DBC's
    unit, ``math.nan`` when missing (error, not available, reserved). ``errors``: the
    signals whose raw value was in the J1939 *error* range. ``timestamp``: the frame's,
    in seconds (python-can's).
    """

    name: str
    pgn: int
    source: int
    priority: int
    timestamp: float
    values: dict[str, float]
    errors: tuple[str, ...] = ()


# Counter keys of InputDecoder.counters (one per rejected frame, the first that applies):
# every frame given to ``decode`` is either accepted (``decoded``) or counted under one.
REJECTIONS = (
    "error_frame",  # a CAN error frame
    "remote",  # a remote (RTR) frame
    "standard_id",  # an 11-bit identifier: not J1939
    "unknown_pgn",  # not a parameter group of the DBC
    "not_input",  # RQST, AC, DM1: in the DBC, handled elsewhere (network management)
    "own_output",  # a TFE_* group from our own address (our own frames echoed or replayed)
    "own_pgn_foreign_source",  # a TFE_* group from another address: someone else sends ours
    "short_dlc",  # fewer data bytes than the group's length (by the DLC or by the data)
    "bad_timestamp",  # not a finite number of seconds (replay counts the ones it skips here too)
    "wrong_source",  # a pinned group from another source address
    "conflicting_source",  # a second source for a group whose first source is in use
    "malformed",  # not a usable can.Message at all (decode still does not raise)
)

_DecodeFn = Callable[[bytes | bytearray, float, int], Decoded]


def _unpacking(group: GroupDef) -> tuple[str, list[str]] | None:
    """How to read the group's raw fields with one ``struct`` unpack: (format, the
    expression of each field's raw value over the unpacked cells ``c0, c1, ...``), or None
    when a field is neither a whole byte-aligned 8/16/32-bit cell nor inside one byte."""
    cells: dict[int, tuple[int, str]] = {}  # first byte → (bytes, struct code)
    exprs: list[tuple[int, int, int]] = []  # per field: (first byte of its cell, shift, length)
    for s in group.signals:
        first, last = s.start // 8, (s.start + s.length - 1) // 8
        if s.start % 8 == 0 and s.length in (8, 16, 32):
            cell = (s.length // 8, {8: "B", 16: "H", 32: "I"}[s.length])
        elif first == last:
            cell = (1, "B")
        else:
            return None
        if cells.setdefault(first, cell) != cell:
            return None  # a byte shared by a whole field and a part of one
        exprs.append((first, s.start % 8, s.length))
    name_of: dict[int, str] = {}
    fmt, at = "<", 0
    for first in sorted(cells):
        size, code = cells[first]
        if first < at:
            return None  # cells overlap
        fmt += "x" * (first - at) + code
        name_of[first] = f"c{len(name_of)}"
        at = first + size
    if at > group.length:
        return None
    fmt += "x" * (group.length - at)
    out = []
    for first, shift, length in exprs:
        c, size = name_of[first], cells[first][0]
        if shift == 0 and length == 8 * size:
            out.append(c)
        elif shift + length == 8 * size:
            out.append(f"({c} >> {shift})")
        else:
            mask = (1 << length) - 1
            out.append(f"(({c} >> {shift}) & {mask})" if shift else f"({c} & {mask})")
    return fmt, out


@lru_cache(maxsize=64)  # pure in the group's definition: one compile per group per process
def _compile(group: GroupDef) -> _DecodeFn:
    """A function ``(data, timestamp, can_id) -> Decoded`` for ``group``, specialised to
    its fields; ``data`` is exactly the group's length.

    Generated once per group so that a frame costs one ``struct`` unpack (or, for a
    layout that has fields across byte boundaries, an int.from_bytes and a shift and mask
    per field) and one comparison per field, with every constant inlined (3-5× faster than
    a loop over a field table, and than cantools' decode; closures over field tables
    measured 2-3× slower). Only numbers, a struct format and ``repr`` string literals
    taken from the parsed DBC go into the source, so no DBC text can become code.

    A frame whose every field is a number costs one test; otherwise each missing field's
    value is NaN, and those in the J1939 error range are the NaN object ``_ERROR`` rather
    than ``nan``, so the names of the fields in error are found by one search of the
    values (in C) instead of a test per field.
    """
    unpacking = _unpacking(group)
    lines = ["def decode(data, t, can_id, _from=_from, _unpack=_unpack, nan=nan, E=E, _new=_new, _D=_D):"]
    if unpacking is not None:
        fmt, raws = unpacking
        cells = ", ".join(f"c{i}" for i in range(len(fmt) - 1 - fmt.count("x")))
        lines.append(f"    {cells}, = _unpack(data)")
    else:
        fmt = ""
        lines.append("    w = _from(data, 'little')")
        raws = []
        for i, s in enumerate(group.signals):
            mask = (1 << s.length) - 1
            lines.append(f"    r{i} = (w >> {s.start}) & {mask}" if s.start else f"    r{i} = w & {mask}")
            raws.append(f"r{i}")
    head = f"_D, ({group.name!r}, {group.pgn}, can_id & 255, (can_id >> 26) & 7, t"
    exact, guarded, valid = [], [], []
    for r, s in zip(raws, group.signals, strict=True):
        bad = _invalid_from(s.length, s.raw_max)
        if s.scale == 1.0 and s.offset == 0.0:
            physical = f"float({r})"
        elif s.offset == 0.0:
            physical = f"{r} * {s.scale!r}"
        else:
            physical = f"{r} * {s.scale!r} + {s.offset!r}"
        exact.append(f"{s.name!r}: {physical}")
        low, high = _error_range(s.length)
        missing = f"(E if {low} <= {r} < {high} else nan)" if high > low else "nan"
        guarded.append(f"{s.name!r}: {physical} if {r} < {bad} else {missing}")
        valid.append(f"{r} < {bad}")
    # Every field a number is the usual frame: one test, then no per-field conditionals.
    lines.append("    if " + (" and ".join(valid) or "True") + ":")
    lines.append(f"        return _new({head}, {{" + ", ".join(exact) + "}, ()))")
    lines.append("    v = {" + ", ".join(guarded) + "}")
    lines.append("    if E not in v.values():")
    lines.append(f"        return _new({head}, v, ()))")
    lines.append(f"    return _new({head}, v, tuple([k for k, x in v.items() if x is E])))")
    namespace: dict[str, Any] = {"_from": int.from_bytes, "nan": math.nan, "E": _ERROR, "_new": tuple.__new__,
                                 "_D": Decoded, "_unpack": struct.Struct(fmt).unpack if fmt else None}
    exec(compile("\n".join(lines), f"<j1939 decode {group.name}>", "exec"), namespace)
    return namespace["decode"]


#: The value of a field in the J1939 error range: NaN like every missing field, but this
#: one object, so that ``_compile``'s functions find such fields by identity.
_ERROR = float("nan")


class _Route:
    """One input group's decoding and source state (one per PGN, mutable: the decoder's
    per-frame path touches only this object, no dict of its own)."""

    __slots__ = ("accepted", "active", "decode", "ids", "last", "length", "name", "pgn", "pinned")

    def __init__(self, name: str, pgn: int, length: int, pinned: int | None, decode: _DecodeFn) -> None:
        self.name, self.pgn, self.length, self.pinned, self.decode = name, pgn, length, pinned, decode
        self.active: int | None = pinned  # the source accepted: the pinned one, or the first seen
        self.last = -math.inf  # timestamp of the last frame accepted
        self.accepted = 0
        self.ids: set[int] = set()  # identifiers of this group in InputDecoder._by_id


class InputDecoder:
    """Decodes the input groups of INTERFACE.md section 1 from ``can.Message`` frames.

    ``decode`` never raises for any frame: a frame it does not accept returns None and
    increments one key of :attr:`counters` (see ``REJECTIONS``), so the frames given to
    it are ``sum(decoded.values()) + sum(counters.values())``. Diagnostics:
    ``counters`` (rejections), ``decoded`` (accepted frames per group name),
    ``seen_sources`` (every source address seen per input PGN, accepted or not) and
    ``active_sources`` (the source in use per PGN).

    ``pinned_sources``: group name → the only source address accepted for it.
    ``own_address``: tyrewatch's current address (TFE_* frames from it are its own);
    assign a new one after an address claim.

    A frame's DLC and its data must agree on the group's length: the shorter of the two is
    what the frame holds (a DLC longer than the data has no bytes behind it, data longer
    than the DLC is not part of the frame). Longer frames are cut to the group's length.
    """

    def __init__(self, pinned_sources: Mapping[str, int] | None = None, own_address: int | None = 0xA0,
                 *, db: J1939Database | None = None, groups: Iterable[str] = INPUT_GROUPS,
                 source_timeout: float | None = 1.0) -> None:
        self.db = db or database()
        self.own_address = own_address
        self.source_timeout = source_timeout
        self.counters: Counter[str] = Counter()
        self.seen_sources: dict[int, set[int]] = {}
        self.active_sources: dict[int, int] = {}
        pinned = dict(pinned_sources or {})
        names = tuple(groups)
        for name in pinned:
            if name not in names:
                raise ValueError(f"pinned_sources: {name!r} is not an input group ({', '.join(names)})")
        self._plans: dict[int, _Route] = {}
        for name in names:
            g = self.db.group(name)
            self._plans[g.pgn] = _Route(name, g.pgn, g.length, pinned.get(name), _compile(g))
        # Identifier → its group, for identifiers once accepted: the per-frame path is one
        # lookup and the checks that the frame is still what was accepted then.
        self._by_id: dict[int, _Route] = {}
        self._own = {self.db.group(n).pgn for n in (*OUTPUT_GROUPS, STATUS_GROUP)}

    @classmethod
    def for_bus(cls, bus: Any, **kwargs: Any) -> InputDecoder:
        """A decoder for a ``tyrewatch.config.BusConfig``: its ``sensor_node_address``
        (if set) pins the TRLR_* groups, ``preferred_address`` is our own address."""
        sa = bus.sensor_node_address
        pinned = {name: sa for name in SENSOR_NODE_GROUPS} if sa is not None else None
        return cls(pinned, bus.preferred_address, **kwargs)

    def reset(self) -> None:
        """Forget the sources in use and every counter."""
        self.counters.clear()
        for route in self._plans.values():
            route.active, route.last, route.accepted = route.pinned, -math.inf, 0
            route.ids.clear()
        self._by_id.clear()
        self.seen_sources.clear()
        self.active_sources.clear()

    def decode(self, msg: can.Message) -> Decoded | None:
        """The decoded input group in ``msg``, or None (and one counter incremented)."""
        try:
            can_id = msg.arbitration_id
            route = self._by_id.get(can_id)
            # An identifier accepted before (its source still the one in use: a change of
            # source drops the old one's), of the group's length, in a data frame with a
            # usable time: everything else takes the full path.
            if route is None or msg.is_error_frame or msg.is_remote_frame or not msg.is_extended_id:
                return self._decode_new(msg)
            data = msg.data
            length = route.length
            if len(data) != length or msg.dlc != length:
                return self._decode_new(msg)
            timestamp = msg.timestamp
            if not _isfinite(timestamp):
                return self._decode_new(msg)
            d = route.decode(data, timestamp, can_id)  # first: if it raises, nothing was counted
            route.last = timestamp
            route.accepted += 1
            return d
        except Exception:  # not a usable can.Message at all: still never raise
            self.counters["malformed"] += 1
            return None

    def _decode_new(self, msg: can.Message) -> Decoded | None:
        """Every check, in the order of ``REJECTIONS``; remembers an accepted identifier."""
        if msg.is_error_frame or msg.is_remote_frame or not msg.is_extended_id:
            self._reject_frame(msg)
            return None
        can_id = msg.arbitration_id
        if not 0 <= can_id <= 0x1FFFFFFF:
            self.counters["standard_id"] += 1  # not a 29-bit identifier either
            return None
        pgn = (can_id >> 8) & (0x3FF00 if (can_id >> 16) & 0xFF < 240 else 0x3FFFF)
        route = self._plans.get(pgn)
        source = can_id & 0xFF
        if route is None:
            self._reject_pgn(pgn, source)
            return None
        seen = self.seen_sources.get(pgn)
        if seen is None:
            self.seen_sources[pgn] = {source}
        elif source not in seen:
            seen.add(source)
        data = msg.data
        size = min(len(data), msg.dlc)
        if size < route.length:
            self.counters["short_dlc"] += 1
            return None
        timestamp = msg.timestamp
        if not _isfinite(timestamp):
            self.counters["bad_timestamp"] += 1
            return None
        if route.pinned is not None:
            if source != route.pinned:
                self.counters["wrong_source"] += 1
                return None
        elif route.active not in (None, source) and not self._may_take_over(route, timestamp):
            self.counters["conflicting_source"] += 1
            return None
        d = route.decode(data if len(data) == route.length else data[:route.length], timestamp, can_id)
        if route.active != source:  # the group's first source, or one taking over a silent one
            self._use_source(route, source)
        self._by_id[can_id] = route
        route.ids.add(can_id)
        route.last = timestamp
        route.accepted += 1
        return d

    @property
    def decoded(self) -> Counter[str]:
        """Accepted frames per group name (a new Counter each time)."""
        return Counter({r.name: r.accepted for r in self._plans.values() if r.accepted})

    def _reject_frame(self, msg: can.Message) -> None:
        key = "error_frame" if msg.is_error_frame else "remote" if msg.is_remote_frame else "standard_id"
        self.counters[key] += 1

    def _reject_pgn(self, pgn: int, source: int) -> None:
        if pgn in self._own:
            key = "own_output" if source == self.own_address else "own_pgn_foreign_source"
        elif pgn in self.db.by_pgn:
            key = "not_input"
        else:
            key = "unknown_pgn"
        self.counters[key] += 1

    def _may_take_over(self, route: _Route, timestamp: float) -> bool:
        """Whether another source may replace the one in use for ``route`` (silent for
        ``source_timeout``)."""
        timeout = self.source_timeout
        return timeout is not None and timestamp - route.last > timeout

    def _use_source(self, route: _Route, source: int) -> None:
        route.active = self.active_sources[route.pgn] = source
        # The old source's identifiers must take the full path again (conflicting_source).
        for can_id in route.ids:
            del self._by_id[can_id]
        route.ids.clear()


_isfinite = math.isfinite


# ------------------------------------------------------------------------- encoding


class OutputEncoder:
    """Builds tyrewatch's TFE_* frames (INTERFACE.md section 2).

    ``source_address`` is the claimed address (assign a new one after an address claim);
    ``priority`` 6 per the contract.
    """

    def __init__(self, source_address: int = 0xA0, priority: int = PRIORITY_DEFAULT,
                 *, db: J1939Database | None = None) -> None:
        if not 0 <= source_address <= 0xFD:
            raise ValueError(f"source address {source_address:#x}: must be 0..253")
        self.db = db or database()
        self.source_address = source_address
        self.priority = priority
        self._groups = [self.db.group(n) for n in OUTPUT_GROUPS]
        self._status = self.db.group(STATUS_GROUP)
        # Bits no signal covers are sent as 1 (cantools' padding, J1939's "not defined").
        # Frames are packed here rather than by cantools' encode: 20× cheaper, every cycle.
        self._padding = {}
        for g in (*self._groups, self._status):
            used = 0
            for sig in g.signals:
                used |= ((1 << sig.length) - 1) << sig.start
            self._padding[g.name] = ((1 << 8 * g.length) - 1) & ~used

    @staticmethod
    def raw_value(signal: SignalDef, value: float | None) -> int:
        """The raw field for physical ``value``: not available when None, NaN, infinite
        or outside the field's valid range after rounding (half to even, as cantools)."""
        if value is None:
            return signal.not_available
        try:
            x = (float(value) - signal.offset) / signal.scale
        except (TypeError, ValueError):
            return signal.not_available
        if not math.isfinite(x):
            return signal.not_available
        raw = round(x)
        if not 0 <= raw <= signal.raw_max:
            return signal.not_available
        return raw

    def _message(self, group: GroupDef, raws: dict[str, int], timestamp: float | None) -> can.Message:
        w = self._padding[group.name]
        for sig in group.signals:
            w |= raws[sig.name] << sig.start
        return self._frame(group, w, timestamp)

    def _frame(self, group: GroupDef, w: int, timestamp: float | None) -> can.Message:
        return can.Message(
            timestamp=0.0 if timestamp is None else float(timestamp),
            arbitration_id=make_id(group.pgn, self.source_address, self.priority),
            is_extended_id=True, dlc=group.length, data=w.to_bytes(group.length, "little"), is_rx=False)

    def encode(self, values: Mapping[str, float | None], timestamp: float | None = None) -> list[can.Message]:
        """TFE_LAT, TFE_LON, TFE_FZ1, TFE_FZ2, TFE_FZ3 for the estimates in ``values``
        (``OUTPUT_NAMES``; a name that is absent is not available; other keys, such as
        ``state``, are ignored)."""
        out = []
        raw_value, get = self.raw_value, values.get
        for group in self._groups:
            w = self._padding[group.name]
            for s in group.signals:
                raw = s.not_available if s.name == "Reserved" else raw_value(s, get(s.name))
                w |= raw << s.start
            out.append(self._frame(group, w, timestamp))
        return out

    def encode_status(self, state: int, rollover: int, stale_bits: int, missed: int, seq: int,
                      timestamp: float | None = None) -> can.Message:
        """TFE_STATUS. ``state`` 0..4 (``STATES``), ``rollover`` 0..2, ``stale_bits`` the
        10-bit stale-input field (``STALE_BIT``) — each raises ValueError outside its
        range; ``missed`` saturates at 250, ``seq`` is taken modulo 16."""
        if not 0 <= state < len(STATES):
            raise ValueError(f"state {state}: must be 0..{len(STATES) - 1}")
        if not 0 <= rollover < len(ROLLOVER_WARNINGS):
            raise ValueError(f"rollover warning {rollover}: must be 0..{len(ROLLOVER_WARNINGS) - 1}")
        if not 0 <= stale_bits < 1 << len(STALE_BIT):
            raise ValueError(f"stale bits {stale_bits:#x}: only bits 0..{len(STALE_BIT) - 1} exist")
        raws = {"state": int(state), "rollover_warning": int(rollover), "stale_inputs": int(stale_bits),
                "missed_deadlines": min(max(int(missed), 0), MISSED_DEADLINES_MAX),
                "sequence_counter": int(seq) % 16}
        return self._message(self._status, raws, timestamp)
