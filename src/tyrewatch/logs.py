"""Recorded CAN traffic from a file, in file order, whatever happened to the file.

``open_log(path)`` picks the reader by the file's suffix — candump ``-L`` ``.log``,
Vector ``.asc`` and ``.blf``, a tyrewatch ``.mcap``, each also gzipped (``.gz``) — and
returns a :class:`LogSource`: iterate it for ``can.Message`` in file order; its
``stats`` say how many frames were read and what was skipped. A file that cannot be a
log at all (missing, empty, unknown suffix, not the format its suffix says) raises
:class:`LogError` from ``open_log``; damage inside a log never raises from iteration.

python-can parses the frames (``CanutilsLogReader``, ``ASCReader``, ``BLFReader``);
what its readers do not do is survive damage: they are generators that die on the first
bad line or record, and some damage they read silently wrong (an odd number of hex
digits in candump data, an ASC frame with fewer data bytes than its DLC, a cut last
line). So every text line is checked before the reader sees it, and BLF log containers
are unpacked here and handed to python-can uncompressed, so that a damaged container
costs only its own frames. A gzip stream is read as far as it decompresses; deflate
notices damage only at the end of the stream (its CRC), so lines decompressed from a
damaged stream that still look like frames are read as frames.

Bounded whatever the damage: a line longer than ``MAX_LINE`` is skipped without being
held, gzip output comes in pieces, a BLF object or container claiming more than
``MAX_OBJECT`` bytes is damage (and one of size 0, on which python-can's reader would
loop for ever), MCAP records are bounded in tyrewatch.mcaplog. A file that is plainly
another kind (a PNG, a BLF named .log, a candump log named .asc) is refused at
``open_log`` with what it is. Frames no bus can carry (identifier, DLC or timestamp out
of range) and short runs of frames whose timestamps jump away and back (``JUMP_S``,
``RUN_FRAMES``: a flipped digit would make a replay step through years) are skipped
and counted in ``stats.rejected``.

Timestamps come out as the float nearest to the recorded microsecond, whatever the
format, so the same frames give the estimator bit-identical inputs.

Time: candump carries UTC seconds to the microsecond, BLF milliseconds in its header
plus nanosecond offsets; both give the recorded instants exactly. An ASC file's start
is a *local* wall-clock date with milliseconds and no time zone, read (as python-can
does) in this machine's zone: a recording whose first frame is not on a whole
millisecond comes back shifted by under 1 ms, and another zone shifts it by whole hours.
"""

from __future__ import annotations

import io
import re
import struct
import zlib
from collections.abc import Callable, Generator, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import can
from can.io import blf
from can.io.asc import ASC_MESSAGE_REGEX

FORMATS = {".log": "candump", ".asc": "asc", ".blf": "blf", ".mcap": "mcap"}
MAX_LISTED = 5  # damaged places named one by one in the problems; the rest are counted
CHUNK = 1 << 16
# Memory bounds against damage that would make a reader buffer the whole file (or more):
# no text log line comes near 4 KiB (a CAN FD candump line is under 160 bytes), and a
# BLF log container holds 128 KiB (python-can) or less (Vector) uncompressed.
MAX_LINE = 1 << 12
MAX_OBJECT = 1 << 24
INFLATE_OUT = 1 << 18  # bytes of decompressed output per step: a gzip bomb stays bounded
# Frames whose timestamp is damaged: outside [0, MAX_TIME) s (2^33 s is the year 2242), or a
# short run of frames (fewer than RUN_FRAMES) that jumps more than JUMP_S away from the
# frames on both sides of it. A flipped digit of a candump timestamp or bit of a BLF offset
# would otherwise make the replay step its 10 ms grid through years.
MAX_TIME = float(1 << 33)
JUMP_S = 60.0
RUN_FRAMES = 16
MCAP_MAGIC = b"\x89MCAP0\r\n"
GZIP_MAGIC = b"\x1f\x8b"


class LogError(Exception):
    """The file cannot be read as a CAN log at all; the message names the file."""


@dataclass
class LogStats:
    """What reading a log found. ``damaged`` counts lines (text formats) or log
    containers (BLF) that could not be read (MCAP damage is in ``skipped_bytes`` and
    ``problems`` alone); ``skipped_bytes`` their bytes of log data, plus the rest of a
    gzip file after damage in its compressed stream."""

    frames: int = 0
    damaged: int = 0
    skipped_bytes: int = 0
    truncated: bool = False
    problems: list[str] = field(default_factory=list)
    #: frames the format's parser read that cannot be real (identifier, DLC or timestamp
    #: out of range, a timestamp jump out and back): skipped, not in ``frames``
    rejected: int = 0

    def clean(self) -> bool:
        return not (self.damaged or self.skipped_bytes or self.truncated or self.problems
                    or self.rejected)

    def describe(self, unit: str = "line") -> str:
        """One line: what was skipped, or that nothing was."""
        if self.clean():
            return "nothing skipped"
        parts = []
        if self.damaged:
            parts.append(f"{self.damaged} damaged {unit}{'s' if self.damaged != 1 else ''}")
        if self.skipped_bytes:
            parts.append(f"{self.skipped_bytes} bytes skipped")
        if self.rejected:
            parts.append(f"{self.rejected} implausible frame{'s' if self.rejected != 1 else ''} skipped")
        if self.truncated:
            parts.append("the file is cut short")
        return "; ".join(parts) if parts else f"{len(self.problems)} problems"


class _Damage:
    """Counts damage into ``stats`` and names the first few places."""

    def __init__(self, stats: LogStats, unit: str) -> None:
        self.stats = stats
        self.unit = unit
        self.listed = 0

    def add(self, where: str, reason: str, nbytes: int) -> None:
        self.stats.damaged += 1
        self.stats.skipped_bytes += nbytes
        if self.listed < MAX_LISTED:
            self.stats.problems.append(f"{where}: {reason}")
            self.listed += 1

    def finish(self) -> None:
        more = self.stats.damaged - self.listed
        if more > 0:
            self.stats.problems.append(f"{more} more damaged {self.unit}{'s' if more != 1 else ''}")


class _Inflate(io.RawIOBase):
    """The content of a gzip file as far as it can be decompressed: a cut or damaged
    stream ends the content (noted in ``stats``) instead of raising, and data that was
    decompressed before the damage is kept — ``gzip.open`` would drop the last block.
    Output comes in pieces of at most ``INFLATE_OUT`` bytes, however well the input
    compresses (a file of zeros deflates 1000:1)."""

    def __init__(self, raw: IO[bytes], size: int, stats: LogStats) -> None:
        self._raw = raw
        self._size = size
        self._stats = stats
        self._z = zlib.decompressobj(wbits=31)
        self._buf = b""
        self._off = 0
        self._done = False
        self._pending = b""  # compressed input not consumed yet (the output was bounded)
        self._full = False  # the last step stopped at its output bound: more may be inside

    def readable(self) -> bool:
        return True

    def readinto(self, b: bytearray | memoryview) -> int:  # type: ignore[override]
        while self._off >= len(self._buf):
            if self._done:
                return 0
            self._buf, self._off = self._more(), 0
        n = min(len(b), len(self._buf) - self._off)
        b[:n] = self._buf[self._off:self._off + n]
        self._off += n
        return n

    def _more(self) -> bytes:
        while True:
            if self._pending or self._full:
                chunk, self._pending = self._pending, b""
            else:
                chunk = self._raw.read(CHUNK)
                if not chunk:
                    self._done = True
                    if not self._z.eof:
                        self._stats.truncated = True
                        self._stats.problems.append("the gzip stream is cut short")
                    return b""
            at = self._raw.tell() - len(chunk)
            try:
                if self._z.eof:  # a file may hold several gzip members, one after the other
                    self._z = zlib.decompressobj(wbits=31)
                out = self._z.decompress(chunk, INFLATE_OUT)
            except zlib.error as exc:
                self._done = True
                lost = max(self._size - at, 0)
                self._stats.skipped_bytes += lost
                self._stats.problems.append(f"gzip data damaged near byte {at} ({exc}): "
                                            f"the last {lost} bytes of the file skipped")
                return b""
            self._pending = self._z.unused_data if self._z.eof else self._z.unconsumed_tail
            self._full = len(out) >= INFLATE_OUT
            if out:
                return out


class LogSource(Iterable[can.Message]):
    """The frames of one log file, in file order. Each iteration reads the file anew
    and starts ``stats`` afresh; ``position`` / ``size`` are bytes of the file itself
    (compressed, for a .gz), for progress bars."""

    def __init__(self, path: Path, fmt: str, compressed: bool, size: int) -> None:
        self.path = path
        self.format = fmt
        self.compressed = compressed
        self.size = size
        self.stats = LogStats()
        self._raw: IO[bytes] | None = None

    @property
    def unit(self) -> str:
        """What ``stats.damaged`` counts."""
        return "log container" if self.format == "blf" else "line"

    @property
    def position(self) -> int:
        raw = self._raw
        if raw is None or raw.closed:
            return self.size
        return raw.tell()

    def __iter__(self) -> Iterator[can.Message]:
        self.stats = stats = LogStats()
        damage = _Damage(stats, self.unit)
        with self.path.open("rb") as raw:
            self._raw = raw
            content: IO[bytes] = raw
            if self.compressed:
                content = io.BufferedReader(_Inflate(raw, self.size, stats), CHUNK)
            if self.format == "mcap":
                frames = _mcap_frames(content, stats)
            elif self.format == "blf":
                frames = _blf_frames(content, stats, damage)
            else:
                frames = _text_frames(content, self.format, stats, damage)
            try:
                yield from _plausible(frames, stats)
            finally:
                frames.close()
                damage.finish()
                self._raw = None


def _implausible(msg: can.Message) -> str | None:
    """Why ``msg`` cannot be a frame of a real bus, or None. python-can's parsers take
    an identifier or DLC of any size from a damaged line or object."""
    ts = msg.timestamp
    if not (isinstance(ts, float | int) and 0.0 <= ts < MAX_TIME):
        return f"timestamp {ts!r} out of range"
    if msg.is_error_frame:
        return None
    limit = 0x1FFFFFFF if msg.is_extended_id else 0x7FF
    if not 0 <= msg.arbitration_id <= limit:
        return f"identifier 0x{msg.arbitration_id:X} out of range"
    n = len(msg.data)
    if msg.is_fd:
        if n > 64 or msg.dlc > 64:
            return f"{max(n, msg.dlc)} data bytes in a CAN FD frame"
    elif msg.dlc > 8 or n > 8:
        return f"DLC {max(n, msg.dlc)} in a classic CAN frame"
    return None


def _plausible(frames: Iterator[can.Message], stats: LogStats) -> Iterator[can.Message]:
    """``frames`` without the ones that cannot be real, timestamps on the microsecond.

    A run is a sequence of frames each within ``JUMP_S`` of the one before. A run of
    fewer than ``RUN_FRAMES`` frames with a jump on both sides (the start and the end of
    the file count as jumps) is damage: a flipped digit of one timestamp makes such a
    run of one frame, and replay would step its 10 ms grid through the gap. So frames
    are held back until their run has ``RUN_FRAMES`` frames; a file with no run that long
    is passed on whole, as there is nothing to judge it by.
    """
    rejected: dict[str, int] = {}

    def reject(reason: str, n: int = 1) -> None:
        stats.rejected += n
        stats.frames -= n
        rejected[reason] = rejected.get(reason, 0) + n

    last: float | None = None  # timestamp of the last frame passed on
    held: list[can.Message] = []  # the current run, while it is shorter than RUN_FRAMES
    early: list[can.Message] = []  # short runs before the first long one (bounded)
    jumped = f"a run of fewer than {RUN_FRAMES} frames more than {JUMP_S:g} s away from the frames " \
             "before and after it (damaged timestamps)"
    try:
        for msg in frames:
            reason = _implausible(msg)
            if reason is not None:
                reject(reason)
                continue
            # The microsecond as candump writes it: ns / 1e9 (MCAP) or a BLF offset plus
            # its start differ from it in the last bits, and the estimator integrates
            # timestamps, so the same frames must carry the same floats. int / int is
            # correctly rounded, as is Python's parsing of "%.6f".
            ts = msg.timestamp = round(msg.timestamp * 1e6) / 1_000_000
            if not held:
                if last is not None and abs(ts - last) <= JUMP_S:
                    last = ts
                    yield msg
                else:
                    held.append(msg)
                continue
            if abs(ts - held[-1].timestamp) > JUMP_S:  # the held run ends short
                if last is None and len(early) + len(held) <= RUN_FRAMES * RUN_FRAMES:
                    early += held
                else:
                    reject(jumped, len(held))
                held = [msg]
                continue
            held.append(msg)
            if len(held) >= RUN_FRAMES:
                if early:
                    reject(jumped, len(early))
                    early = []
                yield from held
                last, held = held[-1].timestamp, []
        if last is None:
            yield from early + held  # no long run anywhere
        elif held:
            reject(jumped, len(held))
    finally:
        for reason, n in rejected.items():
            stats.problems.append(f"{n} frame{'s' if n != 1 else ''} skipped: {reason}")


def open_log(path: Path) -> LogSource:
    """The log at ``path``; raises :class:`LogError` naming the problem when it cannot
    be a log (missing, a folder, empty, unknown suffix, wrong content)."""
    path = Path(path)
    try:
        if path.is_dir():
            raise LogError(f"{path}: is a folder, not a log file")
        size = path.stat().st_size
        with path.open("rb") as raw:
            head = raw.read(CHUNK)
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except OSError as exc:
        raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from None
    suffixes = [s.lower() for s in path.suffixes[-2:]]
    compressed = suffixes[-1:] == [".gz"]
    inner = suffixes[-2:-1] if compressed else suffixes[-1:]
    fmt = FORMATS.get(inner[0]) if inner else None
    if fmt is None:
        shown = "".join(suffixes if compressed else suffixes[-1:]) or "no suffix"
        raise LogError(f"{path}: unknown log format ({shown}): expected .log (candump -L), .asc, .blf "
                       "or .mcap, each optionally gzipped (.gz)")
    if not head:
        raise LogError(f"{path}: empty file")
    if compressed:
        if not head.startswith(GZIP_MAGIC):
            raise LogError(f"{path}: not gzip data{_is_other(head)}")
        head = _inflate_head(head)
        if not head:
            raise LogError(f"{path}: no data inside the gzip file")
    _check_head(path, fmt, head)
    return LogSource(path, fmt, compressed, size)


# Files a log is often confused with, by their first bytes: (magic, what it is, its suffix).
_MAGICS = ((MCAP_MAGIC, "an MCAP file", ".mcap"), (b"LOGG", "a BLF file", ".blf"),
           (GZIP_MAGIC, "gzip data", ".gz"), (b"\x89PNG\r\n\x1a\n", "a PNG image", None),
           (b"%PDF", "a PDF document", None), (b"PK\x03\x04", "a ZIP archive", None),
           (b"\x7fELF", "an ELF executable", None), (b"\x28\xb5\x2f\xfd", "zstd data", None))
_CANDUMP_LINE = re.compile(rb"^\s*\(\d+\.\d+\)\s+\S+\s+[0-9A-Fa-f]+#", re.MULTILINE)
_ASC_LINE = re.compile(rb"^\s*(date\s|base\s+(hex|dec)|begin\s+triggerblock|\d+\.\d+\s+(\d+|CANFD)\s)",
                       re.IGNORECASE | re.MULTILINE)


def _is_other(head: bytes, expected: str | None = None) -> str:
    """": it is X" when ``head`` is plainly some other kind of file than ``expected``."""
    for magic, what, suffix in _MAGICS:
        if head.startswith(magic) and (suffix is None or suffix != expected):
            return f": it is {what}" + (f" (a {suffix} file)" if suffix else "")
    return ""


def _inflate_head(head: bytes) -> bytes:
    try:
        return zlib.decompressobj(wbits=31).decompress(head, CHUNK)
    except zlib.error:
        return b""


def _check_head(path: Path, fmt: str, head: bytes) -> None:
    """The first bytes look like ``fmt``: catches a file given the wrong suffix."""
    if fmt == "blf":
        if head[:4] != b"LOGG":
            raise LogError(f"{path}: not a BLF file (no LOGG signature){_is_other(head, '.blf')}")
        if len(head) < blf.FILE_HEADER_STRUCT.size:
            raise LogError(f"{path}: too short for a BLF file header ({len(head)} bytes)")
    elif fmt == "mcap" and not head.startswith(MCAP_MAGIC):
        raise LogError(f"{path}: not an MCAP file{_is_other(head, '.mcap')}")
    other = _is_other(head)
    if fmt in ("candump", "asc") and other:
        raise LogError(f"{path}: not a{'n ASC' if fmt == 'asc' else ' candump -L'} log{other}")
    # A text log of the other kind: refused only when not one line of its own kind is there,
    # so that a damaged log is still read as far as it goes.
    if fmt == "candump" and not _CANDUMP_LINE.search(head) and _ASC_LINE.search(head):
        raise LogError(f"{path}: not a candump -L log: it is a Vector ASC log (a .asc file)")
    if fmt == "asc" and not _ASC_LINE.search(head) and _CANDUMP_LINE.search(head):
        raise LogError(f"{path}: not an ASC log: it is a candump -L log (a .log file)")
    if fmt == "asc":
        text = head.decode("latin-1")
        m = re.search(r"^\s*base\s+\w+\s+timestamps\s+relative", text, re.IGNORECASE | re.MULTILINE)
        if m is not None:
            # Deltas to the previous event, which python-can neither applies nor keeps.
            raise LogError(f"{path}: ASC with relative timestamps (time since the previous event) "
                           "is not supported; export it with absolute timestamps")


# ------------------------------------------------------------------------------ text


class _Lines:
    """The lines of a text log, as python-can's readers iterate a text file: each line
    is first passed through ``check``, which may drop it (as damage) or rewrite it."""

    def __init__(self, content: IO[bytes], check: Callable[[int, str, int, bool], Iterable[str]],
                 damage: _Damage) -> None:
        self._content = content
        self._check = check
        self._damage = damage
        self.lineno = 0

    def __iter__(self) -> Iterator[str]:
        read = self._content.readline
        while raw := read(MAX_LINE):
            self.lineno += 1
            complete = raw.endswith(b"\n")
            if not complete and len(raw) == MAX_LINE:
                # No log line is this long: skip to its end without holding it.
                n = len(raw)
                while (raw := read(CHUNK)) and not raw.endswith(b"\n"):
                    n += len(raw)
                self._damage.add(f"line {self.lineno}", f"longer than {MAX_LINE} bytes", n + len(raw))
                if not raw:
                    self._damage.stats.truncated = True
                continue
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError:
                # ASC from a Windows tool is in its ANSI code page (German month names);
                # latin-1 keeps every byte, and the checks reject what is not a log line.
                line = raw.decode("latin-1")
                if _CONTROL.search(line):
                    self._damage.add(f"line {self.lineno}", "binary data", len(raw))
                    continue
            yield from self._check(self.lineno, line, len(raw), complete)

    def drain(self) -> int:
        """Bytes of the lines not read yet."""
        n = 0
        while chunk := self._content.read(CHUNK):
            n += len(chunk)
        return n

    def close(self) -> None:
        """python-can closes its file when done; the content belongs to the source."""


_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")

# One candump -L line (can-utils lib.c sprint_canframe): (seconds.micros) interface
# frame [R|T]. python-can splits on whitespace but recognises the direction only after
# one space, and takes an odd last hex digit as a whole byte.
_CANDUMP = re.compile(
    r"\(\d+\.\d+\)[ \t]+\S+[ \t]+(?:[0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})#"
    r"(?:[Rr][0-8]?|#[0-9A-Fa-f](?:[0-9A-Fa-f]{2}){0,64}|(?:[0-9A-Fa-f]{2}){0,8})"
    r"(?: [RrTt])?")


class _CandumpCheck:
    def __init__(self, damage: _Damage, stats: LogStats) -> None:
        self.damage = damage
        self.stats = stats

    def __call__(self, lineno: int, line: str, nbytes: int, complete: bool) -> Iterable[str]:
        text = line.strip()
        if not complete:
            self.stats.truncated = True
            if text:
                self.damage.add(f"line {lineno}", "cut short (the file ends inside it)", nbytes)
            return ()
        if not text:
            return ()
        if _CANDUMP.fullmatch(text) is None:
            self.damage.add(f"line {lineno}", "not a candump -L frame", nbytes)
            return ()
        return (text,)


_ASC_DATE = re.compile(r"(date|begin\s+triggerblock)\s+\w+\s+(.+)", re.IGNORECASE)
_ASC_HEADER = re.compile(r"(date\s|base\s|//|(no\s+)?internal\s+events\s+logged)", re.IGNORECASE)
_ASC_EVENTS = re.compile(r"(no)?\s*internal\s+events\s+logged", re.IGNORECASE)
_ASC_OTHER = re.compile(r"(end\s+triggerblock|begin\s+triggerblock|//)", re.IGNORECASE)
_ASC_TIME = re.compile(r"\d+\.\d+\s")
_ASC_BASE = re.compile(r"base\s+(hex|dec)\b", re.IGNORECASE)
# Vector writes the milliseconds of a date as an integer after the dot (".512");
# python-can's writer does not pad it (".5" for 5 ms) and its reader takes it as a
# decimal fraction (500 ms): read one to three digits as milliseconds.
_ASC_MILLIS = re.compile(r"(\d:\d\d:\d\d)\.(\d{1,3})(?=\s)")


class _AscCheck:
    """Checks ASC lines for python-can's ASCReader (whose parsing rules it mirrors)."""

    def __init__(self, damage: _Damage, stats: LogStats) -> None:
        self.damage = damage
        self.stats = stats
        self.base = 16
        self.in_header = True
        self.began = False
        self.ended = False
        self.dated = False

    def __call__(self, lineno: int, line: str, nbytes: int, complete: bool) -> Iterable[str]:
        text = line.strip()
        where = f"line {lineno}"
        if _CONTROL.search(text) or "\ufffd" in text:
            self.damage.add(where, "binary data", nbytes)
            return ()
        if not complete:
            self.stats.truncated = True
            whole = (text.lower().startswith("end triggerblock")
                     or (ASC_MESSAGE_REGEX.match(text) and self._frame_problem(text) is None))
            if not whole:
                if text:
                    self.damage.add(where, "cut short (the file ends inside it)", nbytes)
                return ()
        out: list[str] = []
        if self.in_header and not _ASC_HEADER.match(text):
            # python-can's header parser swallows the first line that is no header
            # line unless it is the "internal events logged" line: give it one.
            out.append("no internal events logged\n")
            self.in_header = False
        if _ASC_EVENTS.match(text):
            self.in_header = False
        date = _ASC_DATE.match(text)
        if date is not None:
            text = _ASC_MILLIS.sub(lambda m: f"{m[1]}.{int(m[2]):03d}", text)
            try:
                can.ASCReader._datetime_to_timestamp(_ASC_DATE.match(text)[2])  # type: ignore[index]
            except ValueError:
                self.damage.add(where, f"unreadable date {date[2]!r}", nbytes)
                return out
            if date[1].lower() != "date":
                self.began = self.dated = True
            elif self.in_header:  # python-can reads the date only in the header
                self.dated = True
        elif (base := _ASC_BASE.match(text)) is not None:
            self.base = 10 if base[1].lower() == "dec" else 16
            text = text.lower()  # python-can accepts only "hex"/"dec"
        elif text.lower().startswith("end triggerblock"):
            self.ended = True
        elif ASC_MESSAGE_REGEX.match(text):
            reason = self._frame_problem(text)
            if reason is not None:
                self.damage.add(where, reason, nbytes)
                return out
        elif text and not (_ASC_TIME.match(text) or _ASC_HEADER.match(text) or _ASC_OTHER.match(text)):
            self.damage.add(where, "not an ASC line", nbytes)
            return out
        out.append(text + "\n")
        return out

    def finish(self) -> None:
        if self.began and not self.ended:
            self.stats.truncated = True
            self.stats.problems.append("no End TriggerBlock: the file is cut short")
        if not self.dated:
            self.stats.problems.append("no readable date: times count from the start of the measurement")

    def _byte(self, token: str) -> bool:
        if self.base == 16:
            return len(token) == 2 and self._number(token)
        return self._number(token) and int(token) <= 255

    def _number(self, token: str) -> bool:
        """Digits of the file's base only: int() would also take a sign or underscores."""
        digits = "0123456789abcdefABCDEF" if self.base == 16 else "0123456789"
        return bool(token) and all(c in digits for c in token)

    def _frame_problem(self, text: str) -> str | None:
        """Why python-can would fail on (or misread) this frame line, or None."""
        parts = text.split(None, 2)
        if len(parts) < 3:
            return "incomplete frame"
        channel, rest = parts[1], parts[2]
        if channel == "CANFD":
            return self._fd_problem(rest)
        if rest.lower().startswith("errorframe"):
            return None
        tokens = rest.split()
        if len(tokens) < 3:
            return "incomplete frame"
        ident, kind = tokens[0], tokens[2].lower()
        if not self._number(ident[:-1] if ident[-1:].lower() == "x" else ident):
            return f"bad identifier {ident!r}"
        if kind.startswith("r"):
            return None
        if kind != "d" or len(tokens) < 4 or not self._number(tokens[3]):
            return "incomplete frame"
        dlc = int(tokens[3], self.base)
        if dlc > 8:
            return f"DLC {dlc} in a classic CAN frame"
        data = tokens[4:4 + dlc]
        if len(data) < dlc or not all(self._byte(t) for t in data):
            return f"fewer than its {dlc} data bytes"
        return None

    def _fd_problem(self, rest: str) -> str | None:
        """As python-can's CANFD parsing: channel, direction, identifier, an optional
        symbolic name, BRS, ESI, DLC, data length, data."""
        t = rest.split()
        if len(t) >= 3 and t[2].lower().startswith("errorframe"):
            return None
        if len(t) < 4 or not self._number(t[2][:-1] if t[2][-1:].lower() == "x" else t[2]):
            return "incomplete CAN FD frame"
        f = t[3:] if t[3].isdigit() else t[4:]
        if len(f) < 5 or not self._number(f[2]) or not f[3].isdigit():
            return "incomplete CAN FD frame"
        n = int(f[3])
        data = f[4:4 + n]
        if n > 64 or len(data) < n or not all(self._byte(x) for x in data):
            return f"fewer than its {n} data bytes"
        return None


def _text_frames(content: IO[bytes], fmt: str, stats: LogStats, damage: _Damage
                 ) -> Generator[can.Message, None, None]:
    asc = fmt == "asc"
    check: _CandumpCheck | _AscCheck = _AscCheck(damage, stats) if asc else _CandumpCheck(damage, stats)
    lines = _Lines(content, check, damage)
    reader = (can.ASCReader(lines, relative_timestamp=False) if asc  # type: ignore[arg-type]
              else can.CanutilsLogReader(lines))  # type: ignore[arg-type]
    try:
        for msg in reader:
            stats.frames += 1
            yield msg
    except Exception as exc:  # a line the checks let through; never raise from iteration
        rest = lines.drain()
        stats.skipped_bytes += rest
        stats.problems.append(f"line {lines.lineno}: python-can could not read it "
                              f"({type(exc).__name__}: {exc}); the remaining {rest} bytes skipped")
    if isinstance(check, _AscCheck):
        check.finish()


# ------------------------------------------------------------------------------- BLF

_BASE = blf.OBJ_HEADER_BASE_STRUCT  # signature, header size, header version, object size, type
_CONTAINER = blf.LOG_CONTAINER_STRUCT  # compression method, uncompressed size


@dataclass
class _Container:
    offset: int  # where it starts in the file (the decompressed file, for a .gz)
    data: bytes  # its objects, uncompressed
    broken: bool  # the object stream does not go on from the previous container


class _Body:
    """The bytes after a BLF file header, with bytes pushed back for resynchronising."""

    def __init__(self, content: IO[bytes], offset: int) -> None:
        self.content = content
        self.offset = offset  # of the next byte read
        self.pending = b""

    def read(self, n: int) -> bytes:
        got = self.pending[:n]
        self.pending = self.pending[n:]
        if len(got) < n:
            got += self.content.read(n - len(got))
        self.offset += len(got)
        return got

    def push_back(self, data: bytes) -> None:
        self.pending = data + self.pending
        self.offset -= len(data)


def _containers(body: _Body, stats: LogStats, damage: _Damage) -> Iterator[_Container]:
    """The log containers of a BLF body, uncompressed, damage skipped: after a bad one
    the search goes on at the next container header ("LOBJ", type 10)."""
    broken = False
    while True:
        start = body.offset
        head = body.read(_BASE.size)
        if not head:
            return
        if len(head) < _BASE.size:
            stats.truncated = True
            stats.problems.append(f"byte {start}: the file ends inside an object header")
            return
        signature, _, _, size, kind = _BASE.unpack(head)
        if signature != b"LOBJ" or not _BASE.size <= size <= MAX_OBJECT:
            # A damaged size is not read through: it could hold the rest of the file.
            problem: str | None = "no object signature" if signature != b"LOBJ" else f"object size {size}"
            body.push_back(head[1:])
        else:
            data = body.read(size - _BASE.size)
            body.read(size % 4)  # padding, as python-can's writer and reader count it
            missing = size - _BASE.size - len(data)
            if missing:
                stats.truncated = True
                stats.problems.append(f"byte {start}: the file ends inside an object "
                                      f"({missing} bytes missing)")
            if kind != blf.LOG_CONTAINER:  # objects outside containers: python-can ignores them too
                if missing:
                    return
                continue
            objects, problem = _unpack_container(data)
            if objects:
                yield _Container(start, objects, broken)
                broken = False
            if missing:
                return
            if problem is None:
                continue
        resume = _resync(body)
        skipped = (body.offset if resume is None else resume) - start
        damage.add(f"byte {start}", f"damaged log container ({problem}), {skipped} bytes skipped", skipped)
        if resume is None:
            return
        broken = True


def _resync(body: _Body) -> int | None:
    """Read on to the next log container header, push it back and return its offset
    (None: there is none)."""
    buf, buf_start = b"", body.offset
    while True:
        at = buf.find(b"LOBJ")
        while 0 <= at <= len(buf) - _BASE.size:
            _, hsize, _, _, kind = _BASE.unpack_from(buf, at)
            if kind == blf.LOG_CONTAINER and hsize == _BASE.size:
                body.push_back(buf[at:])
                return buf_start + at
            at = buf.find(b"LOBJ", at + 1)
        more = body.read(CHUNK)
        if not more:
            return None
        keep = buf[-(_BASE.size - 1):]  # a header may straddle two reads
        buf_start += len(buf) - len(keep)
        buf = keep + more


def _unpack_container(data: bytes) -> tuple[bytes, str | None]:
    if len(data) < _CONTAINER.size:
        return b"", "too short"
    method, _ = _CONTAINER.unpack_from(data)
    payload = data[_CONTAINER.size:]
    if method == blf.NO_COMPRESSION:
        return payload, None
    if method != blf.ZLIB_DEFLATE:
        return b"", f"unknown compression method {method}"
    try:
        # decompressobj, not zlib.decompress: a cut container still gives what precedes the
        # cut. Bounded: deflate expands up to 1032:1, and a damaged container is no guide.
        z = zlib.decompressobj()
        out = z.decompress(payload, MAX_OBJECT)
    except zlib.error as exc:
        return b"", f"zlib: {exc}"
    if z.unconsumed_tail:
        return b"", f"more than {MAX_OBJECT} bytes uncompressed"
    return out, None


class _BlfDamageError(Exception):
    """An object python-can would loop on or buffer without end."""


class _ObjectWalk:
    """Follows the objects of one unbroken stream of containers as python-can's BLFReader
    walks them (it joins what is left of a container to the next), to stop the damage
    it cannot survive: an object of size 0 makes it parse the same place for ever, and
    a huge size makes it join every later container into one buffer."""

    def __init__(self) -> None:
        self.rest = b""  # bytes from the next object's search position, when few
        self.skip = 0  # bytes of an object that goes on past the data fed so far
        self.lost = False  # python-can will stop at the first object: nothing to follow

    def feed(self, data: bytes) -> None:
        if self.lost:
            return
        if self.skip:
            if self.skip >= len(data):
                self.skip -= len(data)
                return
            data, self.skip = data[self.skip:], 0
        buf, pos = self.rest + data, 0
        while True:
            # python-can looks for the signature within 8 bytes (the padding) of the end
            # of the last object, and fails (with an exception, not a loop) if it is not there.
            at = buf.find(b"LOBJ", pos, pos + 8)
            if at < 0 or at + _BASE.size > len(buf):
                if pos + 8 + _BASE.size <= len(buf):
                    self.lost = True
                self.rest = buf[pos:]
                return
            size = _BASE.unpack_from(buf, at)[3]
            if size == 0 or size > MAX_OBJECT:
                raise _BlfDamageError(f"an object of size {size}")
            if at + size > len(buf):
                self.skip, self.rest = at + size - len(buf), b""
                return
            pos = at + size


class _Uncompressed:
    """What python-can's BLFReader reads (it only calls ``read`` and ``close``): the
    file's header, then each container of one unbroken object stream, uncompressed."""

    def __init__(self, header: bytes, containers: Iterator[_Container]) -> None:
        self._buf = header
        self._pos = 0
        self._containers = containers
        self._walk = _ObjectWalk()
        self.current: _Container | None = None

    def read(self, n: int = -1) -> bytes:
        out = []
        while n != 0:
            if self._pos >= len(self._buf):
                c = next(self._containers, None)
                if c is None:
                    break
                self.current = c
                self._walk.feed(c.data)  # before python-can parses it: it may not come back
                self._buf, self._pos = _wrap(c.data), 0
            take = self._buf[self._pos:] if n < 0 else self._buf[self._pos:self._pos + n]
            self._pos += len(take)
            n = n - len(take) if n > 0 else n
            out.append(take)
        return b"".join(out)

    def close(self) -> None:
        """python-can closes its file when done; the content belongs to the source."""


def _wrap(objects: bytes) -> bytes:
    size = _BASE.size + _CONTAINER.size + len(objects)
    return (_BASE.pack(b"LOBJ", _BASE.size, 1, size, blf.LOG_CONTAINER)
            + _CONTAINER.pack(blf.NO_COMPRESSION, len(objects)) + objects + b"\x00" * (size % 4))


def _segment(first: _Container, containers: Iterator[_Container],
             following: list[_Container]) -> Iterator[_Container]:
    """Containers from ``first`` up to the next break (kept in ``following``)."""
    if first.broken:
        # Drop the piece of an object that began in a lost container.
        at = first.data.find(b"LOBJ")
        first = _Container(first.offset, first.data[at:] if at >= 0 else b"", False)
    yield first
    for c in containers:
        if c.broken:
            following.append(c)
            return
        yield c


def _blf_frames(content: IO[bytes], stats: LogStats, damage: _Damage) -> Generator[can.Message, None, None]:
    fixed = content.read(blf.FILE_HEADER_STRUCT.size)
    fields = blf.FILE_HEADER_STRUCT.unpack(fixed)
    size = fields[1]
    if not blf.FILE_HEADER_STRUCT.size <= size <= CHUNK:
        # A damaged header size would swallow the containers after it: take the usual one,
        # and tell python-can (which reads the header size again) the same.
        stats.problems.append(f"header size {size} is damaged: read as {blf.FILE_HEADER_SIZE}")
        size = blf.FILE_HEADER_SIZE
        fixed = fixed[:4] + struct.pack("<L", size) + fixed[8:]
    header = fixed + content.read(size - blf.FILE_HEADER_STRUCT.size)
    containers = _containers(_Body(content, len(header)), stats, damage)
    first = next(containers, None)
    while first is not None:
        following: list[_Container] = []
        segment = _segment(first, containers, following)
        stream = _Uncompressed(header, segment)
        try:
            for msg in can.BLFReader(stream):  # type: ignore[arg-type]
                stats.frames += 1
                yield msg
        except Exception as exc:  # a bad object inside a good container; never raise
            at = stream.current.offset if stream.current is not None else len(header)
            what = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            damage.add(f"byte {at}", f"damaged object in a log container ({what}): "
                                     "the rest of the container skipped", 0)
            nxt = following[0] if following else next(segment, None)
            first = None if nxt is None else _Container(nxt.offset, nxt.data, True)
            continue
        first = following[0] if following else None
    if stats.truncated and fields[10] > blf.FILE_HEADER_SIZE:
        stats.problems.append(f"its header says the file has {fields[10]} bytes")


# ------------------------------------------------------------------------------ MCAP


def _mcap_frames(content: IO[bytes], stats: LogStats) -> Generator[can.Message, None, None]:
    """The /can/frames topic, read by tyrewatch.mcaplog (which skips damaged chunks and
    counts their bytes itself)."""
    from tyrewatch.mcaplog import ReadStats, iter_frames

    read = ReadStats()
    try:
        for msg in iter_frames(content, read):
            stats.frames += 1
            yield msg
    finally:
        stats.skipped_bytes += read.skipped_bytes
        stats.truncated = stats.truncated or read.truncated
        stats.problems[:0] = [p.rstrip(".") for p in read.problems]
