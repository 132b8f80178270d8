"""``tyrewatch run`` as a process on a real SocketCAN bus, with can-utils as its peers.

Three daemons, each run once by a module fixture and looked at by several tests, since
a start costs seconds in User-Mode Linux:

* ``drive_run``: canplayer plays a simulated drive onto vcan0 while the daemon estimates
  live under a test NOTIFY_SOCKET; candump records its frames; SIGKILL mid-drive;
* ``contest_run``: the test contests its address on vcan0 (J1939-81); SIGTERM;
* ``outage_run``: its link (one of its own: vcan0 must stay up) goes down and up mid-run;
  SIGTERM.

The same checks on python-can's virtual bus, in one process: tests/daemon/test_run_virtual.py.
"""

from __future__ import annotations

import bisect
import itertools
import math
import os
import re
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import pytest
from mcap.reader import make_reader

from e2e.daemon_run import (
    CANDUMP_ARGS,
    OUR_NAME,
    PERIOD_NS,
    PREFERRED,
    START_TIMEOUT,
    STATUS_PGN,
    Contents,
    Daemon,
    NotifySocket,
    Recording,
    as_logged,
    claim_frame,
    decode_outputs,
    decode_status,
    due_cycle,
    first_divergence,
    is_output,
    late_frames,
    match_sent,
    pgn_of,
    quantum,
    read_log_lines,
    read_replay_csv,
    request_for_claim,
    rerun_on_schedule,
    run_replay,
    slice_candump_log,
    source_of,
    wire_value,
    write_config,
)
from e2e.harness import add_vcan, delete_link, link_exists, set_link_up
from e2e.peers import Frame, Peers, parse_candump_line
from tyrewatch.config import load_config
from tyrewatch.j1939.address_claim import Name
from tyrewatch.j1939.codec import STATES, database
from tyrewatch.names import OUTPUT_NAMES

#: Simulating costs the guest seconds per simulated second; 8 s hold the first lane change
#: (from 4 s on) at ~620 frames/s, the rate docs/testing.md calls the guest's limit.
DRIVE_SECONDS = 8.0
KILL_AFTER = 6.5  # s into the drive: mid-traffic, with most of the lane change estimated
#: EstimateLog's flush policy (flush_seconds): a SIGKILL takes at most this much log time
#: before the cycle in progress.
FLUSH_SECONDS = 1.0
LOG_TIMEOUT = 120.0  # s the kill may wait for the log to catch up (wait_until_logged)
WATCHDOG_SECONDS = 1.0  # the NOTIFY_SOCKET test's WatchdogSec: pings every half of it
#: How long after the log's last cycle's frames its WATCHDOG=1 may come (for the others,
#: the next sending cycle's first frame bounds it): the cycle's DM1, its MCAP records
#: (once a second with a chunk's compression and write) and its status work between the
#: two. Under a ms on a quiet host; 118 and 251 ms seen in guests starved by a busy host.
SEND_SLACK = 0.5
REQUESTER = 0xF9  # J1939's off-board diagnostic-service tool #1
LAT_PGN = database().group("TFE_LAT").pgn


def tolerance(name: str, replayed: float) -> float:
    """How far a bus value may be from replay's for the same estimate: half the field's
    step (the encoder rounds to the nearest one: 10 N, 2 N, 0.01), replay's CSV rounding
    to 7 significant digits, float noise."""
    return quantum(name) / 2 + 5e-7 * abs(replayed) + 1e-9


def assert_every_cycle_computed_or_counted(contents: Contents) -> None:
    """The loop never stops: a cycle missing from /estimate/forces was jumped over after a
    stall, and the ratekeeper counted it (TFE_STATUS's missed_deadlines)."""
    for before, after in contents.skipped_cycles():
        missed_before = max((b["missed_deadlines"] for t, b in contents.status if t <= before), default=0)
        missed_after = min((b["missed_deadlines"] for t, b in contents.status if t >= after), default=None)
        skipped = (after - before) // PERIOD_NS - 1
        assert missed_after is not None and missed_after - missed_before >= skipped, (
            f"{skipped} cycles after {before} neither computed nor counted "
            f"(missed deadlines {missed_before} → {missed_after})")


def outputs_from(address: int, count: int, after: int) -> Callable[[list[Frame]], int | None]:
    """For Recording.wait: the index of the COUNT-th estimate frame from ADDRESS after AFTER."""

    def found(frames: list[Frame]) -> int | None:
        hits = (i for i in range(after + 1, len(frames))
                if is_output(frames[i]) and source_of(frames[i]) == address)
        return next(itertools.islice(hits, count - 1, None), None)

    return found


def logged_at(line: str) -> float | None:
    """The wall-clock time of one of the daemon's stderr lines (asctime: local time, ms)."""
    m = re.match(r"(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d),(\d{3}) ", line)
    return time.mktime(time.strptime(m[1], "%Y-%m-%d %H:%M:%S")) + int(m[2]) / 1e3 if m else None


def by_cycle(frames: list[Frame], contents: Contents) -> dict[int, list[Frame]]:
    """The recorded FRAMES that the daemon's log holds, by the cycle that sent them."""
    out: dict[int, list[Frame]] = {}
    for t, frame in match_sent(frames, contents.sent)[0]:
        out.setdefault(t, []).append(frame)
    return out


def cycles_sent(frames: list[Frame]) -> int:
    """How many cycles sent FRAMES: each sends one TFE_LAT."""
    return sum(pgn_of(f) == LAT_PGN for f in frames)


def assert_carries(bus: dict[str, float | None], values: dict[str, Any], slack: Callable[[str, float], float],
                   where: object) -> None:
    """The decoded BUS estimates are VALUES as the encoder carries them, within SLACK."""
    for name in OUTPUT_NAMES:
        expected = wire_value(name, values[name])
        if expected is None:
            assert bus[name] is None, (where, name, bus[name], values[name])
        else:
            got = bus[name]
            assert got is not None, (where, name, values[name])
            assert abs(got - expected) <= slack(name, expected), (where, name, got, expected)


# --------------------------------------------------------------------------- a drive


@dataclass
class DriveRun:
    frames: list[Frame]  # candump's recording of the daemon's frames, from before it started
    played: list[Frame]  # the drive canplayer played
    notify: NotifySocket
    config: Path
    killed_at: float
    contents: Contents  # the daemon's MCAP after the SIGKILL
    replay: subprocess.CompletedProcess[str]
    replayed: dict[int, dict[str, Any]]  # its tyrewatch replay --csv


def wait_until_logged(daemon: Daemon, chunks: int, timeout: float) -> None:
    """Until the daemon's MCAP has grown by CHUNKS flushes since this was called, at most
    TIMEOUT s (then the log's state and the daemon's stderr are the failure).

    On a quiet host each second of log time is flushed as the next begins; a guest starved
    by a busy CI host (the rest of the suite on the other core) can fall seconds behind,
    and the kill must come after chunks were written for the log to show what a kill
    leaves. The file's size is watched, not its contents: reading it would take the CPU
    the daemon is short of."""
    path = daemon.mcap_file()
    deadline = time.monotonic() + timeout
    size, grown = path.stat().st_size, 0
    while grown < chunks:
        if time.monotonic() > deadline or not daemon.running:
            raise AssertionError(f"the daemon's MCAP grew {grown} times in {timeout:g} s (to {size} bytes); "
                                 f"{daemon.describe()}")
        time.sleep(0.1)
        now = path.stat().st_size
        grown, size = grown + (now > size), now


@pytest.fixture(scope="module")
def drive(simulated: Callable[..., Path]) -> Path:
    return simulated("dlc", "--duration", f"{DRIVE_SECONDS:g}")


@pytest.fixture(scope="module")
def drive_run(drive: Path, vcan: str, sync_channel: str,
              tmp_path_factory: pytest.TempPathFactory) -> DriveRun:
    tmp = tmp_path_factory.mktemp("drive_run")
    peers = Peers(tmp, sync_channel)
    notify = NotifySocket()
    try:
        config = write_config(drive / "vehicle.toml", vcan, tmp / "tyrewatch.toml")
        (tmp / "mcap").mkdir()
        # Only tyrewatch's frames (the kernel filters): candump writing each of the drive's
        # ~620 frames/s as well would take CPU the guest does not have to spare.
        record = Recording(peers.candump(f"{vcan},{PREFERRED:08X}:000000FF", args=CANDUMP_ARGS), vcan)
        daemon = Daemon(peers, config, tmp / "mcap", env={
            "NOTIFY_SOCKET": notify.address, "WATCHDOG_USEC": str(round(WATCHDOG_SECONDS * 1e6))})
        notify.wait_for("READY=1", START_TIMEOUT, daemon)
        player = peers.spawn(["canplayer", "-I", str(drive / "drive.log"), f"{vcan}=can0"])
        time.sleep(KILL_AFTER - 2 * FLUSH_SECONDS)
        assert daemon.running and player.running, (daemon.describe(), player.describe())
        wait_until_logged(daemon, 2, LOG_TIMEOUT)
        killed_at = daemon.kill()
        assert player.process.wait(60) == 0, player.describe()
        frames = list(record.update())
        stderr = daemon.stderr()
    finally:
        notify.close()
        peers.close()
    contents = Contents.read(daemon.mcap_file())
    # Every test of this module reads the log: without records, say why once, with the
    # daemon's own account, rather than six unrelated-looking failures.
    assert contents.forces, (f"the daemon's MCAP holds no estimate ({contents.stats}); "
                             f"{len(frames)} frames from it on the bus; its stderr:\n{stderr}")
    replay = run_replay(daemon.mcap_file(), config, tmp / "replay.csv")
    replayed = read_replay_csv(tmp / "replay.csv") if replay.returncode == 0 else {}
    played = [f for f in map(parse_candump_line, read_log_lines(drive / "drive.log")) if f is not None]
    return DriveRun(frames, played, notify, config, killed_at, contents, replay, replayed)


def test_the_address_claim_is_the_first_frame_tyrewatch_sends(drive_run: DriveRun) -> None:
    frames, contents = drive_run.frames, drive_run.contents
    claim, following = frames[0], frames[1]
    assert claim == claim_frame(PREFERRED)  # 18EEFFA0, its NAME little-endian
    assert following != claim and claim.timestamp is not None and following.timestamp is not None
    # J1939-81: nothing but the claim for 250 ms after it. The daemon counts them from its
    # claiming cycle's instant, not from when the claim left (a shortfall reported as a
    # bug): on the bus they are 250 ms less the claim's delay in its cycle.
    (claim_cycle, logged_claim), (next_cycle, _) = contents.sent[:2]
    assert logged_claim == claim
    assert next_cycle - claim_cycle >= 250_000_000
    claim_delay = claim.timestamp - claim_cycle / 1e9
    assert claim_delay >= 0
    assert following.timestamp - claim.timestamp >= 0.250 - claim_delay - 1e-6


def test_estimate_frames_on_the_bus_are_those_the_daemon_logged(drive_run: DriveRun) -> None:
    """Each frame candump saw is one the daemon logged as sent, in order, and each
    cycle's TFE_* frames carry its /estimate/forces to within half a field's step."""
    contents = drive_run.contents
    cycles = by_cycle(drive_run.frames, contents)
    outputs = {t: [f for f in fs if is_output(f)] for t, fs in cycles.items()}
    complete = {t: fs for t, fs in outputs.items() if len(fs) == 5}
    sent = {t for t, f in contents.sent if is_output(f)}
    # Its 8 MiB receive buffer keeps candump from dropping frames when the guest stalls it.
    assert len(complete) >= 0.95 * len(sent) and len(complete) >= 20, (len(complete), len(sent))
    for t, fs in complete.items():
        # Half a step, and the 12 digits the log keeps of each value.
        assert_carries(decode_outputs(fs), contents.forces[t],
                       lambda name, v: quantum(name) / 2 + 1e-11 * abs(v) + 1e-9, t)
    for t, fs in cycles.items():
        for f in fs:
            if pgn_of(f) == STATUS_PGN:
                assert STATES[decode_status(f)["state"]] == contents.forces[t]["state"], t


def test_estimates_match_replay_of_the_daemons_log(drive_run: DriveRun) -> None:
    """The bus carries the estimates of ``tyrewatch replay`` of the daemon's own MCAP, to
    within ``tolerance``, in every cycle up to the first one that a late frame changed.

    A frame is late when it reached the loop more than APPLY_GUARD_NS after its kernel
    time stamp, so after the cycle replay applies it in (loop.late_frames in /diagnostics;
    the log's order shows which cycle applied each frame): a stalled loop applies it a
    cycle or more later, or jumps over cycles, and from there on the two estimators'
    states differ. With no late frame (the usual case on a quiet host) the comparison
    covers the whole drive. Measured in a guest stalled by a busy host (60 to 2 300 late
    frames, stalls of 0.1-1.3 s): afterwards up to ~1.1 kN (≈100 steps, 2.5-3 % of the
    peak) in the trailer's lateral force, 0.3 kN in the hitch's longitudinal one, under
    0.15 kN in the vertical loads. No fixed tolerance after a stall would mean much, so
    the test re-runs the estimator on the daemon's own schedule instead, which must give
    every cycle's estimate exactly: the late frames are then the whole difference.
    """
    r = drive_run
    assert r.replay.returncode == 0, r.replay.stderr
    contents, replayed = r.contents, r.replayed
    late = late_frames(contents)
    # The APPLY_GUARD_NS wait never applies a frame early, and the daemon's own count of
    # late frames agrees with its log (/diagnostics counts up to its own cycle's frames).
    assert all(t >= due_cycle(f) for t, f in contents.applied)
    for t_diag, body in contents.diagnostics:
        assert body["loop"]["late_frames"] == sum(t <= t_diag for t, _ in late), t_diag
    divergence = first_divergence(contents)
    end = divergence if divergence is not None else math.inf

    compared = valid = 0
    for t, fs in sorted(by_cycle(r.frames, contents).items()):
        outputs = [f for f in fs if is_output(f)]
        if t >= end or t not in replayed or len(outputs) != 5:
            continue
        row = replayed[t]
        assert_carries(decode_outputs(outputs), row, tolerance, t)
        live = contents.forces[t]
        for name in OUTPUT_NAMES:
            assert (live[name] is None) == (row[name] is None), (t, name)
            if live[name] is not None:  # replay's CSV keeps 7 significant digits
                assert abs(live[name] - row[name]) <= 5e-7 * abs(row[name]) + 1e-9, (t, name, live, row)
        assert live["state"] == row["state"], t
        compared += 1
        valid += row["state"] == "valid"
    if divergence is None:
        # Not vacuous, though a guest that starves canplayer delivers the drive in bursts,
        # which both sides see as stale inputs (degraded, no estimates) much of the time.
        assert compared >= 50 and valid >= 10, (compared, valid)

    reran = rerun_on_schedule(load_config(r.config), contents)
    for t in contents.cycles:
        for name in OUTPUT_NAMES:
            assert as_logged(reran[t][name]) == contents.forces[t][name], (t, name, len(late), divergence)


def test_the_log_holds_every_frame_of_the_drive_in_order(drive_run: DriveRun) -> None:
    """Reception never blocks the loop and loses nothing: frames wait in the socket's
    buffer for the next cycle (~280 frames by default: half a second of this drive)."""
    applied = [f for _, f in drive_run.contents.applied]
    assert len(applied) > 100
    loop = drive_run.contents.diagnostics[-1][1].get("loop")
    assert applied == drive_run.played[:len(applied)], f"loop: {loop}"


def test_sigkill_leaves_a_log_that_reads_to_the_last_second_and_replays(drive_run: DriveRun) -> None:
    r = drive_run
    contents = r.contents
    assert contents.stats.truncated  # no footer: the process never closed it
    topics = {"/can/frames", "/inputs", "/estimate/forces", "/estimate/status", "/diagnostics"}
    assert topics <= contents.topics
    # Unflushed data spans less than FLUSH_SECONDS of log time before the cycle in
    # progress: of the cycles that put estimates on the bus, the kill took that many at most.
    # (Counted in cycles, not against the kill's time: a starved guest may not have run
    # the loop for seconds before it.)
    logged, lost = match_sent(r.frames, contents.sent)
    assert logged and cycles_sent(lost) <= FLUSH_SECONDS * 1e9 / PERIOD_NS + 1, (cycles_sent(lost), lost[:3])
    assert contents.cycles[-1] / 1e9 < r.killed_at
    assert_every_cycle_computed_or_counted(contents)
    # tyrewatch replay estimates every cycle from the log's first input frame to its last.
    assert r.replay.returncode == 0, r.replay.stderr
    assert min(r.replayed) == due_cycle(contents.applied[0][1])
    assert max(r.replayed) >= max(f.timestamp or 0 for _, f in contents.applied) * 1e9
    assert len(r.replayed) == (max(r.replayed) - min(r.replayed)) // PERIOD_NS + 1


def test_sd_notify_ready_after_the_claim_and_watchdog_every_half_interval(drive_run: DriveRun) -> None:
    r = drive_run
    contents, notify = r.contents, r.notify
    ready = notify.times("READY=1")
    assert len(ready) == 1
    # READY once the claim's 250 ms are over (its cycle's, as the daemon counts them).
    claim = r.frames[0]
    assert claim.timestamp is not None and ready[0] > claim.timestamp
    assert ready[0] >= contents.sent[0][0] / 1e9 + 0.250
    assert any("address 0xA0 (claimed)" in line for line in notify.lines("STATUS="))

    # Each WATCHDOG=1 comes from the loop, right after a cycle's frames (a ping from
    # anywhere else would not stand for the loop's liveness), at the first cycle half the
    # interval (WATCHDOG_USEC / 2) or more after the last ping's, by the loop's clock;
    # wall-clock gaps are that plus whatever the guest's stalls add.
    half_ns = round(WATCHDOG_SECONDS * 1e9 / 2)
    estimating = sorted({t for t, f in contents.sent if is_output(f)})  # every cycle after the claim's
    cycles = by_cycle(r.frames, contents)
    on_bus = {t: max(f.timestamp or 0.0 for f in fs) for t, fs in cycles.items()}
    first_on_bus = {t: min(f.timestamp or 0.0 for f in fs) for t, fs in cycles.items()}
    sending = sorted(on_bus)
    pings = [p for p in notify.times("WATCHDOG=1") if p > ready[0]]
    cycle = max(t for t in on_bus if on_bus[t] <= pings[0])
    checked = 0
    for ping in pings:
        if ping > on_bus[estimating[-1]]:
            break  # past the log's end
        if cycle in on_bus:  # unless candump missed that cycle's frames
            # After that cycle's frames and before the next sending cycle's: the loop's
            # order, on the kernel's stamps of both (candump's and the notify socket's), so
            # a guest that stalls the daemon between the two cannot make it fail. Usually
            # SEND_SLACK after the frames; 251 ms seen in a guest starved by a busy host.
            later = sending[bisect.bisect_right(sending, cycle)] if cycle < sending[-1] else None
            upper = first_on_bus[later] if later is not None else on_bus[cycle] + SEND_SLACK
            assert on_bus[cycle] <= ping <= upper, (cycle, ping, on_bus[cycle], upper)
            checked += 1
        cycle = next((t for t in estimating if t >= cycle + half_ns), estimating[-1])
    assert checked >= 3


# --------------------------------------------------------------------------- address contest


#: For the contest's steps: given the index of the test's frame, a Recording.wait predicate
#: for the index of the answer to it.
Answer = Callable[[int], Callable[[list[Frame]], int | None]]


@dataclass
class ContestRun:
    frames: list[Frame]  # the whole bus
    marks: dict[str, int]  # step → index in frames of the test's frame, or of the answer
    contents: Contents
    stopped_at: float
    status: int | None
    stop_seconds: float
    summary: Any
    stderr: str


@pytest.fixture(scope="module")
def contest_run(drive: Path, vcan: str, sync_channel: str,
                tmp_path_factory: pytest.TempPathFactory) -> ContestRun:
    tmp = tmp_path_factory.mktemp("contest_run")
    peers = Peers(tmp, sync_channel)
    marks: dict[str, int] = {}
    try:
        config = write_config(drive / "vehicle.toml", vcan, tmp / "tyrewatch.toml")
        (tmp / "mcap").mkdir()
        record = Recording(peers.candump(vcan, args=CANDUMP_ARGS), vcan)
        daemon = Daemon(peers, config, tmp / "mcap")
        record.wait(outputs_from(PREFERRED, 1, -1), "estimates from 0xA0", START_TIMEOUT, daemon)
        with can.Bus(interface="socketcan", channel=vcan) as bus:

            def step(name: str, frame: Frame, answer: Answer) -> None:
                start = len(record.update())
                bus.send(frame.to_message())
                sent = record.wait(lambda _: record.first(lambda f: f == frame, start), name, 10, daemon)
                marks[name] = sent
                marks[f"{name} answer"] = record.wait(answer(sent), f"answer to the {name}", 10, daemon)

            def claim_after(address: int) -> Answer:
                return lambda mark: lambda _: record.first(lambda f: f == claim_frame(address), mark + 1)

            step("request", request_for_claim(REQUESTER), claim_after(PREFERRED))
            step("weaker claim", claim_frame(PREFERRED, Name(identity_number=2)), claim_after(PREFERRED))
            marks["kept"] = record.wait(outputs_from(PREFERRED, 20, marks["weaker claim answer"]),
                                        "estimates from 0xA0 after its defence", 10, daemon)
            step("stronger claim", claim_frame(PREFERRED, Name(identity_number=0)), claim_after(0xA1))
            marks["moved"] = record.wait(outputs_from(0xA1, 20, marks["stronger claim answer"]),
                                         "estimates from 0xA1", 10, daemon)
            step("second request", request_for_claim(REQUESTER), claim_after(0xA1))
        stopped_at = daemon.signal(signal.SIGTERM)
        status, seconds = daemon.wait(30)
        frames = list(record.update())
    finally:
        peers.close()
    with daemon.mcap_file().open("rb") as f:
        summary = make_reader(f).get_summary()
    return ContestRun(frames, marks, Contents.read(daemon.mcap_file()), stopped_at, status, seconds, summary,
                      daemon.stderr())


def test_answers_a_request_for_address_claimed(contest_run: ContestRun) -> None:
    r = contest_run
    # A Request to all (from 0xF9) for PGN 60928: the next claim on the bus is ours.
    assert r.frames[r.marks["request"]] == request_for_claim(REQUESTER)
    assert r.frames[r.marks["request answer"]] == claim_frame(PREFERRED)
    assert r.frames[r.marks["second request answer"]] == claim_frame(0xA1)  # after its move


def test_defends_its_address_against_a_lower_priority_name(contest_run: ContestRun) -> None:
    r = contest_run
    assert Name(identity_number=2) > OUR_NAME  # the higher NAME has the lower priority
    assert r.frames[r.marks["weaker claim answer"]] == claim_frame(PREFERRED)
    # It keeps 0xA0: estimates go on from there and it claims nothing else.
    between = r.frames[r.marks["weaker claim"]:r.marks["stronger claim"]]
    assert {source_of(f) for f in between if is_output(f)} == {PREFERRED}
    ours = [f for f in between if pgn_of(f) == 0xEE00 and f.data == OUR_NAME.encode()]
    assert ours == [claim_frame(PREFERRED)]


def test_yields_to_a_higher_priority_name_and_claims_the_next_free_address(contest_run: ContestRun) -> None:
    r = contest_run
    frames = r.frames
    assert Name(identity_number=0) < OUR_NAME
    moved = r.marks["stronger claim answer"]
    # 0xA1: the first address of the dynamic range (128-247) after the lost one that no
    # other node holds.
    assert frames[moved] == claim_frame(0xA1)
    # From then on nothing from 0xA0 (the winner sends nothing here); nothing from 0xA1 before.
    assert not [f for f in frames[moved + 1:] if source_of(f) == PREFERRED]
    assert not [f for f in frames[:moved] if source_of(f) == 0xA1]
    after = [f for f in frames[moved + 1:] if source_of(f) == 0xA1 and is_output(f)]
    assert len(after) >= 20
    # The 250 ms of J1939-81 again, counted as at start-up (see the first test above).
    sent = r.contents.sent
    claim_at = next(i for i, (_, f) in enumerate(sent) if f == claim_frame(0xA1))
    first_out = next(i for i in range(claim_at, len(sent)) if is_output(sent[i][1]))
    assert source_of(sent[first_out][1]) == 0xA1
    assert sent[first_out][0] - sent[claim_at][0] >= 250_000_000
    claim, first = frames[moved].timestamp, after[0].timestamp
    assert claim is not None and first is not None
    assert first - claim >= 0.250 - (claim - sent[claim_at][0] / 1e9) - 1e-6


def test_sigterm_exits_0_within_2_s_and_closes_the_log(contest_run: ContestRun) -> None:
    r = contest_run
    assert r.status == 0, r.stderr
    assert r.stop_seconds < 2.0
    assert r.summary is not None and r.summary.statistics is not None  # summary and index written
    assert r.summary.statistics.message_count == r.contents.stats.messages
    assert not r.contents.stats.truncated and r.contents.stats.skipped_bytes == 0
    # Logged to the end: every frame it put on the bus is in the log.
    test_frames = {r.marks["weaker claim"], r.marks["stronger claim"]}
    ours = [f for i, f in enumerate(r.frames) if source_of(f) in (PREFERRED, 0xA1) and i not in test_frames]
    logged, lost = match_sent(ours, r.contents.sent)
    assert not lost and len(logged) == len(ours)
    assert r.contents.cycles[-1] / 1e9 < r.stopped_at + 2.0
    assert "MCAP closed" in r.stderr


# --------------------------------------------------------------------------- link outage


@dataclass
class OutageRun:
    frames: list[Frame]  # the daemon's frames on its link
    down_at: float
    up_at: float
    snapshot: Contents  # the MCAP just before the link went down
    contents: Contents  # the MCAP after SIGTERM
    status: int | None
    stop_seconds: float
    stderr: str


@pytest.fixture(scope="module")
def outage_run(drive: Path, sync_channel: str, tmp_path_factory: pytest.TempPathFactory) -> OutageRun:
    link = f"tw{os.getpid() % 100000}o1"  # as conftest's new_link_name, with a kind of its own
    tmp = tmp_path_factory.mktemp("outage_run")
    add_vcan(link)
    peers = Peers(tmp, sync_channel)
    try:
        config = write_config(drive / "vehicle.toml", link, tmp / "tyrewatch.toml")
        (tmp / "mcap").mkdir()
        lines = read_log_lines(drive / "drive.log")
        slice_candump_log(lines, tmp / "before.log", 0.0, 2.0)
        slice_candump_log(lines, tmp / "after.log", 2.0, 4.0)
        # -D, or candump would quit when the link goes down.
        only_ours = f"{link},{PREFERRED:08X}:000000FF"
        record = Recording(peers.candump(only_ours, args=["-D", *CANDUMP_ARGS]), link)
        daemon = Daemon(peers, config, tmp / "mcap")
        record.wait(outputs_from(PREFERRED, 1, -1), "estimates from 0xA0", START_TIMEOUT, daemon)
        peers.canplayer(tmp / "before.log", f"{link}=can0")
        time.sleep(FLUSH_SECONDS + 0.2)  # the log flushes what the drive's first part brought
        snapshot = Contents.read(daemon.mcap_file())

        down_at = time.time()
        set_link_up(link, False)
        deadline = time.monotonic() + 10
        while not re.search(r"(receive|send) failed", daemon.stderr()) and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(1.5)  # down long enough for a few of the daemon's retries
        up_at = time.time()
        set_link_up(link, True)
        back = record.wait(lambda fs: next((i for i, f in enumerate(fs) if (f.timestamp or 0) > up_at), None),
                           "frames after the outage", 15, daemon)
        record.wait(outputs_from(PREFERRED, 20, back), "estimates after the outage", 10, daemon)
        player = peers.spawn(["canplayer", "-I", str(tmp / "after.log"), f"{link}=can0"])
        time.sleep(1.0)  # SIGTERM with the drive's second part on the bus
        daemon.signal(signal.SIGTERM)
        status, seconds = daemon.wait(30)
        player.stop()
        frames = list(record.update())
    finally:
        peers.close()
        if link_exists(link):
            delete_link(link)
    return OutageRun(frames, down_at, up_at, snapshot, Contents.read(daemon.mcap_file()), status, seconds,
                     daemon.stderr())


def test_a_downed_link_is_reported_and_estimates_resume_when_it_is_back(outage_run: OutageRun) -> None:
    r = outage_run
    assert r.status == 0, r.stderr  # it ran through the outage until SIGTERM
    assert r.stop_seconds < 2.0
    lines = r.stderr.splitlines()
    failed = next(i for i, line in enumerate(lines)
                  if re.search(r"(receive|send) failed: .*Network is down", line))
    failed_at = logged_at(lines[failed])
    assert failed_at is not None and failed_at >= r.down_at - 0.002  # asctime truncates to ms
    assert any("up again" in line for line in lines[failed + 1:]), r.stderr
    # Back on the bus it claims its address before anything else, then estimates.
    after = [f for f in r.frames if f.timestamp is not None and f.timestamp > r.up_at]
    assert after[0] == claim_frame(PREFERRED)
    assert sum(map(is_output, after)) >= 20


def test_the_log_keeps_everything_written_before_the_outage(outage_run: OutageRun) -> None:
    r = outage_run
    final, snapshot = r.contents, r.snapshot
    assert not final.stats.truncated and final.stats.skipped_bytes == 0

    def stamped(frames: list[tuple[int, Frame]]) -> list[tuple[int, Frame, float | None]]:
        return [(t, f, f.timestamp) for t, f in frames]  # a Frame's equality leaves out its time

    # What the file held before the link went down is all still there, unchanged.
    assert len(snapshot.applied) > 100  # of the drive's first part
    assert snapshot.cycles and all(final.forces.get(t) == body for t, body in snapshot.forces.items())
    assert stamped(snapshot.applied) == stamped(final.applied)[:len(snapshot.applied)]
    assert stamped(snapshot.sent) == stamped(final.sent)[:len(snapshot.sent)]
    assert snapshot.diagnostics == final.diagnostics[:len(snapshot.diagnostics)]
    # The loop ran on through the outage: each cycle of the run is there or counted missed.
    assert final.cycles[0] < r.down_at * 1e9 and final.cycles[-1] > r.up_at * 1e9
    assert_every_cycle_computed_or_counted(final)
    assert any(r.down_at * 1e9 <= t <= r.up_at * 1e9 for t in final.cycles)
    # and it received and logged the drive's second part, after the outage
    assert any(f.timestamp is not None and f.timestamp > r.up_at for _, f in final.applied)
