"""The daemon's loop on a simulated clock and a scripted bus: exact, fast and repeatable.

The real-time behaviour on a real clock is in test_run_virtual.py (python-can's virtual
bus) and tests/e2e (SocketCAN with can-utils peers); here the clock only moves when the
loop sleeps, and every frame stamped before a cycle is in the loop's queue when it
wakes, so what the daemon does is a function of the recording alone.
"""

from __future__ import annotations

import errno
import itertools
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import IO, Any

import can
import pytest

from helpers.notifier import RecordingNotifier
from tyrewatch import faults
from tyrewatch.config import load_config
from tyrewatch.daemon.node import Daemon, Hooks
from tyrewatch.diag.dm1 import decode_dm1
from tyrewatch.j1939.address_claim import Name
from tyrewatch.j1939.codec import STATES, database, parse_id
from tyrewatch.mcaplog import EstimateLog, ReadStats, iter_frames, iter_messages
from tyrewatch.names import OUTPUT_NAMES
from tyrewatch.pipeline import Pipeline, replay_frames
from tyrewatch.sim.splice import splice_drives

WALL0 = 1_797_000_000_000_000_000  # ns; the wall clock of the simulated run at its start
MONO0 = 5_000_000_000
TFE_LAT = database().group("TFE_LAT").pgn
DM1 = 65226


class Clock:
    def __init__(self) -> None:
        self.mono = MONO0

    def monotonic_ns(self) -> int:
        return self.mono

    def wall_ns(self) -> int:
        return self.mono - MONO0 + WALL0


class ScriptedBus:
    """A python-can bus playing ``frames`` by the simulated clock; ``fail`` lists
    (from_s, to_s) windows of wall time (from the start) where the interface is gone."""

    def __init__(self, world: World, **_: Any) -> None:
        if world.is_down():
            world.open_failures += 1
            raise can.CanInitializationError("No such device (simulated)")
        self.world = world
        world.buses.append(self)
        self.closed = False

    def recv(self, timeout: float | None = None) -> can.Message | None:
        w = self.world
        if self.closed:
            raise can.CanOperationError("closed")
        if w.is_down():
            raise can.CanOperationError("Failed to receive: Network is down", errno.ENETDOWN)
        if w.next < len(w.frames) and w.frames[w.next].timestamp * 1e9 <= w.clock.wall_ns():
            msg = w.frames[w.next]
            w.next += 1
            return can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                               data=msg.data, is_extended_id=True)
        return None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        w = self.world
        if w.is_down():
            raise can.CanOperationError("Failed to transmit: Network is down", errno.ENETDOWN)
        w.sent.append((w.clock.wall_ns(), msg))

    def shutdown(self) -> None:
        self.closed = True


class World:
    def __init__(self, frames: list[can.Message], down: tuple[tuple[float, float], ...] = (),
                 stalls: dict[int, int] | None = None) -> None:
        self.clock = Clock()
        start = frames[0].timestamp
        # The drive starts 0.5 s into the run, after the address claim.
        self.frames = [can.Message(timestamp=(WALL0 / 1e9 + 0.5 + m.timestamp - start),
                                   arbitration_id=m.arbitration_id, data=m.data, is_extended_id=True)
                       for m in frames]
        self.next = 0
        self.down = down
        self.sent: list[tuple[int, can.Message]] = []
        self.buses: list[ScriptedBus] = []
        self.open_failures = 0
        # sleep number → extra ns the loop oversleeps there
        self.stalls = stalls if stalls is not None else {}
        self.sleeps = 0
        self.daemon: Daemon | None = None

    def is_down(self) -> bool:
        t = (self.clock.wall_ns() - WALL0) / 1e9
        return any(a <= t < b for a, b in self.down)

    def sleep(self, seconds: float) -> None:
        self.sleeps += 1
        self.clock.mono += round(seconds * 1e9) + self.stalls.get(self.sleeps, 0)


_channels = itertools.count()


def run_daemon(folder: Path, tmp_path: Path, frames: list[can.Message], cycles: int,
               log_factory: Callable[..., Any] | None = None, on_world: Callable[[World], None] | None = None,
               vehicle: Path | None = None, **world_options: Any) -> tuple[Daemon, World]:
    config_path = tmp_path / "vehicle.toml"
    config_path.write_text(f'[bus]\ninterface = "virtual"\nchannel = "clocked-{next(_channels)}"\n'
                           + (vehicle or folder / "vehicle.toml").read_text())
    world = World(frames, **world_options)
    if on_world is not None:
        on_world(world)
    hooks = Hooks(bus_factory=partial(ScriptedBus, world), monotonic_ns=world.clock.monotonic_ns,
                  wall_ns=world.clock.wall_ns, sleep=world.sleep,
                  notifier=RecordingNotifier(watchdog_seconds=2.0), log_factory=log_factory)
    mcap = tmp_path / "mcap"
    mcap.mkdir()
    daemon = Daemon(load_config(config_path), mcap_dir=mcap, hooks=hooks)
    world.daemon = daemon
    assert daemon.run(max_cycles=cycles) == 0
    return daemon, world


@pytest.fixture(scope="module")
def drive(simulated: Callable[..., Path]) -> tuple[Path, list[can.Message]]:
    folder = simulated("dlc")
    return folder, list(can.LogReader(str(folder / "drive.log")))


@pytest.fixture(scope="module")
def normal(drive, tmp_path_factory: pytest.TempPathFactory) -> tuple[Daemon, World]:
    folder, frames = drive
    # the loop oversleeps by 35 ms at cycle 300: three cycles missed, caught up
    return run_daemon(folder, tmp_path_factory.mktemp("clocked"), frames, 800, stalls={300: 35_000_000})


def forces_of(path: Path) -> dict[int, dict[str, Any]]:
    return {t: body for _, t, body in iter_messages(path, ["/estimate/forces"], ReadStats())}


def test_replay_of_the_log_gives_exactly_the_live_estimates(normal) -> None:
    daemon, _ = normal
    path = daemon.log.paths[0]
    live = forces_of(path)
    replayed = dict(replay_frames(iter_frames(path, ReadStats()), Pipeline(daemon.config, transmit=False)))
    assert daemon.late_frames == 0
    common = sorted(set(live) & set(replayed))
    assert len(common) > 500
    valid = 0
    for t in common:
        e = replayed[t]
        assert live[t]["state"] == STATES[int(e.state)], t
        for name in OUTPUT_NAMES:
            v = e.values[name]
            assert live[t][name] == (None if v is None else float(f"{v:.12g}")), (t, name)
        valid += e.values["fy_front"] is not None
    assert valid > 300


def test_missed_deadlines_are_caught_up_and_counted(normal) -> None:
    daemon, world = normal
    times = sorted(forces_of(daemon.log.paths[0]))
    assert all(b - a == 10_000_000 for a, b in itertools.pairwise(times))  # computed, late
    assert daemon.late_cycles == 3 and daemon.ratekeeper.missed == 3
    # by the cycle each frame belongs to (the send itself happens late, 5 ms after it)
    lat = sorted(round(m.timestamp * 100) for _, m in world.sent if parse_id(m.arbitration_id).pgn == TFE_LAT)
    assert sorted({b - a for a, b in itertools.pairwise(lat)}) == [1, 4]  # the three late ones not sent


def test_a_cycles_frames_go_out_before_its_records_are_written(drive, tmp_path: Path) -> None:
    """The MCAP writer's time (encoding, now and then a chunk's compression) is not in
    the input-to-output latency: when a cycle's /estimate/forces is written, its TFE_*
    frames are already on the bus. And the daemon's /diagnostics sections (sorting a
    thousand lags among them) are computed only for the records that carry them."""
    folder, frames = drive
    on_bus_when_written: dict[int, set[int]] = {}
    world_box: list[World] = []

    class WatchedLog(EstimateLog):
        def forces(self, t_ns: int, values: dict[str, Any], state: str) -> None:
            sent = world_box[0].sent
            # cycle numbers: TFE frames carry their cycle's time (s) as their timestamp
            on_bus_when_written[round(t_ns / 1e7)] = {round(m.timestamp * 100) for _, m in sent
                                                      if parse_id(m.arbitration_id).pgn == TFE_LAT}
            super().forces(t_ns, values, state)

    computed = []
    original = Daemon._diagnostics

    def counting(self: Daemon) -> dict[str, Any]:
        computed.append(1)
        return original(self)

    mp = pytest.MonkeyPatch()
    mp.setattr(Daemon, "_diagnostics", counting)
    try:
        daemon, world = run_daemon(folder, tmp_path, frames, 300, log_factory=WatchedLog,
                                   on_world=world_box.append)
    finally:
        mp.undo()
    sent_cycles = {round(m.timestamp * 100) for _, m in world.sent
                   if parse_id(m.arbitration_id).pgn == TFE_LAT}
    assert len(sent_cycles) > 200
    for t in sent_cycles:
        assert t in on_bus_when_written[t], t
    diagnostics = list(iter_messages(daemon.log.paths[0], ["/diagnostics"], ReadStats()))
    assert len(diagnostics) == 3 and len(computed) == len(diagnostics)  # 3 s: one a second
    assert all("loop" in body and "bus" in body for _, _, body in diagnostics)


def test_a_long_stall_is_jumped_over(drive, tmp_path: Path) -> None:
    """Late by more than MAX_CATCH_UP cycles: those cycles are not computed at all (a burst
    of catch-up work would make the loop later still); the estimator takes one long step."""
    folder, frames = drive
    daemon, _ = run_daemon(folder, tmp_path, frames, 400, stalls={300: 250_000_000})
    times = sorted(forces_of(daemon.log.paths[0]))
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert sorted(set(gaps)) == [10_000_000, 260_000_000] and gaps.count(260_000_000) == 1
    assert daemon.late_cycles == 0 and daemon.ratekeeper.missed == 25
    assert daemon.late_frames > 100  # the 250 ms of frames, applied in the cycle after the stall


def test_address_claim_first_then_estimates_each_cycle(normal) -> None:
    daemon, world = normal
    first_t, first = world.sent[0]
    assert first.arbitration_id == 0x18EEFFA0 and bytes(first.data) == Name(identity_number=1).encode()
    others = [(t, m) for t, m in world.sent if m.arbitration_id != 0x18EEFFA0]
    assert others[0][0] - first_t >= 250_000_000
    lat = [t for t, m in others if parse_id(m.arbitration_id).pgn == TFE_LAT]
    cycles_after = [t for t in forces_of(daemon.log.paths[0]) if t - first_t >= 250_000_000]
    assert len(lat) == len(cycles_after) - daemon.late_cycles
    assert daemon.notifier.sent.count("READY=1") == 1


def test_dm1_each_second_names_the_missing_brake_pressures(drive, tmp_path: Path) -> None:
    folder, frames = drive
    ebc3 = database().group("EBC3").pgn
    without = [m for m in frames if parse_id(m.arbitration_id).pgn != ebc3]
    _, world = run_daemon(folder, tmp_path, without, 400)
    dm1 = [(t, m) for t, m in world.sent if parse_id(m.arbitration_id).pgn in (DM1, 0xEC00, 0xEB00)]
    starts = [t for t, m in dm1 if parse_id(m.arbitration_id).pgn in (DM1, 0xEC00)]
    assert [b - a for a, b in itertools.pairwise(starts)] == [1_000_000_000] * (len(starts) - 1)
    # late in the run EBC3 is stale: four DTCs (SPN 1091-1094, FMI 9) need a BAM transfer
    last = max(starts)
    cm = next(m for t, m in dm1 if t == last)
    assert parse_id(cm.arbitration_id).pgn == 0xEC00 and cm.data[0] == 32
    packets = [(t, m) for t, m in dm1 if t > last and parse_id(m.arbitration_id).pgn == 0xEB00]
    assert [t - last for t, _ in packets][:2] == [50_000_000, 100_000_000]
    payload = b"".join(bytes(m.data[1:]) for _, m in packets)[: int.from_bytes(cm.data[1:3], "little")]
    # J1939-73 DTC: SPN bits 0-15 in bytes 1-2, bits 16-18 in the top of byte 3, FMI below
    dtcs = [payload[i:i + 4] for i in range(2, len(payload), 4)]
    spns = sorted(d[0] | d[1] << 8 | (d[2] >> 5) << 16 for d in dtcs)
    fmis = {d[2] & 0x1F for d in dtcs}
    assert spns == [1091, 1092, 1093, 1094] and fmis == {9}


def dm1_dtcs(sent: list[tuple[int, can.Message]]) -> list[tuple[int, set[tuple[int, int]]]]:
    """(time, {(SPN, FMI)}) of each DM1 on the bus: a single frame, or a BAM's packets
    joined (J1939-21), read by the receive side ``tyrewatch diag`` uses (diag/dm1.py)."""
    out, bam = [], None
    for t, m in sent:
        pgn = parse_id(m.arbitration_id).pgn
        if pgn == DM1:
            out.append((t, bytes(m.data)))
        elif pgn == 0xEC00 and m.data[0] == 32:
            bam = (t, int.from_bytes(m.data[1:3], "little"), bytearray())
        elif pgn == 0xEB00 and bam is not None:
            bam[2].extend(m.data[1:])
            if len(bam[2]) >= bam[1]:
                out.append((bam[0], bytes(bam[2][: bam[1]])))
                bam = None
    decoded = [(t, decode_dm1(p)) for t, p in out]
    return [(t, {(d.spn, d.fmi) for d in m.dtcs}) for t, m in decoded if m is not None]


def test_dm1_names_an_input_the_plausibility_checks_find_erratic(drive, tmp_path: Path) -> None:
    """A trailer bellow at 10× its noise from 1 s on (the fault campaign's row): its
    frames arrive on time and in range, so nothing is stale; the bellows' noise check
    finds it, and each DM1 from then on carries its SPN with FMI 2, data erratic
    (520480: TRLR_SUSP1, PS 0x12, field 0 — docs/j1939.md), beside no other DTC."""
    folder, frames = drive
    start = frames[0].timestamp
    noisy = faults.noisy(frames, "TRLR_SUSP1", "Axle1LeftBellowPressure", faults.extra_noise(1.5, 10.0),
                         seed=1, start=start + 1.0, end=start + 10.0)
    _, world = run_daemon(folder, tmp_path, noisy, 400)
    dtcs = dm1_dtcs(world.sent)
    assert len(dtcs) >= 3
    before = [d for t, d in dtcs if t - WALL0 < 1.5e9]  # the first DM1 goes at 1.01 s
    after = [d for t, d in dtcs if t - WALL0 >= 2.0e9]
    assert before and all(d == set() for d in before), before
    assert after and all(d == {(520480, 2)} for d in after), after


def test_a_vanished_interface_is_reported_reopened_and_estimation_recovers(drive, tmp_path: Path) -> None:
    folder, frames = drive
    daemon, world = run_daemon(folder, tmp_path, frames, 900, down=((4.0, 5.0),))
    assert daemon.link.counters["down"] >= 2 and world.open_failures >= 2
    assert len(world.buses) >= 2 and daemon.link.state == "up"
    forces = forces_of(daemon.log.paths[0])
    times = sorted(forces)
    assert all(b - a == 10_000_000 for a, b in itertools.pairwise(times))  # the loop never stopped
    state_at = {round((t - WALL0) / 1e9, 2): forces[t]["state"] for t in times}
    assert state_at[3.9] == "valid"
    assert {state_at[4.5], state_at[4.9]} <= {"degraded", "fault"}
    assert state_at[8.9] == "valid"
    sent_during = [t for t, _ in world.sent if 4.0e9 <= t - WALL0 < 5.0e9]
    assert sent_during == []
    # back on the bus it claims its address again before sending estimates
    after = [(t, m) for t, m in world.sent if t - WALL0 >= 5.0e9]
    assert after[0][1].arbitration_id == 0x18EEFFA0


class FullDisk:
    """An opener whose files stop taking bytes while ``full`` is set."""

    def __init__(self) -> None:
        self.full = False

    def __call__(self, path: Path) -> IO[bytes]:
        if self.full:
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        outer = self

        class File:
            def __init__(self) -> None:
                self.f = open(path, "wb")  # noqa: SIM115 - closed by close()

            def write(self, b: bytes) -> int:
                if outer.full:
                    raise OSError(errno.ENOSPC, "No space left on device")
                return self.f.write(b)

            def __getattr__(self, name: str) -> Any:
                return getattr(self.f, name)

        return File()  # type: ignore[return-value]


def test_a_full_disk_stops_logging_not_estimating(drive, tmp_path: Path) -> None:
    folder, frames = drive
    disk = FullDisk()
    world_holder: dict[str, World] = {}

    def factory(path: Path, **kw: Any) -> EstimateLog:
        log = EstimateLog(path, opener=disk, retry_seconds=1.0, **kw)
        world_holder["log"] = log  # type: ignore[assignment]
        return log

    # the disk fills 3 s in and has room again 6 s in
    class Stalls(dict):
        def get(self, key: int, default: int = 0) -> int:
            now = world_holder["world"].clock.wall_ns() - WALL0 if "world" in world_holder else 0
            disk.full = 3e9 <= now < 6e9
            return 0

    folder_tmp = tmp_path
    config_path = folder_tmp / "vehicle.toml"
    config_path.write_text(f'[bus]\ninterface = "virtual"\nchannel = "clocked-{next(_channels)}"\n'
                           + (folder / "vehicle.toml").read_text())
    world = World(frames, stalls=Stalls())
    world_holder["world"] = world
    hooks = Hooks(bus_factory=partial(ScriptedBus, world), monotonic_ns=world.clock.monotonic_ns,
                  wall_ns=world.clock.wall_ns, sleep=world.sleep,
                  notifier=RecordingNotifier(watchdog_seconds=2.0), log_factory=factory)
    (folder_tmp / "mcap").mkdir()
    daemon = Daemon(load_config(config_path), mcap_dir=folder_tmp / "mcap", hooks=hooks)
    world.daemon = daemon
    assert daemon.run(max_cycles=900) == 0
    log = daemon.log
    assert log.dropped > 0 and log.error is None and len(log.paths) >= 2
    # estimates went out the whole time
    lat = sorted(round(m.timestamp * 100) for _, m in world.sent if parse_id(m.arbitration_id).pgn == TFE_LAT)
    assert all(b - a == 1 for a, b in itertools.pairwise(lat))
    assert any("logging stopped: No space left on device" in s for s in daemon.notifier.sent)
    # what was written before and after the fault reads back
    before, after = forces_of(log.paths[0]), forces_of(log.paths[-1])
    assert max(before) - WALL0 <= 3.0e9 and min(after) - WALL0 >= 6.0e9
    assert max(after) - WALL0 >= 8.5e9


def test_garbage_inputs_are_reported_and_estimation_recovers(drive, tmp_path: Path, caplog) -> None:
    """Wheel speeds and yaw rates random over their fields for 1 s (3-4 s), from their own
    senders: the estimator restarts its differentiator and observer on such values; the
    daemon says so in its log and in /diagnostics, and the estimate is valid again."""
    import random

    from tyrewatch import faults

    folder, frames = drive
    rng = random.Random(5)
    t0 = frames[0].timestamp
    for group, names in (("HRW", ("FrontAxleLeftWheelSpeed", "FrontAxleRightWheelSpeed",
                                  "RearAxleLeftWheelSpeed", "RearAxleRightWheelSpeed")),
                         ("VDC2", ("YawRate", "LateralAcceleration", "LongitudinalAcceleration")),
                         ("TRLR_DYN", ("TrailerYawRate",))):
        for name in names:
            frames = faults.modify_signal(frames, group, name, lambda _t, _v: rng.uniform(-200.0, 250.0),
                                          start=t0 + 3.0, end=t0 + 4.0)
    with caplog.at_level("WARNING", logger="tyrewatch"):
        daemon, _ = run_daemon(folder, tmp_path, frames, 1000)
    warned = [r.getMessage() for r in caplog.records if "inputs no truck produces" in r.getMessage()]
    assert warned, [r.getMessage() for r in caplog.records]
    diagnostics = [body for _, _, body in iter_messages(daemon.log.paths[0], ["/diagnostics"], ReadStats())]
    last = diagnostics[-1]["estimator"]
    assert last["differentiator_restarts"] > 0, last
    forces = forces_of(daemon.log.paths[0])
    assert forces[max(forces)]["state"] == "valid"


def test_a_trailer_unloaded_at_a_stop_is_weighed_again_no_fault_on_the_bus(simulated, tmp_path: Path,
                                                                          caplog) -> None:
    """stop_go spliced with its part-load twin 5 s into the standstill (30 t → 19.55 t,
    tests/estimator/test_stop_and_go.py), live: the daemon says what the bellows weighed
    while the truck stood, TFE_STATUS never says fault, DM1 never carries a DTC (a truck
    unloading at a depot raised a fault at every stop before), and /diagnostics ends with
    the part load."""
    folder = splice_drives(simulated("stop_go"), simulated("stop_go_part"), tmp_path / "unloaded", 14.9)
    frames = list(can.LogReader(str(folder / "drive.log")))
    with caplog.at_level("INFO", logger="tyrewatch"):
        daemon, world = run_daemon(folder, tmp_path, frames, 4700)
    said = [r.getMessage() for r in caplog.records if "weighed by its bellows" in r.getMessage()]
    assert len(said) == 1 and said[0].endswith("; adopted (estimator.trailer_mass in /diagnostics)"), said
    assert abs(float(said[0].split(": ")[1].split(" kg")[0]) - 19550.0) < 30.0, said
    status = database().group("TFE_STATUS").pgn
    states = {STATES[m.data[0] & 0x0F] for _, m in world.sent if parse_id(m.arbitration_id).pgn == status}
    assert "valid" in states and "fault" not in states, states
    dm1 = [m for _, m in world.sent if parse_id(m.arbitration_id).pgn in (DM1, 0xEC00)]
    assert dm1 and all(parse_id(m.arbitration_id).pgn == DM1 and bytes(m.data[2:6]) == bytes(4) for m in dm1)
    last = [body for _, _, body in iter_messages(daemon.log.paths[0], ["/diagnostics"], ReadStats())][-1]
    assert abs(last["estimator"]["trailer_mass"] - 19550.0) < 30.0, last["estimator"]


def test_a_trailer_loaded_otherwise_is_weighed_said_and_replayed_alike(drive, tmp_path: Path, caplog) -> None:
    """dlc's full trailer (30 000 kg) under the part-load config (19 550 kg): the daemon
    says what the bellows weighed, /diagnostics carries it, the estimate is valid, and the
    replay of its log rebuilds the estimator at the same cycle (live = replay)."""
    folder, frames = drive
    with caplog.at_level("INFO", logger="tyrewatch"):
        daemon, _ = run_daemon(folder, tmp_path, frames, 500,
                               vehicle=Path(__file__).parents[2] / "config" / "step_steer.toml")
    said = [r.getMessage() for r in caplog.records if "weighed by its bellows" in r.getMessage()]
    assert len(said) == 1 and said[0].endswith(" kg, CoG 5.64 m behind the king pin; adopted "
                                                "(estimator.trailer_mass in /diagnostics)"), said
    kg = float(said[0].split(": ")[1].split(" kg")[0])
    assert abs(kg - 30000.0) < 30.0, said  # the smooth road's weighing: within 0.1 %
    path = daemon.log.paths[0]
    last = [body for _, _, body in iter_messages(path, ["/diagnostics"], ReadStats())][-1]["estimator"]
    assert last["trailer_weighing"] == 2 and last["trailer_adoptions"] == 1
    assert abs(last["trailer_mass"] - 30000.0) < 30.0, last
    live = forces_of(path)
    assert live[max(live)]["state"] == "valid"
    replayed = dict(replay_frames(iter_frames(path, ReadStats()), Pipeline(daemon.config, transmit=False)))
    common = sorted(set(live) & set(replayed))
    assert len(common) > 400
    for t in common:
        e = replayed[t]
        assert live[t]["state"] == STATES[int(e.state)], t
        v = e.values["fy_hitch"]
        assert live[t]["fy_hitch"] == (None if v is None else float(f"{v:.12g}")), t


def test_loads_that_fit_no_trailer_are_refused_with_a_warning(drive, tmp_path: Path, caplog) -> None:
    """A tractor 20 % heavier in the config than on the road: the weighing refuses what
    it finds and says why; the load check's fault follows, as before the weighing."""
    folder, frames = drive
    vehicle = tmp_path / "heavier.toml"
    text = (folder / "vehicle.toml").read_text()
    assert text.count("mass = 8000.0") == 1
    vehicle.write_text(text.replace("mass = 8000.0", "mass = 9600.0"))
    with caplog.at_level("WARNING", logger="tyrewatch"):
        daemon, _ = run_daemon(folder, tmp_path, frames, 300, vehicle=vehicle)
    said = [r.getMessage() for r in caplog.records if "weighed by its bellows" in r.getMessage()]
    assert said == ["the trailer weighed by its bellows does not fit the configured tractor (the tractor's "
                    "front axle carries -15 % of what its mass implies): not adopted, the config's masses "
                    "are judged as configured"], said
    forces = forces_of(daemon.log.paths[0])
    assert forces[max(forces)]["state"] == "fault"


def test_a_clean_drive_restarts_nothing(normal) -> None:
    """The restarts' thresholds are far above what a truck does (8.7-20× on the bundled
    drives): on a clean drive neither the differentiator nor the observer restarts."""
    daemon, _ = normal
    d = daemon.pipeline.estimate.diagnostics
    assert d["differentiator_restarts"] == 0 and d["observer_restarts"] == 0, d
