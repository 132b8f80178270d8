"""`tyrewatch run` in-process on python-can's virtual bus, with a peer playing a drive.

The end-to-end tests over real SocketCAN (tests/e2e) repeat the important ones with
can-utils as the peer; here the loop's logic is checked quickly and deterministically
enough for every run.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import can
import pytest

from helpers.notifier import RecordingNotifier
from tyrewatch.config import load_config
from tyrewatch.daemon.node import Daemon, Hooks
from tyrewatch.j1939.address_claim import Name
from tyrewatch.j1939.codec import STATES, database, parse_id
from tyrewatch.mcaplog import ReadStats, iter_frames, iter_messages
from tyrewatch.names import OUTPUT_NAMES
from tyrewatch.pipeline import Pipeline, replay_frames

_channels = itertools.count()
TFE_LAT = database().group("TFE_LAT").pgn
AC_ID = 0x18EEFFA0


def bus_config(folder: Path, tmp_path: Path, extra: str = "") -> Path:
    channel = f"tw-run-{next(_channels)}"
    text = (f'[bus]\ninterface = "virtual"\nchannel = "{channel}"\n{extra}\n'
            + (folder / "vehicle.toml").read_text())
    path = tmp_path / "vehicle.toml"
    path.write_text(text)
    return path


def play(frames: list[can.Message], channel: str, seconds: float, stop: threading.Event) -> None:
    """Send ``frames`` at the log's pace from now on, for ``seconds``."""
    with can.Bus(interface="virtual", channel=channel) as bus:
        t0_log, t0 = frames[0].timestamp, time.monotonic()
        for msg in frames:
            due = msg.timestamp - t0_log
            if due > seconds or stop.is_set():
                return
            wait = due - (time.monotonic() - t0)
            if wait > 0:
                time.sleep(wait)
            bus.send(can.Message(arbitration_id=msg.arbitration_id, data=msg.data, is_extended_id=True))


class Run:
    def __init__(self, config: Path, tmp_path: Path, frames: list[can.Message], seconds: float,
                 hooks: Hooks | None = None) -> None:
        self.config = load_config(config)
        self.notifier = RecordingNotifier()
        hooks = hooks or Hooks()
        hooks.notifier = self.notifier
        self.mcap = tmp_path / "mcap"
        self.mcap.mkdir(exist_ok=True)
        self.daemon = Daemon(self.config, mcap_dir=self.mcap, command_line="tyrewatch run (test)",
                             hooks=hooks)
        self.received: list[can.Message] = []
        channel = str(self.config.bus.channel)
        self.listener = can.Bus(interface="virtual", channel=channel)
        self.stop = threading.Event()
        self.status: list[int] = []
        self.thread = threading.Thread(target=lambda: self.status.append(self.daemon.run()))
        self.thread.start()
        time.sleep(0.05)
        self.player = threading.Thread(target=play, args=(frames, channel, seconds, self.stop))
        self.player.start()

    def collect(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msg = self.listener.recv(0.05)
            if msg is not None:
                self.received.append(msg)

    def finish(self) -> float:
        self.stop.set()
        self.player.join()
        t0 = time.monotonic()
        self.daemon.request_stop()
        self.thread.join(5)
        took = time.monotonic() - t0
        self.listener.shutdown()
        return took

    def sent(self) -> Iterator[can.Message]:
        return (m for m in self.received if m.arbitration_id & 0xFF == 0xA0)


@pytest.fixture(scope="module")
def drive(simulated: Callable[..., Path]) -> tuple[Path, list[can.Message]]:
    folder = simulated("dlc")
    return folder, list(can.LogReader(str(folder / "drive.log")))


@pytest.fixture(scope="module")
def live(drive, tmp_path_factory: pytest.TempPathFactory) -> Run:
    folder, frames = drive
    tmp = tmp_path_factory.mktemp("run")
    run = Run(bus_config(folder, tmp), tmp, frames, seconds=4.0)
    run.collect(4.2)
    run.stop_seconds = run.finish()  # type: ignore[attr-defined]
    return run


def test_claims_the_address_before_anything_else(live: Run) -> None:
    sent = list(live.sent())
    assert sent[0].arbitration_id == AC_ID
    assert bytes(sent[0].data) == Name(identity_number=1).encode()
    first_other = next(m for m in sent if m.arbitration_id != AC_ID)
    assert first_other.timestamp - sent[0].timestamp >= 0.25 - 0.005  # J1939-81 wait (virtual bus stamps)


def test_estimates_every_cycle_at_100_hz(live: Run) -> None:
    lat = [m.timestamp for m in live.sent() if parse_id(m.arbitration_id).pgn == TFE_LAT]
    span = lat[-1] - lat[0]
    # Every cycle is computed; a cycle that started after the next deadline (a loaded
    # machine) is caught up and logged but not sent. Sent + late = every cycle, to within
    # the few late cycles before the first frame was sent.
    assert len(lat) + live.daemon.late_cycles == pytest.approx(span * 100 + 1, abs=30)
    assert len(lat) > 0.5 * (span * 100 + 1)
    tfe = [m for m in live.sent() if 0xFF40 <= parse_id(m.arbitration_id).pgn <= 0xFF45]
    assert tfe and all(parse_id(m.arbitration_id).priority == 6 for m in tfe)


def test_dm1_every_second(live: Run) -> None:
    dm1 = [m.timestamp for m in live.sent() if parse_id(m.arbitration_id).pgn == 65226]
    assert len(dm1) >= 3
    gaps = [b - a for a, b in itertools.pairwise(dm1)]
    assert all(abs(g - 1.0) < 0.05 for g in gaps)


def test_sigterm_path_stops_within_two_seconds_and_closes_the_log(live: Run) -> None:
    assert live.status == [0]
    assert live.stop_seconds < 2.0  # type: ignore[attr-defined]
    paths = live.daemon.log.paths
    assert len(paths) == 1 and paths[0].parent == live.mcap
    stats = ReadStats()
    topics = {t for t, _, _ in iter_messages(paths[0], None, stats)}
    assert {"/can/frames", "/inputs", "/estimate/forces", "/estimate/status", "/diagnostics"} <= topics
    assert not stats.truncated and stats.skipped_bytes == 0
    assert live.notifier.sent[0].startswith("STATUS=") or "READY=1" in live.notifier.sent
    assert "READY=1" in live.notifier.sent and live.notifier.sent[-1] == "STOPPING=1"
    assert live.notifier.sent.count("WATCHDOG=1") >= 6  # every 0.5 s for WatchdogSec=1 s


def test_the_log_replays_to_the_live_estimates(live: Run) -> None:
    """What the truck computed live is what replay of its own log computes, but for the
    frames that were stamped before a cycle's instant and reached the loop only after it
    (stamped at reception, queued by the receive thread a moment later): live applies them
    one cycle late, replay on time. The daemon waits ``APPLY_GUARD_NS`` for such frames;
    only one later than that makes the two differ."""
    path = live.daemon.log.paths[0]
    live_forces = {t: body for topic, t, body in iter_messages(path, ["/estimate/forces"], ReadStats())}
    pipeline = Pipeline(live.config, transmit=False)
    replayed = dict(replay_frames(iter_frames(path, ReadStats()), pipeline))
    common = sorted(set(live_forces) & set(replayed))
    assert len(common) > 300
    assert all(b - a == 10_000_000 for a, b in itertools.pairwise(sorted(live_forces)))  # no cycle lost
    diffs: dict[str, list[float]] = {name: [0.0, 0, 0.0] for name in OUTPUT_NAMES}
    same_state = valid = 0
    for t in common[:-1]:
        live_state, replay_state = live_forces[t]["state"], STATES[int(replayed[t].state)]
        same_state += live_state == replay_state
        if live_state != "valid" or replay_state != "valid":
            continue
        valid += 1
        for name in OUTPUT_NAMES:
            a, b = live_forces[t][name], replayed[t].values[name]
            if a is not None and b is not None:
                d = diffs[name]
                d[0] += (a - b) ** 2
                d[1] += 1
                d[2] = max(d[2], abs(b))
    assert valid > 100
    # Frames later than the guard (``late_frames``; in this one-process test the player
    # competes with the daemon for the GIL, a few % of them) shift validity decisions and
    # derivative samples by a cycle. With none, the two are identical
    # (tests/daemon/test_run_clocked.py); here hold them to the same states almost always
    # and to RMS differences of a few % of each force's peak.
    assert same_state >= 0.95 * (len(common) - 1), live.daemon.late_frames
    for name, (sq, n, peak) in diffs.items():
        if n > 50 and peak > 1000.0:
            assert (sq / n) ** 0.5 <= 0.05 * peak, (name, (sq / n) ** 0.5, peak, live.daemon.late_frames)


def test_cpu_affinity_that_cannot_be_applied_is_reported(drive, tmp_path: Path) -> None:
    folder, _ = drive
    config = load_config(bus_config(folder, tmp_path, "\n[daemon]\ncpu_affinity = [1000]\n".replace(
        "\n[daemon]", "")) if False else bus_config(folder, tmp_path))
    text = config.source_text + "\n[daemon]\ncpu_affinity = [1000]\n"
    (tmp_path / "v2.toml").write_text(text)
    daemon = Daemon(load_config(tmp_path / "v2.toml"), hooks=Hooks(notifier=RecordingNotifier()))
    problems = daemon.apply_system_settings()
    assert problems == ["daemon.cpu_affinity [1000]: not applied (Invalid argument)"]
