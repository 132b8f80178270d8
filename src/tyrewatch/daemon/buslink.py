"""The daemon's connection to the bus: open with back-off, receive on a thread, send.

Reception never blocks the estimator: frames are timestamped by the interface (by the
kernel on socketcan, on arrival) and wait in its receive queue (the socket buffer, asked
for RCVBUF bytes: ~4 s of a full-rate drive where net.core.rmem_max allows it, 278 frames
with Linux's default 212 992 — docs/deploy.md) until the loop drains them, without waiting, at
the start of each cycle. No receive thread: a thread would add a hand-over in which a
frame stamped before a cycle could still be on its way when the cycle starts, and the
loop would then apply it a cycle later than a replay of the log does. Any failure of the interface (bus-off,
``ip link set can0 down``, the interface deleted, a USB adapter unplugged) marks the
link down; the loop keeps running and :meth:`BusLink.poll` reopens it with
exponential back-off.
"""

from __future__ import annotations

import errno
import logging
import socket
import sys
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from tyrewatch.config import BusConfig

try:  # python-can's own frame codec for SocketCAN sockets (see _SocketIO)
    from can.interfaces.socketcan.socketcan import SocketcanBus, build_can_frame, capture_message
except ImportError:  # not on Linux
    SocketcanBus = None  # type: ignore[assignment,misc]

log = logging.getLogger("tyrewatch.bus")

#: SocketCAN error-frame classes (linux/can/error.h), by bit of the error frame's id.
ERROR_CLASSES = {
    0x001: "tx_timeout", 0x002: "lost_arbitration", 0x004: "controller", 0x008: "protocol",
    0x010: "transceiver", 0x020: "no_ack", 0x040: "bus_off", 0x080: "bus_error",
    0x100: "restarted", 0x200: "counters",
}
BACKOFF_MIN = 0.1  # s
RCVBUF = 1 << 20  # bytes; the kernel caps it at net.core.rmem_max
BACKOFF_MAX = 5.0  # s
#: Frames taken from the interface in one cycle at most (a full 1 Mbit/s bus brings ~80
#: per 10 ms): the rest wait for the next cycle rather than stretch this one.
DRAIN_MAX = 2_000
#: linux/socket.h SO_MEMINFO: the socket's memory figures, u32 each; the ninth
#: (SK_MEMINFO_DROPS) counts frames the kernel dropped because the receive buffer was full.
SO_MEMINFO = 55
_MEMINFO_DROPS = 8


def error_classes(msg: can.Message) -> list[str]:
    """The classes an error frame reports."""
    return [name for bit, name in ERROR_CLASSES.items() if msg.arbitration_id & bit] or ["unspecified"]


class BusLink:
    """One CAN channel. ``state`` is "up" or "down"; ``problem`` says why it is down."""

    def __init__(self, bus: BusConfig, *, factory: Callable[..., can.BusABC] = can.Bus) -> None:
        self.config = bus
        self._factory = factory
        self.bus: can.BusABC | None = None
        self.state = "down"
        self.problem: str | None = "not opened yet"
        self.counters: Counter[str] = Counter()
        self.errors: Counter[str] = Counter()  # error frames by class
        self._backoff = BACKOFF_MIN
        self._retry_at = 0.0
        self._io: _SocketIO | None = None
        self._drops_before = 0  # frames the kernel dropped on the sockets closed before this one
        self._drops_now = 0  # ... and on this one, at the last look

    # ------------------------------------------------------------------ open / close
    def open(self, now: float) -> bool:
        """Try to open the bus; on failure schedule the next try (back-off)."""
        kwargs: dict[str, Any] = {"interface": self.config.interface, "channel": self.config.channel}
        if self.config.interface != "virtual":
            kwargs["bitrate"] = self.config.bitrate
        if self.config.interface == "socketcan":
            # Our own frames would come back as input otherwise; error frames are wanted.
            kwargs.update(receive_own_messages=False, ignore_rx_error_frames=False)
        if self.config.interface == "socketcan" and not _link_up(str(self.config.channel)):
            # python-can binds to a downed link without complaint; it would look "up".
            self._down(now, f"cannot open socketcan {self.config.channel}: the interface is down")
            return False
        try:
            self.bus = self._factory(**kwargs)
        except Exception as exc:  # python-can raises OSError, CanError, ValueError… by interface
            self._down(now, f"cannot open {self.config.interface} {self.config.channel}: {_describe(exc)}")
            return False
        sock = getattr(self.bus, "socket", None)
        if sock is not None:
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
            except OSError as exc:
                log.debug("SO_RCVBUF: %s", exc)
        self._io = _SocketIO.wrap(self.bus)
        self.counters["opened"] += 1
        self.state, self.problem = "up", None
        self._backoff = BACKOFF_MIN
        log.info("bus %s %s open", self.config.interface, self.config.channel)
        return True

    def close(self) -> None:
        self.socket_drops()
        self._drops_before += self._drops_now
        self._drops_now = 0
        bus, self.bus = self.bus, None
        self._io = None
        if bus is not None:
            try:
                bus.shutdown()
            except Exception as exc:  # a bus that already vanished may fail to close
                log.debug("bus shutdown: %s", exc)

    def poll(self, now: float) -> str | None:
        """Once per cycle, before :meth:`drain`: reopen when due. Returns "bus up" when
        it did."""
        if self.state == "down" and now >= self._retry_at:
            self.counters["reopen_attempts"] += 1
            if self.open(now):
                return "bus up"
        return None

    def _down(self, now: float, why: str) -> None:
        # Every attempt is reported: the back-off bounds it to one line per BACKOFF_MAX.
        log.warning("%s; retrying in %.1f s", why, self._backoff)
        self.state, self.problem = "down", why
        self.counters["down"] += 1
        self._retry_at = now + self._backoff
        self._backoff = min(self._backoff * 2, BACKOFF_MAX)

    # ------------------------------------------------------------------ traffic
    def drain(self, now: float) -> tuple[list[can.Message], str | None]:
        """Every frame waiting in the interface, oldest first, without blocking; and an
        event sentence if the interface failed ("bus down: …", the link is then down).
        Error frames are counted here by class (and still returned: the decoder counts
        them too)."""
        bus = self.bus
        out: list[can.Message] = []
        if bus is None or self.state != "up":
            return out, None
        recv = self._io.recv if self._io is not None else bus.recv
        try:
            for _ in range(DRAIN_MAX):
                msg = recv(0.0)
                if msg is None:
                    break
                out.append(msg)
            else:
                self.counters["drain_limit"] += 1
        except Exception as exc:  # python-can: CanOperationError with the errno, by interface
            why = f"receive failed: {_describe(exc)}"
            self.close()
            self._down(now, why)
            return self._count(out), f"bus down: {why}"
        return self._count(out), None

    def _count(self, frames: list[can.Message]) -> list[can.Message]:
        for msg in frames:
            # python-can's socketcan marks a frame from any process of this host (MSG_DONTROUTE,
            # e.g. canplayer on the same PC) as not received; our own never come back
            # (receive_own_messages off), so everything drained is received, as in a log.
            msg.is_rx = True
            if msg.is_error_frame:
                for cls in error_classes(msg):
                    self.errors[cls] += 1
        self.counters["rx"] += len(frames)
        return frames

    def socket_drops(self) -> int:
        """Frames the kernel dropped since the first open because the loop had not drained
        the receive buffer in time (``counters["rx_overflow"]``, updated here). One system
        call (SO_MEMINFO): call it once a report, not once a frame. Interfaces without a
        socket report 0 (python-can's virtual bus queue has no bound)."""
        sock = getattr(self.bus, "socket", None)
        if sock is not None:
            try:
                raw = sock.getsockopt(socket.SOL_SOCKET, SO_MEMINFO, 4 * (_MEMINFO_DROPS + 1))
            except OSError:
                raw = b""
            if len(raw) >= 4 * (_MEMINFO_DROPS + 1):
                at = 4 * _MEMINFO_DROPS
                self._drops_now = int.from_bytes(raw[at:at + 4], sys.byteorder)
        total = self._drops_before + self._drops_now
        self.counters["rx_overflow"] = total
        return total

    def send(self, msg: can.Message, now: float) -> bool:
        """Send one frame; False (counted) if it could not be. A send error that means the
        interface is gone marks the link down."""
        bus = self.bus
        if bus is None or self.state != "up":
            self.counters["tx_dropped_down"] += 1
            return False
        try:
            if self._io is not None:
                self._io.send(msg)
            else:
                bus.send(msg)
        except Exception as exc:
            code = getattr(exc, "error_code", None) or getattr(exc, "errno", None)
            self.counters["tx_errors"] += 1
            if code == errno.ENOBUFS or "buffer full" in str(exc):
                # The transmit queue of a bus nobody acknowledges on: not the link's fault.
                self.counters["tx_buffer_full"] += 1
                return False
            if code in (errno.ENETDOWN, errno.ENODEV, errno.ENXIO, errno.EBADF):
                self.close()
                self._down(now, f"send failed: {_describe(exc)}")
            return False
        self.counters["tx"] += 1
        return True


class _SocketIO:
    """One system call a frame on a SocketCAN bus, where python-can's ``recv`` and ``send``
    make two: each asks ``select`` first whether the socket is ready. The socket is made
    non-blocking instead, and python-can's own ``capture_message`` / ``build_can_frame``
    do the rest, so frames, time stamps and errors are exactly its own.

    The loop drains every frame each cycle, so at 600-2 000 frames/s the ``select`` calls
    are a third of reception's cost on a small ECU; in the User-Mode Linux guest of the
    e2e tests, where a system call costs ~150-200 µs, they are ~10 % of its one CPU.
    """

    def __init__(self, bus: Any) -> None:
        self.sock: socket.socket = bus.socket
        self.channel = bus.channel
        self._any_channel = bus.channel == ""
        self.sock.setblocking(False)

    @classmethod
    def wrap(cls, bus: can.BusABC) -> _SocketIO | None:
        if SocketcanBus is None or not isinstance(bus, SocketcanBus) or bus.filters:
            return None  # other interfaces, and software filters python-can applies in recv
        return cls(bus)

    def recv(self, timeout: float = 0.0) -> can.Message | None:
        """The next waiting frame, or None (``timeout`` is always 0: never waits)."""
        try:
            msg = capture_message(self.sock, self._any_channel)
        except can.CanOperationError as exc:
            if exc.error_code in (errno.EAGAIN, errno.EWOULDBLOCK):
                return None
            raise
        if msg is not None and not msg.channel and self.channel:
            msg.channel = self.channel
        return msg

    def send(self, msg: can.Message) -> None:
        """Raises CanOperationError (with the errno) when the frame could not be queued;
        EAGAIN (socket buffer full) is reported as ENOBUFS, the kernel's queue full."""
        data = build_can_frame(msg)
        try:
            if self._any_channel and msg.channel:
                sent = self.sock.sendto(data, (str(msg.channel),))
            else:
                sent = self.sock.send(data)
        except OSError as exc:
            code = errno.ENOBUFS if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK) else exc.errno
            raise can.CanOperationError(f"Failed to transmit: {exc.strerror}", code) from exc
        if sent != len(data):
            raise can.CanOperationError("Transmit buffer full", errno.ENOBUFS)


def _link_up(channel: str) -> bool:
    """Whether a network link is administratively up (IFF_UP); True when it cannot be told
    (no sysfs): then opening decides."""
    try:
        flags = int(Path(f"/sys/class/net/{channel}/flags").read_text(), 16)
    except (OSError, ValueError):
        return True
    return bool(flags & 0x1)


def _describe(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    return text.splitlines()[0]
