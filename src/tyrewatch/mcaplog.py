"""The MCAP log of INTERFACE.md section 5: its topics, the estimator's writer and a robust reader.

Schema encoding ``jsonschema`` and message encoding ``json`` so that Foxglove opens the
files with no plugin.

Topics (one schema and one channel each, ids fixed in this order):

- ``/can/frames``: every CAN frame received or sent (``FRAME_SCHEMA``);
- ``/inputs``: per estimator cycle, the decoded physical inputs (SI units, number or null);
- ``/estimate/forces``: per estimator cycle, exactly ``OUTPUT_NAMES`` (N or plain ratio,
  null when not valid) plus ``state``;
- ``/estimate/status``: the TFE_STATUS fields (state, rollover, stale inputs, missed
  deadlines, sequence) plus optional extras such as ``lag``;
- ``/diagnostics``: the diagnostic counters.

``EstimateLog`` is the daemon's and replay's writer; ``McapLog`` is the plain writer the
simulator uses for ``drive.mcap``. ``iter_messages`` / ``iter_frames`` read any of them back,
including files damaged by a crash, a cut or a flipped byte.
"""

from __future__ import annotations

import base64
import binascii
import contextlib
import gzip
import json
import logging
import math
import os
import stat
import struct
import zlib
from collections.abc import Callable, Collection, Generator, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Literal

import can
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import CompressionType, Writer

from tyrewatch import __version__
from tyrewatch.names import OUTPUT_NAMES

log = logging.getLogger(__name__)

FRAMES_TOPIC = "/can/frames"
INPUTS_TOPIC = "/inputs"
FORCES_TOPIC = "/estimate/forces"
STATUS_TOPIC = "/estimate/status"
DIAGNOSTICS_TOPIC = "/diagnostics"

#: TFE_STATUS state names, indexed by their code (INTERFACE.md section 2).
STATE_NAMES = ("starting", "converging", "valid", "degraded", "fault")
#: TFE_STATUS rollover warning names, indexed by their code.
ROLLOVER_NAMES = ("none", "caution", "warning")
#: Input groups in the order of their bit in TFE_STATUS's stale-input field.
STALE_GROUPS = ("VDC2", "HRW", "EEC1", "ETC2", "EBC3", "ASC4",
                "TRLR_DYN", "TRLR_WS", "TRLR_SUSP1", "TRLR_SUSP2")

METADATA_NAME = "tyrewatch"

FRAME_SCHEMA = {
    "title": "tyrewatch.CanFrame",
    "description": "One CAN frame received or sent by tyrewatch.",
    "type": "object",
    "properties": {
        "timestamp": {"type": "integer", "description": "ns since the Unix epoch"},
        "id": {"type": "integer", "description": "arbitration identifier"},
        "extended": {"type": "boolean", "description": "29-bit identifier"},
        "dlc": {"type": "integer", "minimum": 0, "maximum": 8},
        "data": {"type": "string", "contentEncoding": "base64"},
        "direction": {"type": "string", "enum": ["rx", "tx"]},
    },
    "required": ["timestamp", "id", "extended", "dlc", "data", "direction"],
}

_NUMBER_OR_NULL = ["number", "null"]

INPUTS_SCHEMA = {
    "title": "tyrewatch.Inputs",
    "description": "The decoded physical inputs of one estimator cycle, SI units (rad, rad/s, "
                   "m/s, m/s², N m, Pa); null when the signal is missing or not available.",
    "type": "object",
    "additionalProperties": {"type": _NUMBER_OR_NULL},
}

_FORCE_UNITS = {"fx": "N", "fy": "N", "fz": "N", "lt": "ratio"}

FORCES_SCHEMA = {
    "title": "tyrewatch.Forces",
    "description": "The estimates of one cycle (INTERFACE.md section 2), null when not valid; "
                   "the message's log time is the estimate's time.",
    "type": "object",
    "properties": {
        **{n: {"type": _NUMBER_OR_NULL, "description": _FORCE_UNITS[n[:2]]} for n in OUTPUT_NAMES},
        "state": {"type": "string", "enum": list(STATE_NAMES)},
    },
    "required": [*OUTPUT_NAMES, "state"],
    "additionalProperties": False,
}

STATUS_SCHEMA = {
    "title": "tyrewatch.Status",
    "description": "The TFE_STATUS fields, with the stale groups by name and optional extras.",
    "type": "object",
    "properties": {
        "state": {"type": "string", "enum": list(STATE_NAMES)},
        "rollover": {"type": "string", "enum": list(ROLLOVER_NAMES)},
        "stale_inputs": {"type": "integer", "minimum": 0, "maximum": (1 << len(STALE_GROUPS)) - 1,
                         "description": "TFE_STATUS bit field, bit 0 VDC2 ... bit 9 TRLR_SUSP2"},
        "stale": {"type": "array", "items": {"type": "string", "enum": list(STALE_GROUPS)}},
        "erratic": {"type": "array", "items": {"type": "string"},
                    "description": "GROUP.Signal of the inputs the plausibility checks find wrong "
                                   "(DM1's FMI 2); absent in logs before 2026-12-25"},
        "missed_deadlines": {"type": "integer", "minimum": 0,
                             "description": "count since start (TFE_STATUS saturates it at 255)"},
        "sequence": {"type": "integer", "minimum": 0, "maximum": 15,
                     "description": "TFE_STATUS sequence counter"},
        "lag": {"type": _NUMBER_OR_NULL, "description": "s, from the cycle's time to its output"},
    },
    "required": ["state", "rollover", "stale_inputs", "stale", "missed_deadlines", "sequence"],
    "additionalProperties": {"type": ["number", "string", "boolean", "null"]},
}

DIAGNOSTICS_SCHEMA = {
    "title": "tyrewatch.Diagnostics",
    "description": "Diagnostic counters; an object groups related counters (e.g. per PG).",
    "type": "object",
    "additionalProperties": {"type": ["number", "boolean", "null", "object"]},
}

#: (topic, schema) in channel-id order: channel and schema ids are 1..5.
TOPICS: tuple[tuple[str, dict[str, Any]], ...] = (
    (FRAMES_TOPIC, FRAME_SCHEMA),
    (INPUTS_TOPIC, INPUTS_SCHEMA),
    (FORCES_TOPIC, FORCES_SCHEMA),
    (STATUS_TOPIC, STATUS_SCHEMA),
    (DIAGNOSTICS_TOPIC, DIAGNOSTICS_SCHEMA),
)
_FRAMES_ID, _INPUTS_ID, _FORCES_ID, _STATUS_ID, _DIAGNOSTICS_ID = range(1, 6)

# ------------------------------------------------------------------ message encoding
# Bytes %-templates instead of json.dumps: float repr (shortest round trip) costs ~3x a
# fixed 12-digit %g, and the templates skip building a dict per message. 12 significant
# digits are far finer than any sensor or estimate here resolves.
_FLOAT = b"%.12g"
_FRAME = (b'{"timestamp":%d,"id":%d,"extended":%s,"dlc":%d,"data":"%s","direction":"%s"}')
_DIRECTIONS = {"rx": b"rx", "tx": b"tx"}
_b64 = base64.b64encode
# dict.get(v, v) through map(): None becomes NaN without a Python-level loop; NaN and ±inf
# are then rewritten as null in the formatted bytes (JSON has neither).
_none_to_nan = {None: math.nan}.get
_NON_FINITE = ((b'":nan', b'":null'), (b'":-nan', b'":null'), (b'":inf', b'":null'),
               (b'":-inf', b'":null'))
# Templates by key tuple, shared by every log: the estimator's key sets are few and fixed.
_TEMPLATES: dict[tuple[str, ...], _Template] = {}
_MAX_TEMPLATES = 64


def frame_message(timestamp_ns: int, arbitration_id: int, extended: bool, data: bytes,
                  direction: str = "rx") -> bytes:
    """The JSON body of one ``/can/frames`` message (compact, keys in schema order)."""
    return _FRAME % (timestamp_ns, arbitration_id, b"true" if extended else b"false", len(data),
                     _b64(data), _DIRECTIONS[direction])


@dataclass(frozen=True)
class _Template:
    """A bytes %-template for one JSON object of numbers with fixed keys."""

    fast: bytes  # each value as %.12g; None mapped to NaN, NaN rewritten as null afterwards
    safe: bytes  # each value as %s of pre-formatted bytes, for keys the rewrite could touch
    rewrite_ok: bool
    n: int


def _template(keys: tuple[str, ...], tail: bytes = b"}") -> _Template:
    quoted = [json.dumps(k).encode().replace(b"%", b"%%") for k in keys]
    fast = b"{" + b",".join(q + b":" + _FLOAT for q in quoted) + tail
    safe = b"{" + b",".join(q + b":%s" for q in quoted) + tail
    # A key that itself ends in nan/inf would be corrupted by the byte rewrite.
    rewrite_ok = not any(b"nan" in q or b"inf" in q for q in quoted)
    return _Template(fast if quoted else b"{" + tail, safe if quoted else b"{" + tail, rewrite_ok,
                     len(keys))


def _number(v: Any) -> bytes:
    if v is None or v != v or v in (math.inf, -math.inf):
        return b"null"
    return _FLOAT % v


def _fill(tmpl: _Template, values: tuple[Any, ...], extra: tuple[bytes, ...] = ()) -> bytes:
    if tmpl.rewrite_ok:
        try:
            body = tmpl.fast % (values + extra)
        except TypeError:  # a None among the values (a string fails again, as it should)
            body = tmpl.fast % (*map(_none_to_nan, values, values), *extra)
        if b"nan" in body or b"inf" in body:
            for old, new in _NON_FINITE:
                body = body.replace(old, new)
        return body
    return tmpl.safe % (*map(_number, values), *extra)


def _clean(obj: Any) -> Any:
    """``obj`` with NaN/±inf as None and numpy scalars as Python numbers, for json.dumps."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    item = getattr(obj, "item", None)  # numpy scalar
    if item is not None and not isinstance(obj, str | bytes):
        return _clean(item())
    return obj


def _dumps(obj: Any) -> bytes:
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
    except (ValueError, TypeError):
        return json.dumps(_clean(obj), separators=(",", ":"), allow_nan=False).encode()


def _code_name(value: Any, names: tuple[str, ...], what: str) -> str:
    if isinstance(value, str):
        if value in names:
            return value
    elif isinstance(value, int) and 0 <= value < len(names):
        return names[value]
    raise ValueError(f"{what} must be one of {names} or its code, not {value!r}")


# ------------------------------------------------------------------ MCAP records
_MAGIC = b"\x89MCAP0\r\n"
_MSG_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log, publish time
_pack_message_head = _MSG_HEAD.pack
_OP_MESSAGE = int(Opcode.MESSAGE)  # a plain int: enum attribute access is slow on the hot path
_MSG_FIXED = 22  # record bytes after the 9-byte opcode+length prefix, before the data
_RECORD_HEAD = struct.Struct("<BQ")
_U32 = 0xFFFFFFFF


def _records(*records: Any) -> bytes:
    builder = RecordBuilder()
    for r in records:
        r.write(builder)
    return builder.end()


def _schema_bytes(schema: Mapping[str, Any]) -> bytes:
    return json.dumps(schema, separators=(",", ":")).encode()


_SCHEMAS = tuple(Schema(id=i, name=s["title"], encoding="jsonschema", data=_schema_bytes(s))
                 for i, (_, s) in enumerate(TOPICS, 1))
_CHANNELS = tuple(Channel(id=i, topic=t, message_encoding="json", schema_id=i, metadata={})
                  for i, (t, _) in enumerate(TOPICS, 1))
# Every chunk starts with all schemas and channels, so each chunk decodes on its own: a
# reader recovering a crashed or damaged file needs no record outside the chunk it reads.
_CHUNK_PREFIX = _records(*_SCHEMAS, *_CHANNELS)


def _message_index(channel: int, entries: list[int]) -> bytes:
    n = len(entries)  # flat [log_time, offset, log_time, offset, ...]
    return struct.pack(f"<BQHI{n}Q", Opcode.MESSAGE_INDEX, 6 + 8 * n, channel, 8 * n, *entries)


#: The widest mode of a file tyrewatch writes: owner read/write, group read. Logs hold the
#: config and every frame of the truck's bus, not for every user of the machine.
FILE_MODE = 0o640


def create_private(path: Path) -> IO[bytes]:
    """``path`` opened for writing (created, or emptied) with mode ``FILE_MODE`` or
    stricter, whatever the umask: a file that already existed with a wider mode is
    narrowed, one the umask made stricter stays so. Binary, buffered."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, FILE_MODE)
    try:
        st = os.fstat(fd)
        # Only a regular file: chmod of /dev/stdout would change the terminal's mode.
        if stat.S_ISREG(st.st_mode) and st.st_mode & 0o777 & ~FILE_MODE:
            os.fchmod(fd, st.st_mode & FILE_MODE)
        return os.fdopen(fd, "wb")
    except BaseException:
        os.close(fd)
        raise


def _open_for_writing(path: Path) -> IO[bytes]:
    return create_private(path)


class EstimateLog:
    """The estimator's MCAP log: deterministic, crash-tolerant, never raising on I/O errors.

    Messages go into zstd chunks of at most ``chunk_size`` uncompressed bytes. A chunk is
    written and flushed to the OS (not fsynced) as soon as a message arrives whose log time
    is ``flush_seconds`` past the newest message already flushed, so at any moment the data
    only in memory spans less than ``flush_seconds`` of log time: a killed process loses at
    most ``flush_seconds`` plus the cycle in progress. With no messages nothing is flushed
    (the estimator writes every cycle). Every chunk repeats the schemas and channels, so
    each chunk of a damaged file decodes on its own.

    Files: with ``segment_seconds``, a new segment starts with the first message at or after
    each ``segment_seconds`` of log time from the first message; segment *n* (from 1) is
    ``path`` with ``-nnnn`` before its suffix (``drive.mcap`` → ``drive-0001.mcap``,
    ``drive-0002.mcap`` ...). Without ``segment_seconds`` the first file is ``path`` itself
    and any later one (``reopen()``, recovery from an error) is numbered the same way from 2:
    ``drive-0002.mcap``. Existing files are overwritten. Each segment is a complete MCAP with
    its own metadata, schemas, summary and index. The metadata record ``tyrewatch`` holds
    ``metadata`` (the caller's: ``config``, ``command_line``, ``start_time`` ...) plus
    ``version`` (``tyrewatch.__version__`` unless given) and ``segment`` (its number).

    Output is a function of the calls alone (no wall clock), so identical calls give
    byte-identical files. Message sequence numbers count per channel over the whole log,
    including dropped messages, so a gap marks a loss.

    Failure: an OSError while writing (ENOSPC, EIO, a vanished directory) never propagates.
    Logging stops, ``error`` names the fault, the messages of the unwritten chunk and every
    later one are counted in ``dropped`` (``written + dropped`` = messages given), and every
    ``retry_seconds`` of log time a new segment is tried; once one opens, ``error`` is None
    again. What was flushed before the fault stays readable (the file has no footer; see
    ``iter_messages``). A value JSON cannot carry (a string among the forces, an unknown
    state) is a programming error and raises ``TypeError``/``ValueError``.

    Not thread-safe: call it from one thread. ``reopen()`` alone may be called from a signal
    handler.
    """

    def __init__(self, path: Path, *, metadata: Mapping[str, str], segment_seconds: float | None = None,
                 flush_seconds: float = 1.0, chunk_size: int = 1 << 20, retry_seconds: float = 5.0,
                 opener: Callable[[Path], IO[bytes]] = _open_for_writing):
        if segment_seconds is not None and not segment_seconds > 0:
            raise ValueError("segment_seconds must be > 0")
        if not flush_seconds > 0 or not retry_seconds > 0 or chunk_size <= 0:
            raise ValueError("flush_seconds, retry_seconds and chunk_size must be > 0")
        bad = [k for k, v in metadata.items() if not isinstance(k, str) or not isinstance(v, str)]
        if bad:
            raise TypeError(f"metadata keys and values must be str: {bad}")
        self._path = Path(path)
        self._metadata = {**metadata}
        self._metadata.setdefault("version", __version__)
        self._segment_ns = None if segment_seconds is None else round(segment_seconds * 1e9)
        self._flush_ns = round(flush_seconds * 1e9)
        self._retry_ns = round(retry_seconds * 1e9)
        self._chunk_size = chunk_size
        self._opener = opener
        self._zstd = zstandard.ZstdCompressor(level=3)

        self.error: str | None = None
        self.dropped = 0
        self._paths: list[Path] = []
        self._number = 1  # of the next segment to open
        self._committed = 0  # messages in chunks written to the OS
        self._seq = [0] * (len(TOPICS) + 1)
        self._closed = False
        self._reopen = False
        self._t0: int | None = None
        self._next_flush = self._next_rotation = self._next_retry = math.inf
        self._deadline: float = -1  # the first message sets up the clocks in _tick
        # Per segment / chunk state (see _start_segment).
        self._stream: IO[bytes] | None = None
        self._buf: bytearray | None = None
        self._index: list[list[int]] = []
        self._offset = 0
        # The segment's chunk index, kept as the records the summary will hold (≈ 120 bytes
        # a chunk): as ChunkIndex objects it was ≈ 1.2 kB each, 3-4 MB for every hour of
        # one-second chunks, which made a long replay's or an unsegmented daemon's memory
        # grow (docs/performance.md § 3).
        self._chunk_index = bytearray()
        self._chunk_count = 0
        self._metadata_index: MetadataIndex | None = None
        self._counts = [0] * (len(TOPICS) + 1)
        self._span: tuple[int, int] | None = None
        self._start_segment(None, initial=True)

    # -- public API ------------------------------------------------------------------
    @property
    def paths(self) -> list[Path]:
        """Every file written so far, in order (including one a fault cut short)."""
        return list(self._paths)

    @property
    def written(self) -> int:
        """Messages accepted into the log (flushed, or in the chunk being built)."""
        return self._committed + self._pending()

    def frame(self, t_ns: int, arbitration_id: int, extended: bool, data: bytes, direction: str) -> None:
        """One CAN frame, ``direction`` "rx" or "tx"."""
        try:
            d = _DIRECTIONS[direction]
        except KeyError:
            raise ValueError(f'direction must be "rx" or "tx", not {direction!r}') from None
        self._add(_FRAMES_ID, t_ns, _FRAME % (t_ns, arbitration_id, b"true" if extended else b"false",
                                             len(data), _b64(data), d))

    def inputs(self, t_ns: int, values: Mapping[str, float | None]) -> None:
        """The cycle's decoded inputs (SI units); None, NaN and ±inf are written as null."""
        keys = tuple(values)
        tmpl = _TEMPLATES.get(keys)
        if tmpl is None:
            tmpl = _template(keys)
            if len(_TEMPLATES) >= _MAX_TEMPLATES:
                # Key sets grow as signals first arrive, then stay fixed; starting over keeps
                # the current set cached even after many runs in one process.
                _TEMPLATES.clear()
            _TEMPLATES[keys] = tmpl
        self._add(_INPUTS_ID, t_ns, _fill(tmpl, tuple(values.values())))

    def forces(self, t_ns: int, values: Mapping[str, float | None], state: str) -> None:
        """The cycle's estimates: every name of ``OUTPUT_NAMES`` (missing, None, NaN → null;
        other keys are not written) and ``state`` (a name of ``STATE_NAMES`` or its code)."""
        if state not in _STATE_BYTES:
            state = _code_name(state, STATE_NAMES, "state")
        self._add(_FORCES_ID, t_ns, _fill(_FORCES_TEMPLATE, tuple(map(values.get, OUTPUT_NAMES)),
                                         (_STATE_BYTES[state],)))

    def status(self, t_ns: int, fields: Mapping[str, Any]) -> None:
        """The status fields (``STATUS_SCHEMA``). ``state`` and ``rollover`` may be given as
        their TFE_STATUS codes; ``stale`` is derived from ``stale_inputs`` when missing."""
        out = dict(fields)
        if "state" in out:
            out["state"] = _code_name(out["state"], STATE_NAMES, "state")
        if "rollover" in out:
            out["rollover"] = _code_name(out["rollover"], ROLLOVER_NAMES, "rollover")
        if "stale" not in out and "stale_inputs" in out:
            bits = int(out["stale_inputs"])
            out["stale"] = [g for i, g in enumerate(STALE_GROUPS) if bits >> i & 1]
        self._add(_STATUS_ID, t_ns, _dumps(out))

    def diagnostics(self, t_ns: int, counters: Mapping[str, Any]) -> None:
        """The diagnostic counters (numbers; a nested object groups counters)."""
        self._add(_DIAGNOSTICS_ID, t_ns, _dumps(counters))

    def reopen(self) -> None:
        """Close the current segment cleanly and start the next one (SIGHUP).

        Only marks the request, so it is safe in a signal handler: the switch happens at the
        next message (on the writer's thread), which opens the next segment; ``close()``
        first just closes. While logging is failing it makes that message retry at once.
        """
        self._reopen = True
        self._deadline = -1

    def close(self) -> None:
        """Write the pending chunk, the summary and the index; idempotent, never raises."""
        if self._closed:
            return
        self._closed = True
        if self._buf is not None:
            self._finish_segment(None)
        self._deadline = math.inf

    def __enter__(self) -> EstimateLog:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- hot path --------------------------------------------------------------------
    def _add(self, channel: int, t: int, body: bytes) -> None:
        if t >= self._deadline:
            self._tick(t)
        seqs = self._seq
        seq = seqs[channel]
        seqs[channel] = seq + 1
        buf = self._buf
        if buf is None:  # failing or closed
            self.dropped += 1
            return
        self._index[channel] += (t, len(buf))
        buf += _pack_message_head(_OP_MESSAGE, 22 + len(body), channel, seq & 0xFFFFFFFF, t, t)
        buf += body
        if len(buf) > self._chunk_size:
            self._write_chunk(t)

    def _pending(self) -> int:
        return sum(len(i) for i in self._index) // 2 if self._buf is not None else 0

    # -- clocks ----------------------------------------------------------------------
    def _tick(self, t: int) -> None:
        """Whatever is due at log time ``t``: set-up, reopen, retry, rotation, flush."""
        if self._t0 is None:
            self._t0 = t
            self._next_flush = t + self._flush_ns
            if self._segment_ns is not None:
                self._next_rotation = t + self._segment_ns
        if self._closed:
            self._reopen = False
        elif self._reopen:
            self._reopen = False
            if self._buf is None or self._finish_segment(t):
                self._start_segment(t)
        elif self._buf is None:
            if t >= self._next_retry:
                self._start_segment(t)
        elif t >= self._next_rotation:
            if self._finish_segment(t):
                self._start_segment(t)
        elif t >= self._next_flush:
            self._write_chunk(t)
        if t >= self._next_rotation and self._segment_ns is not None:
            # Boundaries stay on the grid from the first message, whatever the gaps.
            k = (t - self._t0) // self._segment_ns + 1
            self._next_rotation = self._t0 + k * self._segment_ns
        self._set_deadline()

    def _set_deadline(self) -> None:
        if self._closed:
            self._deadline = math.inf
        elif self._buf is None:
            self._deadline = self._next_retry
        else:
            self._deadline = min(self._next_flush, self._next_rotation)
        if self._reopen:  # a request that arrived while _tick ran
            self._deadline = -1

    # -- segments --------------------------------------------------------------------
    def _segment_path(self, number: int) -> Path:
        if number == 1 and self._segment_ns is None:
            return self._path
        return self._path.with_name(f"{self._path.stem}-{number:04d}{self._path.suffix}")

    def _start_segment(self, t: int | None, initial: bool = False) -> bool:
        """Open the next segment; on failure record it (retrying from ``t``) and return False.

        The constructor's first segment raises instead: a log that cannot start is the
        caller's configuration error, not a fault to ride out."""
        path = self._segment_path(self._number)
        meta = Metadata(name=METADATA_NAME, metadata={**self._metadata, "segment": str(self._number)})
        head = _records(Header(profile="", library=f"tyrewatch/{__version__}"))
        meta_bytes = _records(meta)
        stream = None
        try:
            stream = self._opener(path)
            stream.write(_MAGIC + head + meta_bytes)
            stream.flush()
        except OSError as e:
            if stream is not None:
                _close_quietly(stream)
                # Nothing useful reached the file: do not leave a stub behind.
                with contextlib.suppress(OSError):
                    path.unlink(missing_ok=True)
            if initial:
                raise
            self._fault(e, t, path)
            return False
        self._stream = stream
        self._paths.append(path)
        self._number += 1
        self._offset = len(_MAGIC) + len(head) + len(meta_bytes)
        self._metadata_index = MetadataIndex(offset=len(_MAGIC) + len(head), length=len(meta_bytes),
                                             name=METADATA_NAME)
        self._chunk_index = bytearray()
        self._chunk_count = 0
        self._counts = [0] * (len(TOPICS) + 1)
        self._span = None
        self._new_chunk()
        if t is not None:
            self._next_flush = t + self._flush_ns
        if self.error is not None:
            log.warning("MCAP logging resumed in %s after %d dropped messages", path, self.dropped)
        self.error = None
        return True

    def _new_chunk(self) -> None:
        self._buf = bytearray(_CHUNK_PREFIX)
        self._index = [[] for _ in range(len(TOPICS) + 1)]

    def _write_chunk(self, t: int | None) -> bool:
        """Compress, write and flush the chunk being built (if it has messages)."""
        assert self._buf is not None and self._stream is not None
        entries = [(ch, e) for ch, e in enumerate(self._index) if e]
        if not entries:
            if t is not None:
                self._next_flush = t + self._flush_ns
            return True
        start = min(min(e[0::2]) for _, e in entries)
        end = max(max(e[0::2]) for _, e in entries)
        raw = bytes(self._buf)
        compressed = self._zstd.compress(raw)
        chunk = _records(Chunk(compression="zstd", data=compressed, message_start_time=start,
                               message_end_time=end, uncompressed_crc=zlib.crc32(raw),
                               uncompressed_size=len(raw)))
        offsets: dict[int, int] = {}
        indexes = []
        at = self._offset + len(chunk)
        for ch, e in entries:
            offsets[ch] = at
            indexes.append(_message_index(ch, e))
            at += len(indexes[-1])
        try:
            self._stream.write(chunk + b"".join(indexes))
            self._stream.flush()
        except OSError as exc:
            self._fault(exc, t, self._paths[-1])
            return False
        self._chunk_index += _records(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=self._offset,
            chunk_length=len(chunk), message_index_offsets=offsets,
            message_index_length=at - self._offset - len(chunk), compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(raw)))
        self._chunk_count += 1
        self._offset = at
        for ch, e in entries:
            self._counts[ch] += len(e) // 2
            self._committed += len(e) // 2
        self._span = (start, end) if self._span is None else (min(self._span[0], start),
                                                              max(self._span[1], end))
        self._new_chunk()
        self._next_flush = end + self._flush_ns
        self._set_deadline()
        return True

    def _finish_segment(self, t: int | None) -> bool:
        """Last chunk, data end, summary, footer; close. False (and a fault) on an OSError."""
        if not self._write_chunk(t):
            return False
        assert self._stream is not None and self._metadata_index is not None
        summary_start = self._offset + 9 + 4  # after the DataEnd record
        groups: list[tuple[int, bytes]] = [
            (Opcode.SCHEMA, _records(*_SCHEMAS)),
            (Opcode.CHANNEL, _records(*_CHANNELS)),
            (Opcode.STATISTICS, _records(Statistics(
                message_count=sum(self._counts), schema_count=len(_SCHEMAS),
                channel_count=len(_CHANNELS), attachment_count=0, metadata_count=1,
                chunk_count=self._chunk_count,
                message_start_time=self._span[0] if self._span else 0,
                message_end_time=self._span[1] if self._span else 0,
                channel_message_counts={ch: n for ch, n in enumerate(self._counts) if n}))),
            (Opcode.CHUNK_INDEX, bytes(self._chunk_index)),
            (Opcode.METADATA_INDEX, _records(self._metadata_index)),
        ]
        summary = bytearray()
        offsets = []
        for opcode, data in groups:
            if data:
                offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + len(summary),
                                             group_length=len(data)))
                summary += data
        summary_offset_start = summary_start + len(summary)
        summary += _records(*offsets)
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        tail = (_records(DataEnd(data_section_crc=0)) + bytes(summary)
                + _records(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                                  summary_crc=crc)) + _MAGIC)
        stream = self._stream
        try:
            stream.write(tail)
            stream.flush()
            stream.close()
        except OSError as exc:
            self._fault(exc, t, self._paths[-1])
            return False
        self._stream = None
        self._buf = None
        return True

    def _fault(self, exc: OSError, t: int | None, path: Path) -> None:
        lost = self._pending()
        self.dropped += lost
        if self._stream is not None:
            _close_quietly(self._stream)
        self._stream = None
        self._buf = None
        self._index = []
        if self.error is None:
            log.warning("MCAP logging to %s stopped: %s (%d messages lost)", path, exc, lost)
        self.error = exc.strerror or str(exc) or type(exc).__name__
        self._next_retry = math.inf if t is None else t + self._retry_ns
        self._set_deadline()



_FORCES_TEMPLATE = _template(OUTPUT_NAMES, b',"state":"%s"}')
_STATE_BYTES = {s: s.encode() for s in STATE_NAMES}


def _close_quietly(stream: IO[bytes]) -> None:
    # Closing flushes what is buffered, which fails again on a full disk; the descriptor
    # is released all the same.
    with contextlib.suppress(OSError, ValueError):
        stream.close()


# ------------------------------------------------------------------ reader
@dataclass
class ReadStats:
    """What reading a log found: messages yielded and the damage skipped."""

    messages: int = 0
    skipped_bytes: int = 0
    truncated: bool = False  # the file does not end with footer and magic (crash, cut, still written)
    problems: list[str] = field(default_factory=list)


_MAX_PROBLEMS = 20
# A larger record length is damage. It bounds what one record costs in memory (the record,
# its copy and its decompressed chunk): 16 times the largest chunk tyrewatch writes.
_MAX_RECORD = 1 << 24
_BLOCK = 1 << 20
_KNOWN_OPCODES = frozenset(int(o) for o in Opcode)
# A chunk record's compression string sits 37 bytes after its start; the length-prefixed
# names are distinctive enough to find the next chunk after damage.
_CHUNK_MARKS = (b"\x04\x00\x00\x00zstd", b"\x03\x00\x00\x00lz4")
_CHUNK_MARK_AT = 37
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length
_MSG_BODY = struct.Struct("<HIQQ")


class _Problems:
    def __init__(self, stats: ReadStats):
        self.stats = stats
        self.more = 0

    def add(self, sentence: str) -> None:
        if len(self.stats.problems) < _MAX_PROBLEMS:
            self.stats.problems.append(sentence)
        else:
            self.more += 1

    def close(self) -> None:
        if self.more:
            self.stats.problems.append(f"... and {self.more} more problems of the same kinds.")


class _Source:
    """A forward-only byte buffer over a stream whose read errors count as its end."""

    def __init__(self, stream: IO[bytes] | gzip.GzipFile, gz: bool):
        self._read = getattr(stream, "read1", stream.read)
        self.buf = bytearray()
        self.pos = 0  # in buf
        self.base = 0  # file offset of buf[0]
        self.eof = False
        self.error: str | None = None
        self.gz = gz

    @property
    def offset(self) -> int:
        return self.base + self.pos

    @property
    def available(self) -> int:
        return len(self.buf) - self.pos

    def fill(self, n: int) -> bool:
        """At least ``n`` bytes from ``pos`` in ``buf``; False if the data ends first."""
        while len(self.buf) - self.pos < n and not self.eof:
            try:
                data = self._read(max(_BLOCK, n - self.available))
            except (OSError, EOFError, zlib.error) as e:
                # gzip raises EOFError for a cut stream and BadGzipFile/zlib.error for a
                # corrupt one; what was decompressed before is already in buf.
                self.eof = True
                self.error = str(e) or type(e).__name__
                break
            if not data:
                self.eof = True
            self.buf += data
        return len(self.buf) - self.pos >= n

    def compact(self) -> None:
        if self.pos > 4 * _BLOCK:
            del self.buf[:self.pos]
            self.base += self.pos
            self.pos = 0

    def find_chunk(self, frm: int) -> int | None:
        """File offset of the next plausible chunk record at or after offset ``frm``."""
        self.pos = frm - self.base
        while True:
            rel = self.pos
            best = None
            for mark in _CHUNK_MARKS:
                i = self.buf.find(mark, rel + _CHUNK_MARK_AT)
                while i >= 0:
                    c = i - _CHUNK_MARK_AT
                    if self.buf[c] == Opcode.CHUNK and 40 <= int.from_bytes(self.buf[c + 1:c + 9],
                                                                            "little") <= _MAX_RECORD:
                        break
                    i = self.buf.find(mark, i + 1)
                if i >= 0 and (best is None or i - _CHUNK_MARK_AT < best):
                    best = i - _CHUNK_MARK_AT
            if best is not None:
                self.pos = best
                return self.base + best
            if self.eof:
                self.pos = len(self.buf)
                return None
            # Keep enough of the tail for a mark straddling the next read.
            self.pos = max(self.pos, len(self.buf) - _CHUNK_MARK_AT - 16)
            self.compact()
            self.fill(self.available + _BLOCK)


def _open_source(source: Path | str | IO[bytes]) -> tuple[IO[bytes] | gzip.GzipFile, bool, bool]:
    """(stream, is gzip, we opened it)."""
    if isinstance(source, str | os.PathLike):
        path = Path(source)
        if path.suffix == ".gz":
            return gzip.open(path, "rb"), True, True
        return path.open("rb"), False, True
    return source, False, False


def iter_messages(source: Path | IO[bytes], topics: Collection[str] | None = None,
                  stats: ReadStats | None = None) -> Iterator[tuple[str, int, Any]]:
    """(topic, log time ns, decoded JSON) of every message in file order, damage skipped.

    ``source`` is a path (``.gz``: gzip) or an open binary stream (uncompressed MCAP);
    ``topics`` limits the topics (None: all). Damage never raises: a file without footer
    (a crashed logger), a cut (the complete records before it, plus the complete messages
    of a cut chunk), a corrupt chunk (CRC or decompression failure: skipped, reading goes
    on), corrupt framing (reading resumes at the next chunk found) and a cut or corrupt
    gzip stream are all reported in ``stats``: ``skipped_bytes`` counts the bytes not read
    as complete, intact records (a cut chunk's, even when messages were recovered from
    it), ``problems`` says what and where in one sentence each. Messages of channels not
    encoded as JSON are yielded as raw bytes. Only an error opening ``source`` raises.
    """
    stats = ReadStats() if stats is None else stats
    wanted = None if topics is None else frozenset((topics,) if isinstance(topics, str) else topics)
    stream, gz, owned = _open_source(source)
    try:
        channels = {} if gz else _summary_channels(stream, wanted)
        yield from _iter(_Source(stream, gz), wanted, stats, channels)
    finally:
        if owned:
            stream.close()


_FOOTER = struct.Struct("<BQQQI")  # opcode, record length, summary start, summary offset start, crc


def _summary_channels(stream: IO[bytes] | gzip.GzipFile, topics: frozenset[str] | None
                      ) -> dict[int, tuple[str, bool] | None]:
    """The channels of the file's summary section, when the stream can seek and the file
    ends with an intact footer and summary (CRC checked). Writers such as mcap's own (the
    simulator's drive.mcap) define each channel once, in the chunk where it is first used:
    with that chunk damaged, the summary still says what every later message is."""
    channels: dict[int, tuple[str, bool] | None] = {}
    try:
        if not stream.seekable():
            return channels
        start = stream.tell()
        try:
            end = stream.seek(0, os.SEEK_END)
            tail = _FOOTER.size + len(_MAGIC)
            if end < len(_MAGIC) + tail:
                return channels
            stream.seek(end - tail)
            footer = stream.read(tail)
            opcode, length, summary_start, _, crc = _FOOTER.unpack_from(footer)
            footer_at = end - tail
            if (footer[-len(_MAGIC):] != _MAGIC or opcode != Opcode.FOOTER or length != 20
                    or not len(_MAGIC) <= summary_start < footer_at
                    or footer_at - summary_start > _MAX_RECORD):
                return channels
            stream.seek(summary_start)
            summary = stream.read(footer_at - summary_start)
            if crc and zlib.crc32(footer[:_FOOTER.size - 4], zlib.crc32(summary)) != crc:
                return channels
            pos = 0
            while pos + 9 <= len(summary):
                opcode, length = _RECORD_HEAD.unpack_from(summary, pos)
                if pos + 9 + length > len(summary):
                    break
                if opcode == Opcode.CHANNEL:
                    _register(opcode, summary[pos + 9:pos + 9 + length], channels, topics)
                pos += 9 + length
        finally:
            stream.seek(start)
    except (OSError, ValueError):  # a pipe that says it seeks, a closed file: read forward only
        return {}
    return channels


def _iter(src: _Source, topics: frozenset[str] | None, stats: ReadStats,
          channels: dict[int, tuple[str, bool] | None]) -> Iterator[tuple[str, int, Any]]:
    """``channels``: id → (topic, json) if wanted, else None; those known before reading."""
    report = _Problems(stats)
    try:
        if not src.fill(len(_MAGIC)) or bytes(src.buf[:len(_MAGIC)]) != _MAGIC:
            stats.skipped_bytes += src.available
            stats.truncated = True
            report.add(_gzip_note(src) or "This is not an MCAP file (no MCAP magic at its start).")
            return
        src.pos = len(_MAGIC)
        while True:
            src.compact()
            start = src.offset
            if not src.fill(9):
                stats.truncated = True
                if src.available:
                    stats.skipped_bytes += src.available
                    report.add(f"The file is cut inside a record header at byte {start}: "
                               f"its last {src.available} bytes are skipped.")
                else:
                    report.add(f"The file ends at byte {start} without an MCAP footer: "
                               "the logger did not close it (a crash, or still being written).")
                _gzip_note(src, report)
                return
            opcode, length = _RECORD_HEAD.unpack_from(src.buf, src.pos)
            complete = (opcode in _KNOWN_OPCODES and length <= _MAX_RECORD
                        and src.fill(9 + length))
            body = bytes(src.buf[src.pos + 9:src.pos + 9 + length]) if complete else b""
            if complete and opcode == Opcode.CHUNK:
                parsed = _parse_chunk(body)
                if parsed is not None:
                    src.pos += 9 + length
                    yield from _chunk_messages(parsed, start, channels, topics, stats, report)
                    continue
            elif complete:
                src.pos += 9 + length
                if opcode == Opcode.MESSAGE:
                    if len(body) >= _MSG_FIXED:
                        yield from _message(body, 0, len(body), channels, stats, report)
                elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                    _register(opcode, body, channels, topics)
                elif opcode == Opcode.FOOTER:
                    if not src.fill(len(_MAGIC)) or bytes(src.buf[src.pos:src.pos + 8]) != _MAGIC:
                        stats.truncated = True
                        stats.skipped_bytes += min(src.available, len(_MAGIC))
                        report.add(f"The file is cut after its footer at byte {src.offset}: the closing "
                                   "MCAP magic is missing.")
                    elif src.gz:
                        # gzip checks its CRC only at the end of the stream: read up to it, so
                        # damage outside the CRC-checked chunks (indexes, summary) is noticed.
                        while src.fill(src.available + 1):
                            src.pos = len(src.buf)
                            src.compact()
                        _gzip_note(src, report)
                    return
                continue
            # Damage: a length that overruns the data, an unknown opcode, a chunk whose
            # fields disagree. Look for the next chunk record after this one's first byte.
            nxt = src.find_chunk(start + 1)
            if nxt is not None:
                stats.skipped_bytes += nxt - start
                report.add(f"{nxt - start} damaged bytes at byte {start} are skipped "
                           f"(record opcode 0x{opcode:02x}, length {length}); reading resumes at the "
                           f"chunk at byte {nxt}.")
                continue
            # No chunk after it: the rest is lost. Either the data ends inside this record (a
            # cut) or the record itself is damaged. (A huge damaged record may have been
            # dropped from the buffer during the search: then there is nothing to salvage.)
            overran = opcode in _KNOWN_OPCODES and length <= _MAX_RECORD and not complete
            cut = src.base + len(src.buf) - start
            rest = bytes(src.buf[start - src.base:]) if start >= src.base else b""
            src.pos = len(src.buf)
            stats.truncated = True
            stats.skipped_bytes += cut
            recovered = 0
            if opcode == Opcode.CHUNK:
                before = stats.messages
                yield from _salvage(rest, start, channels, topics, stats, report)
                recovered = stats.messages - before
            what = "a chunk" if opcode == Opcode.CHUNK else f"a record (opcode 0x{opcode:02x})"
            salvaged = (f"; {recovered} messages were recovered from them." if opcode == Opcode.CHUNK
                        else ".")
            if overran:
                report.add(f"The file is cut inside {what} at byte {start}: its last {cut} bytes are "
                           f"incomplete{salvaged}")
            else:
                report.add(f"{what[0].upper()}{what[1:]} at byte {start} is damaged and no chunk follows: "
                           f"the last {cut} bytes are skipped{salvaged}")
            _gzip_note(src, report)
            return
    finally:
        report.close()


def _gzip_note(src: _Source, report: _Problems | None = None) -> str | None:
    if src.error is None:
        return None
    where = "gzip stream" if src.gz else "file"
    sentence = (f"Reading the {where} failed after {src.base + len(src.buf)} bytes "
                f"({src.error}): it is cut or corrupt there.")
    if report is not None:
        report.add(sentence)
    return sentence


@dataclass(frozen=True)
class _ParsedChunk:
    compression: str
    crc: int
    size: int
    data: bytes  # compressed records


def _parse_chunk(body: bytes) -> _ParsedChunk | None:
    """The chunk's fields, or None if they do not add up to the record's length."""
    if len(body) < _CHUNK_HEAD.size + 8:
        return None
    _, _, size, crc, clen = _CHUNK_HEAD.unpack_from(body)
    at = _CHUNK_HEAD.size + clen
    if at + 8 > len(body) or size > _MAX_RECORD:
        return None
    (rlen,) = struct.unpack_from("<Q", body, at)
    if at + 8 + rlen != len(body):
        return None
    try:
        compression = body[_CHUNK_HEAD.size:at].decode()
    except UnicodeDecodeError:
        return None
    return _ParsedChunk(compression, crc, size, body[at + 8:])


def _decompress(chunk: _ParsedChunk) -> bytes:
    if chunk.compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.size)
    if chunk.compression == "lz4":
        import lz4.frame  # optional, as in mcap itself

        return bytes(lz4.frame.decompress(chunk.data))
    if chunk.compression == "":
        return chunk.data
    raise ValueError(f"unknown compression {chunk.compression!r}")


def _chunk_messages(chunk: _ParsedChunk, start: int, channels: dict[int, tuple[str, bool] | None],
                    topics: frozenset[str] | None, stats: ReadStats, report: _Problems
                    ) -> Iterator[tuple[str, int, Any]]:
    length = 9 + _CHUNK_HEAD.size + len(chunk.compression) + 8 + len(chunk.data)
    try:
        data = _decompress(chunk)
    except Exception as e:  # zstd/lz4 raise their own error types on corrupt data
        stats.skipped_bytes += length
        report.add(f"The chunk at byte {start} cannot be decompressed ({e}): its {length} bytes are "
                   "skipped.")
        return
    if len(data) != chunk.size or (chunk.crc and zlib.crc32(data) != chunk.crc):
        stats.skipped_bytes += length
        report.add(f"The chunk at byte {start} fails its CRC check: its {length} bytes are skipped.")
        return
    if not (yield from _inner(data, start, channels, topics, stats, report)):
        report.add(f"The records inside the chunk at byte {start} are malformed after its CRC "
                   "matched; the rest of that chunk is skipped.")


def _salvage(rest: bytes, start: int, channels: dict[int, tuple[str, bool] | None],
             topics: frozenset[str] | None, stats: ReadStats, report: _Problems
             ) -> Iterator[tuple[str, int, Any]]:
    """Complete messages at the start of a cut chunk (zstd decodes a cut frame's prefix)."""
    head = 9 + _CHUNK_HEAD.size
    if len(rest) < head + 8:
        return
    _, _, size, _, clen = _CHUNK_HEAD.unpack_from(rest, 9)
    if clen > 16 or size > _MAX_RECORD:
        return
    compression = rest[head:head + clen]
    data = rest[head + clen + 8:]
    try:
        if compression == b"zstd":
            raw = zstandard.ZstdDecompressor().decompressobj().decompress(data)
        elif compression == b"":
            raw = data
        else:
            return
    except zstandard.ZstdError:
        return
    # No CRC to check on a prefix; the record walk stops at the first implausible record.
    yield from _inner(raw[:size], start, channels, topics, stats, report, partial=True)


def _inner(data: bytes, start: int, channels: dict[int, tuple[str, bool] | None],
           topics: frozenset[str] | None, stats: ReadStats, report: _Problems, partial: bool = False
           ) -> Generator[tuple[str, int, Any], None, bool]:
    """Yield the chunk's messages; return False if its records do not parse to the end."""
    pos, end = 0, len(data)
    unpack = _RECORD_HEAD.unpack_from
    while pos + 9 <= end:
        opcode, length = unpack(data, pos)
        if pos + 9 + length > end or opcode not in _KNOWN_OPCODES:
            return partial
        if opcode == Opcode.MESSAGE:
            if length < _MSG_FIXED:
                return False
            yield from _message(data, pos + 9, pos + 9 + length, channels, stats, report)
        elif (opcode in (Opcode.SCHEMA, Opcode.CHANNEL)
              and not _register(opcode, data[pos + 9:pos + 9 + length], channels, topics)):
            return partial
        pos += 9 + length
    return pos == end or partial


def _message(data: bytes, at: int, end: int, channels: dict[int, tuple[str, bool] | None],
             stats: ReadStats, report: _Problems) -> Iterator[tuple[str, int, Any]]:
    """The message whose record body is ``data[at:end]``, if its channel is wanted."""
    channel, _, log_time, _ = _MSG_BODY.unpack_from(data, at)
    target: tuple[str, bool] | Literal[False] | None = channels.get(channel, False)
    if target is False:
        channels[channel] = None  # report an unknown channel once
        report.add(f"Messages on channel {channel}, which no channel record defines, are skipped.")
        return
    if target is None:
        return
    topic, is_json = target
    payload = data[at + _MSG_FIXED:end]
    if is_json:
        try:
            value: Any = json.loads(payload)
        except (ValueError, RecursionError):  # RecursionError: arrays nested thousands deep
            stats.skipped_bytes += len(payload)
            report.add(f"A {topic} message at log time {log_time} is not valid JSON; it is skipped.")
            return
    else:
        value = bytes(payload)
    stats.messages += 1
    yield topic, log_time, value


def _register(opcode: int, body: bytes, channels: dict[int, tuple[str, bool] | None],
              topics: frozenset[str] | None) -> bool:
    """Take a schema (nothing to keep) or channel record; False if it does not parse."""
    try:
        if opcode == Opcode.CHANNEL:
            cid, _ = struct.unpack_from("<HH", body)
            (tlen,) = struct.unpack_from("<I", body, 4)
            topic = body[8:8 + tlen].decode()
            (elen,) = struct.unpack_from("<I", body, 8 + tlen)
            encoding = body[12 + tlen:12 + tlen + elen].decode()
            if 12 + tlen + elen > len(body):
                return False
            channels[cid] = (topic, encoding == "json") if topics is None or topic in topics else None
        else:
            struct.unpack_from("<H", body)
    except (struct.error, UnicodeDecodeError):
        return False
    return True


def iter_frames(source: Path | IO[bytes], stats: ReadStats | None = None) -> Iterator[can.Message]:
    """The ``/can/frames`` messages of a tyrewatch log as python-can messages.

    ``timestamp`` in s (float), ``is_rx`` False for direction "tx"; damage as in
    ``iter_messages``, and a message that is not a valid frame is skipped and reported.
    """
    stats = ReadStats() if stats is None else stats
    bad = 0
    for _, log_time, body in iter_messages(source, (FRAMES_TOPIC,), stats):
        try:
            data = base64.b64decode(body["data"], validate=True)
            msg = can.Message(timestamp=int(body.get("timestamp", log_time)) / 1e9,
                              arbitration_id=int(body["id"]), is_extended_id=bool(body["extended"]),
                              dlc=len(data), data=data, is_rx=body.get("direction") != "tx")
        except (KeyError, TypeError, ValueError, AttributeError, OverflowError, binascii.Error):
            # OverflowError: a timestamp integer too large for a float
            bad += 1
            continue
        yield msg
    if bad:
        stats.problems.append(f"{bad} {FRAMES_TOPIC} messages are not valid frames and were skipped.")


# ------------------------------------------------------------------ simple writer
class McapLog:
    """An MCAP file with JSON topics; chunks are zstd-compressed (the simulator's writer)."""

    def __init__(self, stream: IO[bytes], chunk_size: int = 256 * 1024):
        self._writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="tyrewatch")
        self._channels: dict[str, int] = {}

    def channel(self, topic: str, schema: dict) -> int:
        if topic not in self._channels:
            schema_id = self._writer.register_schema(
                name=schema["title"], encoding="jsonschema", data=json.dumps(schema).encode()
            )
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json", schema_id=schema_id
            )
        return self._channels[topic]

    def write(self, topic: str, schema: dict, log_time_ns: int, body: bytes) -> None:
        self._writer.add_message(self.channel(topic, schema), log_time=log_time_ns,
                                 data=body, publish_time=log_time_ns)

    def write_frame(self, timestamp_ns: int, arbitration_id: int, extended: bool, data: bytes,
                    direction: str = "rx") -> None:
        self.write(FRAMES_TOPIC, FRAME_SCHEMA, timestamp_ns,
                   frame_message(timestamp_ns, arbitration_id, extended, data, direction))

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def finish(self) -> None:
        self._writer.finish()
