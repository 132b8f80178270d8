"""``tyrewatch run`` as a separate process on a real bus, for tests/e2e/test_daemon.py.

The daemon is started the way systemd starts it (a process of its own, signals,
``NOTIFY_SOCKET``) and watched only from outside: through candump's recording of the
bus, its MCAP file, its stderr and its sd_notify datagrams.
"""

from __future__ import annotations

import base64
import csv
import math
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import can

from e2e.peers import Candump, Frame, Peer, Peers, parse_candump_line
from tyrewatch.config import Config
from tyrewatch.j1939.address_claim import Name
from tyrewatch.j1939.codec import OUTPUT_GROUPS, STATUS_GROUP, OutputEncoder, SignalDef, database, parse_id
from tyrewatch.mcaplog import ReadStats, iter_messages
from tyrewatch.pipeline import APPLY_GUARD_NS, Pipeline

T = TypeVar("T")

PREFERRED = 0xA0
#: The NAME of the config's default ``bus.name_identity`` (1), the only field a config sets.
OUR_NAME = Name(identity_number=1)
PERIOD_NS = 10_000_000  # the simulated vehicle's estimator runs at the default 100 Hz
OUTPUT_PGNS = {database().group(g).pgn: g for g in OUTPUT_GROUPS}
STATUS_PGN = database().group(STATUS_GROUP).pgn
#: Start-up inside User-Mode Linux: seconds of imports over hostfs (docs/testing.md, up
#: to ~10 s on a busy host) before the claim; a missing claim fails only well beyond that.
START_TIMEOUT = 60.0
#: candump's receive buffer: the default (~280 frames here) overflows when the guest
#: stalls candump for half a second, and a frame candump drops is one no test can check.
CANDUMP_ARGS = ("-r", str(8 << 20))
# Not in Python's socket module (asm-generic/socket.h; SCM_TIMESTAMP is the same number).
SO_TIMESTAMP = 29


def claim_frame(address: int, name: Name = OUR_NAME) -> Frame:
    return Frame(0x18EEFF00 | address, name.encode())


def request_for_claim(source: int, destination: int = 0xFF) -> Frame:
    """A Request (PGN 59904) for Address Claimed (PGN 60928, little-endian: 00 EE 00)."""
    return Frame(0x18EA0000 | destination << 8 | source, bytes([0x00, 0xEE, 0x00]))


def source_of(frame: Frame) -> int:
    return frame.can_id & 0xFF


def pgn_of(frame: Frame) -> int:
    return parse_id(frame.can_id).pgn


def is_output(frame: Frame) -> bool:
    """One of the TFE_LAT … TFE_FZ3 estimate frames."""
    return pgn_of(frame) in OUTPUT_PGNS


def write_config(vehicle: Path, channel: str, out: Path) -> Path:
    """The simulated vehicle's config with a [bus] table for CHANNEL (socketcan)."""
    out.write_text(f'[bus]\ninterface = "socketcan"\nchannel = "{channel}"\n\n' + vehicle.read_text())
    return out


def read_log_lines(log: Path) -> list[str]:
    return [line for line in log.read_text().splitlines() if parse_candump_line(line) is not None]


def slice_candump_log(lines: Sequence[str], out: Path, start: float, end: float) -> list[Frame]:
    """The frames of candump LINES from START to END s after the first, written to OUT
    (for canplayer, which keeps their spacing)."""
    frames = [parse_candump_line(line) for line in lines]
    t0 = frames[0].timestamp if frames[0] is not None else None
    assert t0 is not None
    kept = [(line, f) for line, f in zip(lines, frames, strict=True)
            if f is not None and f.timestamp is not None and start <= f.timestamp - t0 < end]
    out.write_text("".join(f"{line}\n" for line, _ in kept))
    return [f for _, f in kept]


class Recording:
    """What a candump recorded on one channel, read incrementally.

    ``Candump.frames()`` parses the whole file at every call; polled at ~1 000 frames/s
    for tens of seconds that would take the guest's one CPU from the daemon under test.
    This reads only what was appended since the last look.
    """

    def __init__(self, dump: Candump, channel: str) -> None:
        self.dump = dump
        self.channel = channel
        self.frames: list[Frame] = []
        self._offset = 0
        self._partial = b""

    def update(self) -> list[Frame]:
        with self.dump.stdout_path.open("rb") as f:
            f.seek(self._offset)
            chunk = f.read()
        self._offset += len(chunk)
        lines = (self._partial + chunk).split(b"\n")
        self._partial = lines.pop()  # a line candump has not finished writing
        for raw in lines:
            frame = parse_candump_line(raw.decode(errors="replace"))
            if frame is not None and frame.channel == self.channel:
                self.frames.append(frame)
        return self.frames

    def wait(self, predicate: Callable[[list[Frame]], T | None], what: str, timeout: float = 10.0,
             daemon: Daemon | None = None) -> T:
        """PREDICATE's first result that is not None over the frames recorded so far,
        polled; fails naming WHAT after TIMEOUT s, or at once if DAEMON has exited."""
        deadline = time.monotonic() + timeout
        while True:
            found = predicate(self.update())
            if found is not None:
                return found
            if daemon is not None and not daemon.running:
                raise AssertionError(f"tyrewatch exited while waiting for {what}: {daemon.describe()}")
            if time.monotonic() > deadline:
                raise AssertionError(f"no {what} within {timeout} s ({len(self.frames)} frames recorded)"
                                     + (f"; {daemon.describe()}" if daemon is not None else ""))
            time.sleep(0.1)

    def first(self, match: Callable[[Frame], bool], after: int = 0) -> int | None:
        """The index of the first frame from AFTER on that MATCH accepts."""
        return next((i for i in range(after, len(self.frames)) if match(self.frames[i])), None)


class NotifySocket:
    """A service manager's end of sd_notify: a datagram socket in the abstract namespace
    (no path-length limit, nothing left behind). The kernel stamps each datagram as it
    is queued (SO_TIMESTAMP, on candump's clock), so the reading thread's own delays do
    not show in the intervals measured."""

    def __init__(self) -> None:
        self.name = f"tyrewatch-e2e-{os.getpid()}-{id(self):x}"
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMP, 1)
        self.sock.bind("\0" + self.name)
        self.received: list[tuple[float, str]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    @property
    def address(self) -> str:
        return "@" + self.name

    def _read(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.sock], [], [], 0.2)
            if not ready:
                continue
            data, ancillary, _, _ = self.sock.recvmsg(4096, socket.CMSG_SPACE(16))
            stamp = time.time()
            for level, kind, payload in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMP:
                    seconds, micros = struct.unpack("qq", payload[:16])
                    stamp = seconds + micros / 1e6
            self.received.extend((stamp, line) for line in data.decode(errors="replace").split("\n"))

    def times(self, assignment: str) -> list[float]:
        return [t for t, line in list(self.received) if line == assignment]

    def lines(self, prefix: str) -> list[str]:
        return [line for _, line in list(self.received) if line.startswith(prefix)]

    def wait_for(self, assignment: str, timeout: float, daemon: Daemon) -> float:
        deadline = time.monotonic() + timeout
        while not self.times(assignment):
            if not daemon.running or time.monotonic() > deadline:
                raise AssertionError(f"no {assignment} within {timeout} s: {daemon.describe()}")
            time.sleep(0.05)
        return self.times(assignment)[0]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.sock.close()


class Daemon:
    """``tyrewatch run --config CONFIG [--mcap DIR]`` as a managed peer."""

    def __init__(self, peers: Peers, config: Path, mcap: Path | None = None,
                 env: dict[str, str] | None = None, command: Sequence[str] | None = None) -> None:
        # `env` rather than Popen(env=...), which a Peer does not take: `env` execs, so
        # the peer's pid is tyrewatch's and signals sent to it reach the daemon itself.
        # COMMAND replaces the whole command line (it must exec tyrewatch in the end).
        assignments = [f"{k}={v}" for k, v in (env or {}).items()]
        argv = list(command) if command is not None else [
            *(["env", *assignments] if assignments else []), sys.executable, "-m", "tyrewatch", "run",
            "--config", str(config), *(["--mcap", str(mcap)] if mcap is not None else [])]
        self.mcap = mcap
        self.peer: Peer = peers.spawn(argv, name="tyrewatch")

    @property
    def running(self) -> bool:
        return self.peer.running

    def stderr(self) -> str:
        return self.peer.stderr()

    def describe(self) -> str:
        return self.peer.describe()

    def signal(self, number: int) -> float:
        """Send signal NUMBER; the wall-clock time it was sent."""
        at = time.time()
        self.peer.process.send_signal(number)
        return at

    def wait(self, timeout: float) -> tuple[int | None, float]:
        """(exit status, or None if still running after TIMEOUT s; seconds waited)."""
        start = time.monotonic()
        try:
            status: int | None = self.peer.process.wait(timeout)
        except subprocess.TimeoutExpired:
            status = None
        return status, time.monotonic() - start

    def kill(self) -> float:
        """SIGKILL, and wait for the end; the wall-clock time it was sent."""
        at = self.signal(signal.SIGKILL)
        self.peer.process.wait(30)
        return at

    def mcap_file(self) -> Path:
        assert self.mcap is not None
        files = sorted(self.mcap.glob("*.mcap"))
        assert len(files) == 1, files  # one segment: no SIGHUP, no segment_seconds
        return files[0]


@dataclass
class Contents:
    """An MCAP log of ``tyrewatch run``, read in file order.

    The daemon writes each frame it applies as it applies it, before the cycle's
    /estimate/forces, so the order tells which cycle applied which frame.
    """

    stats: ReadStats
    forces: dict[int, dict[str, Any]] = field(default_factory=dict)  # cycle ns → body
    diagnostics: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    status: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    sent: list[tuple[int, Frame]] = field(default_factory=list)  # (cycle ns, frame)
    applied: list[tuple[int, Frame]] = field(default_factory=list)  # (cycle ns, frame stamped)
    topics: set[str] = field(default_factory=set)
    cycles: list[int] = field(default_factory=list)  # every cycle logged, in order

    @classmethod
    def read(cls, path: Path) -> Contents:
        out = cls(ReadStats())
        waiting: list[Frame] = []
        for topic, t, body in iter_messages(path, None, out.stats):
            out.topics.add(topic)
            if topic == "/can/frames":
                frame = Frame(body["id"], base64.b64decode(body["data"]), body["extended"],
                              timestamp=body["timestamp"] / 1e9)
                if body["direction"] == "tx":
                    out.sent.append((t, frame))
                else:
                    waiting.append(frame)
            elif topic == "/estimate/forces":
                out.forces[t] = body
                out.applied += [(t, f) for f in waiting]
                waiting = []
            elif topic == "/diagnostics":
                out.diagnostics.append((t, body))
            elif topic == "/estimate/status":
                out.status.append((t, body))
        out.cycles = sorted(out.forces)
        return out

    def skipped_cycles(self) -> list[tuple[int, int]]:
        """(last cycle before, first cycle after) of every span the loop jumped over."""
        return [(a, b) for a, b in zip(self.cycles, self.cycles[1:], strict=False) if b - a != PERIOD_NS]


def due_cycle(frame: Frame) -> int:
    """The cycle replay applies FRAME in: the first whose instant is APPLY_GUARD_NS or
    more after the frame's (microsecond) time stamp."""
    assert frame.timestamp is not None
    stamp = round(frame.timestamp * 1e6) * 1000
    return -(-(stamp + APPLY_GUARD_NS) // PERIOD_NS) * PERIOD_NS


def late_frames(contents: Contents) -> list[tuple[int, Frame]]:
    """(cycle applied in, frame) of the frames the daemon applied after their due cycle."""
    return [(t, f) for t, f in contents.applied if t > due_cycle(f)]


def first_divergence(contents: Contents) -> int | None:
    """The first cycle whose inputs differ from what replay of the log gives it: where a
    frame was applied late, or the loop jumped over cycles with inputs arriving."""
    first_input = min((t for t, _ in contents.applied), default=None)
    candidates = [due_cycle(f) for _, f in late_frames(contents)]
    candidates += [b for a, b in contents.skipped_cycles() if first_input is not None and b >= first_input]
    return min(candidates, default=None)


def rerun_on_schedule(config: Config, contents: Contents) -> dict[int, dict[str, float | None]]:
    """The estimator over the log's frames, each applied in the cycle the daemon applied
    it in, for the cycles the daemon computed: what the daemon must have computed if its
    estimates depend on nothing but its inputs and its timing."""
    pipeline = Pipeline(config, transmit=False)
    by_cycle: dict[int, list[Frame]] = {}
    for t, frame in contents.applied:
        by_cycle.setdefault(t, []).append(frame)
    out: dict[int, dict[str, float | None]] = {}
    for t in contents.cycles:
        for f in by_cycle.get(t, []):
            assert f.timestamp is not None
            pipeline.receive(can.Message(timestamp=f.timestamp, arbitration_id=f.can_id,
                                         is_extended_id=f.extended, data=f.data))
        pipeline.cycle(t)
        assert pipeline.estimate is not None
        out[t] = dict(pipeline.estimate.values)
    return out


def as_logged(value: float | None) -> float | None:
    """VALUE as the MCAP log writes it (%.12g; NaN and None as null)."""
    if value is None or not math.isfinite(value):
        return None
    return float(f"{value:.12g}")


def match_sent(recorded: Sequence[Frame], sent: Sequence[tuple[int, Frame]]
               ) -> tuple[list[tuple[int, Frame]], list[Frame]]:
    """The RECORDED frames found, in order, among those the daemon logged as SENT, each
    with the cycle (ns) that sent it; and the rest, from the first that is not there: what
    it sent after the last cycle its log holds (none, if the log was closed). A logged
    frame that candump did not record is skipped over."""
    out: list[tuple[int, Frame]] = []
    j = 0
    for i, frame in enumerate(recorded):
        k = j
        while k < len(sent) and sent[k][1] != frame:
            k += 1
        if k == len(sent):
            return out, list(recorded[i:])
        out.append((sent[k][0], frame))
        j = k + 1
    return out, []


def decode_outputs(frames: Iterable[Frame]) -> dict[str, float | None]:
    """The estimates in TFE_LAT … TFE_FZ3 frames (database scaling); None = not available
    (a raw value above the field's maximum: the J1939 error and n/a codes)."""
    db = database()
    out: dict[str, float | None] = {}
    for frame in frames:
        word = int.from_bytes(frame.data, "little")
        for sig in db.by_pgn[pgn_of(frame)].signals:
            if sig.name != "Reserved":
                raw = word >> sig.start & ((1 << sig.length) - 1)
                out[sig.name] = None if raw > sig.raw_max else raw * sig.scale + sig.offset
    return out


def decode_status(frame: Frame) -> dict[str, int]:
    word = int.from_bytes(frame.data, "little")
    return {s.name: word >> s.start & ((1 << s.length) - 1) for s in database().by_pgn[STATUS_PGN].signals}


#: Each estimate's field in the TFE_* frames, by name.
SIGNALS: dict[str, SignalDef] = {s.name: s for g in OUTPUT_GROUPS for s in database().group(g).signals
                                 if s.name != "Reserved"}


def quantum(name: str) -> float:
    """The resolution of estimate NAME on the bus (10 N, 2 N or 0.01)."""
    return SIGNALS[name].scale


def wire_value(name: str, value: float | None) -> float | None:
    """VALUE as the encoder can carry it: None (n/a) when missing, not finite or outside
    the field's range."""
    sig = SIGNALS[name]
    return None if OutputEncoder.raw_value(sig, value) > sig.raw_max else value


def read_replay_csv(path: Path) -> dict[int, dict[str, float | str | None]]:
    """``tyrewatch replay --csv`` rows by cycle time (ns): estimates (None: not valid), state."""
    with path.open(newline="") as f:
        return {int(row["time_ns"]): {k: (v if k == "state" else float(v) if v else None)
                                      for k, v in row.items() if k != "time_ns"}
                for row in csv.DictReader(f)}


def run_replay(log: Path, config: Path, csv_out: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tyrewatch", "replay", str(log), "--config", str(config),
         "--csv", str(csv_out), "--quiet"],
        capture_output=True, text=True, timeout=300,
    )
