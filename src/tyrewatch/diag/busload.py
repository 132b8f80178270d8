"""Bus load: the bits each frame takes on the wire, summed against the bit rate.

A classic CAN frame (ISO 11898-1, CAN 2.0A/B) on the wire is

* the stuffed part: SOF, the arbitration field (11-bit: ID, RTR; 29-bit: ID-A, SRR,
  IDE, ID-B, RTR), the control field (11-bit: IDE, r0, DLC; 29-bit: r1, r0, DLC), the
  data (none for a remote frame, whatever its DLC) and the 15-bit CRC — 34 + 8n bits
  for an 11-bit identifier, 54 + 8n for a 29-bit one;
* plus the bits that are never stuffed: CRC delimiter, ACK slot and delimiter, 7 bits
  of end of frame and the 3-bit intermission before the next frame can start — 13.

After five equal bits of the stuffed part the transmitter inserts one of the opposite
value, which itself starts the next run. :func:`exact_bits` builds the frame's bits,
computes the real CRC-15 (polynomial 0x4599) over SOF..data, and counts the stuff bits
that this very frame needs; :func:`worst_case_bits` is the bound every bus-load tool
quotes, ⌊(g + 8n − 1) / 4⌋ stuff bits (a 29-bit 8-byte frame: 160 bits, an 11-bit one:
135). ``tyrewatch diag`` reports the exact load and the worst case beside it.

Not counted: error frames (SocketCAN reports controller events as error frames, which
are not all bits on the wire, and an error flag's length depends on who saw what) and
CAN FD frames (their data phase runs at a bit rate the config does not give); the report
says how many of each there were.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from dataclasses import dataclass
from functools import lru_cache

import can

CRC15_POLY = 0x4599
TAIL_BITS = 13  # CRC delimiter 1, ACK 2, EOF 7, intermission 3: fixed form, never stuffed
STUFF_RUN = 5
HEADER_BITS = {False: 19, True: 39}  # SOF to the end of DLC; keyed by "29-bit identifier"


def _crc_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 7
        for _ in range(8):
            crc = ((crc << 1) ^ CRC15_POLY if crc & 0x4000 else crc << 1) & 0x7FFF
        table.append(crc)
    return tuple(table)


_CRC_TABLE = _crc_table()


def crc15(value: int, nbits: int) -> int:
    """The CAN CRC-15 of the ``nbits`` bits of ``value``, most significant first.

    Byte at a time: the register starts at 0, and leading zero bits leave a zero register
    as it is, so the bits are padded in front to whole bytes."""
    crc = 0
    table = _CRC_TABLE
    for byte in value.to_bytes((nbits + 7) // 8, "big"):
        crc = ((crc << 8) & 0x7FFF) ^ table[((crc >> 7) ^ byte) & 0xFF]
    return crc


_RUNS = re.compile(r"0+|1+")


def stuff_bits(value: int, nbits: int) -> int:
    """How many stuff bits the ``nbits`` bits of ``value`` (most significant first) need.

    Run by run: a run of L equal bits, preceded by a stuff bit of its own value (c = 1,
    the stuff bit that ended the run before), gets (c + L) // 5 stuff bits, and passes one
    on to the next run when the last of them falls at its end."""
    count = 0
    carry = 0
    for run in _RUNS.finditer(format(value, f"0{nbits}b")):
        n = carry + run.end() - run.start()
        count += n // STUFF_RUN
        carry = 1 if n % STUFF_RUN == 0 else 0
    return count


def frame_fields(can_id: int, extended: bool, remote: bool, dlc: int, data: bytes) -> tuple[int, int]:
    """(value, bit count) of SOF..data of a classic frame, SOF the most significant bit."""
    rtr = 1 if remote else 0
    if extended:
        # SOF 0, ID-A (11), SRR 1, IDE 1, ID-B (18), RTR, r1 0, r0 0, DLC (4)
        v = (can_id >> 18) & 0x7FF
        v = (v << 2) | 0b11
        v = (v << 18) | (can_id & 0x3FFFF)
        v = (v << 3) | (rtr << 2)
    else:
        # SOF 0, ID (11), RTR, IDE 0, r0 0, DLC (4)
        v = can_id & 0x7FF
        v = (v << 3) | (rtr << 2)
    v = (v << 4) | (dlc & 0xF)
    n = HEADER_BITS[extended]
    if not remote and data:
        v = (v << 8 * len(data)) | int.from_bytes(data, "big")
        n += 8 * len(data)
    return v, n


@lru_cache(maxsize=1 << 16)
def _exact(can_id: int, extended: bool, remote: bool, dlc: int, data: bytes) -> int:
    v, n = frame_fields(can_id, extended, remote, dlc, data)
    v = (v << 15) | crc15(v, n)
    n += 15
    return n + stuff_bits(v, n) + TAIL_BITS


def _payload(msg: can.Message) -> tuple[int, bytes]:
    data = b"" if msg.is_remote_frame else bytes(msg.data[:8])
    dlc = msg.dlc if msg.is_remote_frame else len(data)
    return dlc, data


def exact_bits(msg: can.Message) -> int:
    """Bits ``msg`` (a classic data or remote frame) took on the wire, its own stuffing
    included."""
    dlc, data = _payload(msg)
    return _exact(msg.arbitration_id, bool(msg.is_extended_id), bool(msg.is_remote_frame), dlc, data)


def worst_case_bits(msg: can.Message) -> int:
    """The most bits a frame of this format and data length can take."""
    _, data = _payload(msg)
    g = HEADER_BITS[bool(msg.is_extended_id)] + 15
    stuffed = g + 8 * len(data)
    return stuffed + TAIL_BITS + (stuffed - 1) // 4


@dataclass(frozen=True)
class LoadFigures:
    """Bus load over a span of ``seconds``. ``percent`` from the exact bits, ``worst_case_percent``
    from the worst-case bound; ``per_second_*`` over the whole seconds of the span (None when it
    is shorter than one); None throughout when the span is empty."""

    bitrate: int
    seconds: float
    frames: int
    bits: int
    worst_case_bits: int
    percent: float | None
    worst_case_percent: float | None
    frames_per_second: float | None
    per_second_min: float | None
    per_second_mean: float | None
    per_second_max: float | None
    error_frames: int
    fd_frames: int


class BusLoad:
    """Adds up the frames of one bus. ``start``: the time (s, the frames' clock) the span
    begins; the first frame's time when not given."""

    def __init__(self, bitrate: int, start: float | None = None) -> None:
        if bitrate <= 0:
            raise ValueError(f"bit rate {bitrate}: must be more than 0")
        self.bitrate = bitrate
        self.start = start
        self.last: float | None = None
        self.frames = 0
        self.bits = 0
        self.worst = 0
        self.error_frames = 0
        self.fd_frames = 0
        self._per_second: Counter[int] = Counter()

    def add(self, msg: can.Message) -> None:
        t = msg.timestamp
        if not math.isfinite(t):
            return
        if self.start is None:
            self.start = t
        self.last = t if self.last is None else max(self.last, t)
        if msg.is_error_frame:
            self.error_frames += 1
            return
        if msg.is_fd:
            self.fd_frames += 1
            return
        bits = exact_bits(msg)
        self.frames += 1
        self.bits += bits
        self.worst += worst_case_bits(msg)
        self._per_second[math.floor(t - self.start)] += bits

    def figures(self, end: float | None = None) -> LoadFigures:
        """The load from ``start`` to ``end`` (default: the last frame)."""
        start = self.start
        stop = end if end is not None else self.last
        seconds = max(stop - start, 0.0) if start is not None and stop is not None else 0.0
        if seconds <= 0.0:
            return LoadFigures(self.bitrate, seconds, self.frames, self.bits, self.worst, None, None, None,
                               None, None, None, self.error_frames, self.fd_frames)
        capacity = self.bitrate * seconds
        whole = math.floor(seconds)
        lo = mean = hi = None
        if whole >= 1:
            # Over the seconds that had frames (the others are 0 %): a damaged timestamp
            # can make the span years long.
            loads = [100.0 * n / self.bitrate for i, n in self._per_second.items() if 0 <= i < whole]
            lo = min(loads) if len(loads) == whole else 0.0
            mean, hi = sum(loads) / whole, max(loads, default=0.0)
        return LoadFigures(self.bitrate, seconds, self.frames, self.bits, self.worst,
                           100.0 * self.bits / capacity, 100.0 * self.worst / capacity,
                           self.frames / seconds, lo, mean, hi, self.error_frames, self.fd_frames)
