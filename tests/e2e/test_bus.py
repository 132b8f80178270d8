"""The bus itself: the kernel's CAN stack, python-can's socketcan interface and can-utils
agree with each other, and the ways a link fails look the way docs/testing.md says (the
daemon's bus-fault handling is built on those errors)."""

from __future__ import annotations

import errno
import itertools
import socket
import subprocess
import threading
import time
from pathlib import Path

import can
import pytest

from e2e.harness import add_vcan, delete_link, set_link_up
from e2e.peers import Frame, Peers, write_candump_log

# Not in Python's socket module (linux/can/j1939.h: SOL_CAN_BASE + CAN_J1939).
SOL_CAN_J1939 = 100 + socket.CAN_J1939

# What a J1939 bus carries, plus the edges of the format: 11-bit ids, no data, 8 bytes.
SAMPLE = [
    Frame(0x18F0090B, bytes.fromhex("00112233445566FF")),  # VDC2 from the brake controller
    Frame(0x0CF00400, bytes.fromhex("F07D7D000000F07D")),  # EEC1
    Frame(0x18FEBF0B, bytes.fromhex("0000007D7D7DFFFF")),  # EBC2
    Frame(0x123, bytes.fromhex("DEADBEEF"), extended=False),
    Frame(0x7FF, b"", extended=False),
    Frame(0x000, bytes.fromhex("01"), extended=False),
    Frame(0x1FFFFFFF, bytes.fromhex("0102030405060708")),
    Frame(0x00000000, b""),
]


def test_canplayer_replay_is_recorded_by_candump_frame_for_frame(
    peers: Peers, vcan: str, tmp_path: Path
) -> None:
    # 200 frames 2 ms apart, logged as if from "can0": canplayer maps that onto vcan.
    played = [
        Frame(f.can_id, bytes((b + i) & 0xFF for b in f.data), f.extended) for i in range(25) for f in SAMPLE
    ]
    log = tmp_path / "drive.log"
    gap = 0.002
    write_candump_log(log, played, start=1_700_000_000.0, gap=gap, channel="can0")
    dump = peers.candump(vcan)

    started = time.time()
    peers.canplayer(log, f"{vcan}=can0")
    recorded = dump.wait_for(len(played))

    assert recorded == played  # ids, formats, bytes and order
    assert {f.channel for f in recorded} == {vcan}
    # canplayer keeps the log's pace (replay tests rely on it): the last frame goes out
    # no sooner than the log's length after canplayer started. A busy guest can make it
    # later, and a late first frame shortens the first-to-last span, so only this holds.
    assert recorded[-1].timestamp >= started + gap * (len(played) - 1) - 0.001  # type: ignore[operator]
    assert len(dump.frames()) == len(played)  # nothing extra turned up


def test_cansend_reaches_python_can_with_kernel_timestamps(peers: Peers, bus: can.BusABC, vcan: str) -> None:
    # A process per frame is slow in User-Mode Linux: one of each kind is enough.
    for frame in (SAMPLE[0], SAMPLE[3], SAMPLE[4]):
        before = time.time()
        peers.cansend(vcan, frame)
        msg = bus.recv(timeout=10)
        after = time.time()

        assert msg is not None, f"python-can received nothing for {frame.cansend_arg()}"
        assert Frame.from_message(msg) == frame
        assert msg.channel == vcan
        assert msg.dlc == len(frame.data)
        # The kernel stamps the frame on reception, on the same clock as time.time():
        # after cansend was started, before recv returned (1 ms for the clocks' rounding).
        assert before - 0.001 <= msg.timestamp <= after + 0.001


def test_python_can_send_is_seen_by_candump_byte_for_byte(peers: Peers, bus: can.BusABC, vcan: str) -> None:
    dump = peers.candump(vcan)

    for frame in SAMPLE:
        bus.send(frame.to_message())
    recorded = dump.wait_for(len(SAMPLE))

    assert recorded == SAMPLE
    assert [f.data for f in recorded] == [f.data for f in SAMPLE]


def test_second_bus_is_a_separate_bus(peers: Peers, vcan: str, vcan2: str) -> None:
    dump = peers.candump(vcan, vcan2)
    with can.Bus(interface="socketcan", channel=vcan2) as bus2:
        bus2.send(SAMPLE[0].to_message())
        peers.cansend(vcan, SAMPLE[1])

        assert dump.wait_for(1, channel=vcan2) == [SAMPLE[0]]
        assert dump.wait_for(1, channel=vcan) == [SAMPLE[1]]
        assert bus2.recv(timeout=0.2) is None  # a socket does not hear its own frames


def test_python_can_periodic_send_goes_through_the_kernels_bcm(
    peers: Peers, bus: can.BusABC, vcan: str
) -> None:
    """send_periodic on socketcan is a CAN_BCM timer in the kernel: no Python thread sends."""
    dump = peers.candump(vcan)
    task = bus.send_periodic(SAMPLE[0].to_message(), period=0.02)
    try:
        assert isinstance(task, can.interfaces.socketcan.CyclicSendTask)
        recorded = dump.wait_for(10)
    finally:
        task.stop()

    assert set(recorded) == {SAMPLE[0]}
    gaps = sorted(b.timestamp - a.timestamp for a, b in itertools.pairwise(recorded))  # type: ignore[operator]
    # The kernel's timer keeps the 20 ms period. Under User-Mode Linux on a busy host it
    # fires late (a 30 ms median was seen with a load of 5 on two cores), never early.
    assert 0.018 < gaps[len(gaps) // 2] < 0.1


def _send_error(bus: can.BusABC) -> can.CanOperationError:
    with pytest.raises(can.CanOperationError) as caught:
        bus.send(SAMPLE[0].to_message())
    return caught.value


def _recv_error(bus: can.BusABC) -> can.CanOperationError:
    with pytest.raises(can.CanOperationError) as caught:
        bus.recv(timeout=1)
    return caught.value


def _assert_errno(error: can.CanOperationError, code: int) -> None:
    # python-can wraps the socket's OSError: `except OSError` does not catch it.
    assert not isinstance(error, OSError)
    assert error.error_code == code, error
    assert isinstance(error.__cause__, OSError)
    assert error.__cause__.errno == code


def test_link_down_fails_send_with_enetdown_and_up_recovers(peers: Peers, scratch_vcan: str) -> None:
    plain_dump = peers.candump(scratch_vcan)
    lasting_dump = peers.candump(scratch_vcan, args=["-D"])
    with (
        can.Bus(interface="socketcan", channel=scratch_vcan) as tx,
        can.Bus(interface="socketcan", channel=scratch_vcan) as rx,
    ):
        tx.send(SAMPLE[0].to_message())
        assert rx.recv(timeout=5) is not None

        set_link_up(scratch_vcan, False)

        _assert_errno(_send_error(tx), errno.ENETDOWN)
        _assert_errno(_send_error(tx), errno.ENETDOWN)  # every send, while down
        # The receiving socket is told once, then just hears nothing.
        _assert_errno(_recv_error(rx), errno.ENETDOWN)
        assert rx.recv(timeout=0.2) is None
        # Opening a Bus on a down link works, and its socket is told at bind time.
        late = can.Bus(interface="socketcan", channel=scratch_vcan)

        set_link_up(scratch_vcan, True)

        with late:
            # The same Bus objects work again: no reopening needed after down/up.
            tx.send(SAMPLE[1].to_message())
            msg = rx.recv(timeout=5)
            assert msg is not None and Frame.from_message(msg) == SAMPLE[1]
            # The late one reports that pending ENETDOWN first, though the link is up by now.
            _assert_errno(_recv_error(late), errno.ENETDOWN)
            msg = late.recv(timeout=5)
            assert msg is not None and Frame.from_message(msg) == SAMPLE[1]

    # candump quits when a link it records goes down, unless it was given -D.
    assert plain_dump.process.wait(timeout=10) != 0
    assert "Network is down" in plain_dump.stderr()
    assert lasting_dump.running
    assert lasting_dump.wait_for(2) == [SAMPLE[0], SAMPLE[1]]


def test_link_going_down_wakes_a_blocked_recv(scratch_vcan: str) -> None:
    """A recv waiting when the link goes down ends at once with ENETDOWN, not at its timeout."""
    caught: list[BaseException] = []
    with can.Bus(interface="socketcan", channel=scratch_vcan) as rx:

        def wait() -> None:
            try:
                rx.recv(timeout=20)
            except BaseException as error:  # handed to the test's thread below
                caught.append(error)

        waiter = threading.Thread(target=wait)
        started = time.monotonic()
        waiter.start()
        time.sleep(0.3)
        set_link_up(scratch_vcan, False)
        waiter.join(timeout=30)

    assert not waiter.is_alive()
    assert time.monotonic() - started < 10
    assert len(caught) == 1 and isinstance(caught[0], can.CanOperationError)
    _assert_errno(caught[0], errno.ENETDOWN)


def test_deleted_link_fails_send_with_enxio_and_needs_a_new_bus(scratch_vcan: str) -> None:
    with (
        can.Bus(interface="socketcan", channel=scratch_vcan) as tx,
        can.Bus(interface="socketcan", channel=scratch_vcan) as rx,
    ):
        delete_link(scratch_vcan)

        _assert_errno(_send_error(tx), errno.ENXIO)
        _assert_errno(_recv_error(rx), errno.ENODEV)
        assert rx.recv(timeout=0.2) is None

        # Opening a Bus on a missing link raises a bare OSError, not a CanError.
        with pytest.raises(OSError) as missing:
            can.Bus(interface="socketcan", channel=scratch_vcan)
        assert missing.value.errno == errno.ENODEV

        # A link of the same name again: the old sockets stay bound to the old one.
        add_vcan(scratch_vcan)
        _assert_errno(_send_error(tx), errno.ENXIO)
        with can.Bus(interface="socketcan", channel=scratch_vcan) as fresh:
            fresh.send(SAMPLE[2].to_message())
            assert rx.recv(timeout=0.3) is None
            with can.Bus(interface="socketcan", channel=scratch_vcan) as fresh_rx:
                fresh.send(SAMPLE[3].to_message())
                msg = fresh_rx.recv(timeout=5)
                assert msg is not None and Frame.from_message(msg) == SAMPLE[3]


def _j1939_socket(channel: str, address: int, *, promiscuous: bool = False) -> socket.socket:
    sock = socket.socket(socket.AF_CAN, socket.SOCK_DGRAM, socket.CAN_J1939)
    if promiscuous:
        sock.setsockopt(SOL_CAN_J1939, socket.SO_J1939_PROMISC, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_BROADCAST, 1)
    sock.bind((channel, socket.J1939_NO_NAME, socket.J1939_NO_PGN, address))
    sock.settimeout(10)
    return sock


def test_kernel_j1939_stack_sends_and_reassembles_broadcasts(peers: Peers, vcan: str) -> None:
    dump = peers.candump(vcan)
    with (
        _j1939_socket(vcan, 0x80) as sender,
        _j1939_socket(vcan, socket.J1939_NO_ADDR, promiscuous=True) as listener,
    ):
        to_all = (vcan, socket.J1939_NO_NAME, 0xFF40, socket.J1939_NO_ADDR)
        sender.sendto(bytes(range(8)), to_all)
        data, source = listener.recvfrom(1785)
        assert data == bytes(range(8))
        assert source[2:] == (0xFF40, 0x80)  # (pgn, source address)

        # 20 bytes go as a BAM: TP.CM announce, then three TP.DT packets ~50 ms apart.
        sender.sendto(bytes(range(20)), to_all)
        data, source = listener.recvfrom(1785)
        assert data == bytes(range(20))

        recorded = dump.wait_for(1 + 4)
    assert recorded[0] == Frame(0x18FF4080, bytes(range(8)))  # default priority 6
    assert [f.can_id for f in recorded[1:]] == [0x18ECFF80] + [0x18EBFF80] * 3
    # BAM control byte, 20 bytes, 3 packets, 0xFF, then the PGN it carries.
    assert recorded[1].data == bytes([0x20, 20, 0, 3, 0xFF]) + (0xFF40).to_bytes(3, "little")


def test_j1939acd_claims_an_address(peers: Peers, vcan: str) -> None:
    """can-utils' address-claim daemon works here, as a peer for the daemon's own claim."""
    dump = peers.candump(vcan)
    name = 0x1122334455667788
    claimer = peers.spawn(["j1939acd", "-r", "0x80", f"{name:016x}", vcan])

    recorded = dump.wait_for(2, timeout=15)
    assert claimer.running, claimer.describe()
    request, claim = recorded[:2]
    assert request == Frame(0x18EAFFFE, bytes([0x00, 0xEE, 0x00]))  # request for Address Claimed
    assert claim == Frame(0x18EEFF80, name.to_bytes(8, "little"))


def test_buslink_drains_and_sends_what_python_can_would(peers: Peers, vcan: str) -> None:
    """The daemon's link reads and writes the socket itself (one system call a frame,
    buslink._SocketIO): frames, kernel time stamps and flags must be python-can's."""
    from tyrewatch.config import BusConfig
    from tyrewatch.daemon.buslink import BusLink, _SocketIO

    link = BusLink(BusConfig(interface="socketcan", channel=vcan))
    with can.Bus(interface="socketcan", channel=vcan) as reference:
        assert link.open(time.time())
        try:
            assert isinstance(link._io, _SocketIO)  # the fast path is the one under test
            assert link.drain(time.time()) == ([], None)  # nothing waiting: no wait, no error
            dump = peers.candump(vcan)
            for frame in SAMPLE:
                peers.cansend(vcan, frame)
            expected = [reference.recv(timeout=10) for _ in SAMPLE]
            got, event = link.drain(time.time())
            assert event is None
            assert [Frame.from_message(m) for m in got] == SAMPLE
            def attributes(m: can.Message | None) -> tuple[object, ...]:
                assert m is not None
                return m.timestamp, m.channel, m.dlc, m.is_extended_id, m.is_error_frame, m.is_fd

            assert [attributes(m) for m in got] == [attributes(m) for m in expected]
            assert all(m.is_rx for m in got) and link.counters["rx"] == len(SAMPLE)
            # Sent: byte for byte on the bus, counted; the other socket hears them too.
            assert all(link.send(f.to_message(), time.time()) for f in SAMPLE)
            assert dump.wait_for(2 * len(SAMPLE))[len(SAMPLE):] == SAMPLE
            assert link.counters["tx"] == len(SAMPLE) and link.counters["tx_errors"] == 0
        finally:
            link.close()


def test_buslink_marks_the_link_down_on_enetdown_and_reopens(scratch_vcan: str) -> None:
    from tyrewatch.config import BusConfig
    from tyrewatch.daemon.buslink import BusLink

    link = BusLink(BusConfig(interface="socketcan", channel=scratch_vcan))
    assert link.open(time.time())
    try:
        set_link_up(scratch_vcan, False)
        # The send fails with ENETDOWN: the link goes down, the frame is counted as an error.
        assert not link.send(SAMPLE[0].to_message(), time.time())
        assert link.state == "down" and "send failed" in (link.problem or "")
        assert link.counters["tx_errors"] == 1
        assert link.drain(time.time()) == ([], None)  # down: nothing, no new event
        set_link_up(scratch_vcan, True)
        assert link.poll(time.time() + 10) == "bus up" and link.state == "up"
        with can.Bus(interface="socketcan", channel=scratch_vcan) as other:
            assert link.send(SAMPLE[1].to_message(), time.time())
            msg = other.recv(timeout=5)
            assert msg is not None and Frame.from_message(msg) == SAMPLE[1]
    finally:
        link.close()


def test_buslink_counts_frames_the_kernel_dropped_for_a_full_buffer(peers: Peers, scratch_vcan: str) -> None:
    """A loop that does not drain in time loses frames in the kernel; the link reports
    how many (SK_MEMINFO_DROPS): what it drained and what it reports dropped add up to
    what was sent."""
    from tyrewatch.config import BusConfig
    from tyrewatch.daemon.buslink import BusLink

    sent = 3000  # ~4 ms of work for cangen; far more than the guest's buffer holds
    link = BusLink(BusConfig(interface="socketcan", channel=scratch_vcan))
    assert link.open(time.time())
    try:
        assert link.socket_drops() == 0
        # A small buffer, so that the burst overflows it whatever rmem_max allows.
        assert link.bus is not None
        link.bus.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        subprocess.run(["cangen", scratch_vcan, "-g", "0", "-n", str(sent), "-e", "-L", "8"], check=True,
                       timeout=60)
        drained = 0
        while True:
            got, event = link.drain(time.time())
            assert event is None
            if not got:
                break
            drained += len(got)
        dropped = link.socket_drops()
        assert dropped > 0 and drained > 0
        assert drained + dropped == sent
        assert link.counters["rx_overflow"] == dropped and link.counters["rx"] == drained
        # Kept across a reopen (the count is the link's, not one socket's).
        link.close()
        assert link.open(time.time()) and link.socket_drops() == dropped
    finally:
        link.close()
