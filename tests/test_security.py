"""Security: tyrewatch sends only its own frames, from its claimed address, nothing at all
with ``transmit = false``; frames that imitate it are detected, counted, reported and never
used as input (issue 7; docs/reliability.md "Security").

The daemon's real loop (:class:`tyrewatch.daemon.node.Daemon`) on a simulated clock as in
tests/daemon/test_run_clocked.py, but on python-can's ``virtual`` bus: a peer node on the
same channel plays a recording (with faults and imitating frames mixed in) as the clock
passes each frame's stamp, and — being the only other node on the channel — receives
exactly what the daemon puts on the bus, which is recorded with the simulated time of the
cycle that sent it. Every rule is checked on every recorded frame.
"""

from __future__ import annotations

import itertools
import random
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import can
import pytest

from tyrewatch.cli import main
from tyrewatch.config import load_config
from tyrewatch.daemon.node import Daemon, Hooks
from tyrewatch.j1939.address_claim import CLAIM_WAIT, PGN_ADDRESS_CLAIMED, PGN_REQUEST, Name
from tyrewatch.j1939.codec import GLOBAL, NULL_ADDRESS, database, make_id, parse_id
from tyrewatch.j1939.dm1 import PGN_DM1
from tyrewatch.j1939.imitation import OWN_PGNS
from tyrewatch.j1939.transport import PGN_TP_CM, PGN_TP_DT
from tyrewatch.mcaplog import ReadStats, iter_messages
from tyrewatch.pipeline import Pipeline
from tyrewatch.sdnotify import Notifier

SCENARIOS = ("dlc", "brake_turn", "step_steer", "sine_sweep", "straight_rough")
WALL0 = 1_797_000_000_000_000_000  # ns; the simulated wall clock at the start of a run
MONO0 = 5_000_000_000
START_NS = 500_000_000  # the drive starts after the address claim
OURS = Name(identity_number=1)  # the bundled configs' NAME (bus.name_identity = 1)
STRONGER = Name(identity_number=0)  # a lower NAME: has priority over ours
WEAKER = Name(identity_number=2)
PREFERRED = 0xA0
SENSOR_NODE = 0xA1  # the scenarios' trailer node: sends without claiming
STRANGER = 0x17
DB = database()
VDC2 = DB.group("VDC2").pgn
TFE_LAT = DB.group("TFE_LAT").pgn
TFE_STATUS = DB.group("TFE_STATUS").pgn
#: Every PGN tyrewatch may send, with its priority.
ALLOWED = {**dict.fromkeys(OWN_PGNS, 6), PGN_ADDRESS_CLAIMED: 6, PGN_DM1: 6, PGN_TP_CM: 7, PGN_TP_DT: 7}


def at(t_s: float) -> int:
    """Simulated wall time ``t_s`` seconds into a run, in ns."""
    return WALL0 + round(t_s * 1e9)


def frame(t_ns: int, can_id: int, data: bytes) -> tuple[int, can.Message]:
    return t_ns, can.Message(timestamp=t_ns / 1e9, arbitration_id=can_id, data=data, is_extended_id=True)


def claim(t_s: float, name: Name, source: int) -> tuple[int, can.Message]:
    return frame(at(t_s), make_id(PGN_ADDRESS_CLAIMED, source, 6, GLOBAL), name.encode())


def request(t_s: float, pgn: int, source: int, destination: int) -> tuple[int, can.Message]:
    return frame(at(t_s), make_id(PGN_REQUEST, source, 6, destination), pgn.to_bytes(3, "little"))


# ------------------------------------------------------------------------- the bench


class Bench:
    """The simulated clock and the peer node. The loop's only way out is ``sleep``: there
    the peer takes what the daemon sent in the cycle just run (stamped with its time),
    the clock moves on, and the peer sends every frame stamped up to the new time.
    ``react``: called with each recorded frame, returns frames to send in answer."""

    def __init__(self, channel: str, frames: Iterable[tuple[int, can.Message]],
                 react: Callable[[int, can.Message], list[tuple[int, can.Message]]] | None = None) -> None:
        self.mono = MONO0
        self.frames = sorted(frames, key=lambda f: f[0])
        self.next = 0
        self.react = react
        self.peer = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
        self.tx: list[tuple[int, can.Message]] = []
        self.fed: list[can.Message] = []

    def monotonic_ns(self) -> int:
        return self.mono

    def wall_ns(self) -> int:
        return self.mono - MONO0 + WALL0

    def sleep(self, seconds: float) -> None:
        self.collect()
        self.mono += round(seconds * 1e9)
        now = self.wall_ns()
        while self.next < len(self.frames) and self.frames[self.next][0] <= now:
            msg = self.frames[self.next][1]
            self.peer.send(msg)
            self.fed.append(msg)
            self.next += 1

    def collect(self) -> None:
        t = self.wall_ns()
        while (msg := self.peer.recv(0.0)) is not None:
            self.tx.append((t, msg))
            if self.react is not None:
                answers = self.react(t, msg)
                if answers:
                    self.frames[self.next:] = sorted(self.frames[self.next:] + answers, key=lambda f: f[0])


@dataclass
class Run:
    daemon: Daemon
    tx: list[tuple[int, can.Message]]
    fed: list[can.Message]
    mcap: Path | None


_channels = itertools.count()


def run_daemon(folder: Path, tmp: Path, frames: Iterable[tuple[int, can.Message]], cycles: int, *,
               transmit: bool = True, mcap: bool = False, echo: bool = False,
               react: Callable[[int, can.Message], list[tuple[int, can.Message]]] | None = None) -> Run:
    channel = f"security-{next(_channels)}"
    config = tmp / f"{channel}.toml"
    config.write_text(f'[bus]\ninterface = "virtual"\nchannel = "{channel}"\n'
                      f"transmit = {'true' if transmit else 'false'}\n"
                      + (folder / "vehicle.toml").read_text())
    bench = Bench(channel, frames, react)
    # echo: an interface that hands the daemon its own frames back (receive_own_messages),
    # stamped when sent (the virtual bus would stamp them with the real clock otherwise)
    factory = partial(can.Bus, receive_own_messages=True, preserve_timestamps=True) if echo else can.Bus
    hooks = Hooks(bus_factory=factory, monotonic_ns=bench.monotonic_ns, wall_ns=bench.wall_ns,
                  sleep=bench.sleep, notifier=Notifier(environ={}))
    out = tmp / f"{channel}-mcap" if mcap else None
    if out is not None:
        out.mkdir()
    daemon = Daemon(load_config(config), mcap_dir=out, hooks=hooks)
    assert daemon.run(max_cycles=cycles) == 0
    bench.collect()
    bench.peer.shutdown()
    return Run(daemon, bench.tx, bench.fed, out)


def drive(folder: Path) -> list[tuple[int, can.Message]]:
    """The scenario's recording, its first frame ``START_NS`` into the run."""
    frames = [m for m in can.LogReader(str(folder / "drive.log")) if m.is_rx]
    t0 = round(frames[0].timestamp * 1e6)
    return [frame(WALL0 + START_NS + (round(m.timestamp * 1e6) - t0) * 1000, m.arbitration_id, bytes(m.data))
            for m in frames]


def cycles_of(frames: list[tuple[int, can.Message]]) -> int:
    return (max(t for t, _ in frames) - WALL0) // 10_000_000 + 20


# ------------------------------------------------------------------------- the faults


def faulted(frames: list[tuple[int, can.Message]], seed: int) -> list[tuple[int, can.Message]]:
    """The drive through every fault at once, one after the other on its timeline:
    20 % random loss (2-5 s), every frame lost (6-7.5 s: every input stale, a DM1 of many
    DTCs by BAM), VDC2 not available (9-10 s) and in the error range (10-11 s),
    requests (12-13.5 s), a weaker and then a stronger claim of our address (14 s, 18 s),
    and an imitating node (15-21 s, from before and after the move)."""
    rng = random.Random(seed)
    out = []
    for t, m in frames:
        s = (t - WALL0) / 1e9
        if (2.0 <= s < 5.0 and rng.random() < 0.2) or 6.0 <= s < 7.5:
            continue
        if parse_id(m.arbitration_id).pgn == VDC2 and 9.0 <= s < 11.0:
            m = frame(t, m.arbitration_id, b"\xff" * 8 if s < 10.0 else b"\xfe" * 8)[1]
        out.append((t, m))
    return [*out,
            request(12.0, PGN_ADDRESS_CLAIMED, 0xF9, GLOBAL),
            request(12.5, PGN_ADDRESS_CLAIMED, 0xF9, PREFERRED),
            request(13.0, PGN_ADDRESS_CLAIMED, 0xF9, STRANGER),
            request(13.5, PGN_DM1, 0xF9, GLOBAL), request(13.6, TFE_LAT, 0xF9, PREFERRED),
            claim(14.0, WEAKER, PREFERRED), claim(18.0, STRONGER, PREFERRED),
            *imitator(15.0, 21.0, PREFERRED)]


def imitator(from_s: float, to_s: float, own: int, every_s: float = 0.1) -> list[tuple[int, can.Message]]:
    """A node that sends tyrewatch's TFE_LAT from another address, TFE_STATUS and a VDC2
    (steering wheel at +20 rad, yaw rate 2 rad/s) from ``own``, and claims our NAME from
    0x99."""
    vdc2 = ((20 + 31.374) * 1024.0, 0xFF, (2 + 3.92) * 8192, 0x7FFF, 0x7F)
    data = (round(vdc2[0]).to_bytes(2, "little") + bytes([vdc2[1]]) + round(vdc2[2]).to_bytes(2, "little")
            + vdc2[3].to_bytes(2, "little") + bytes([vdc2[4]]))
    out = []
    for k in range(round((to_s - from_s) / every_s)):
        s = from_s + k * every_s + 0.0031
        out.append(frame(at(s), make_id(TFE_LAT, STRANGER, 6), bytes(8)))
        out.append(frame(at(s + 0.001), make_id(TFE_STATUS, own, 6), bytes(8)))
        out.append(frame(at(s + 0.002), make_id(VDC2, own, 3), data))
    out.append(claim(from_s + 0.5, OURS, 0x99))
    return out


# ------------------------------------------------------------------------- the rules


def violations(tx: list[tuple[int, can.Message]]) -> list[str]:
    """Every recorded frame against the rules: a PGN of tyrewatch's own, its priority, 8
    bytes; Address Claimed only with our NAME, to all; anything else only from the address
    last claimed (never after a Cannot Claim), 250 ms or more after that claim; transport
    frames only to all, announcing (BAM) nothing but a DM1."""
    out: list[str] = []
    address: int | None = None
    claimed_at = 0
    for t, m in tx:
        where = f"{(t - WALL0) / 1e9:.3f} s 0x{m.arbitration_id:08X} {bytes(m.data).hex()}"
        if not m.is_extended_id or m.is_remote_frame or m.is_error_frame or len(m.data) != 8:
            out.append(f"{where}: not a J1939 data frame of 8 bytes")
            continue
        ident = parse_id(m.arbitration_id)
        if ident.pgn not in ALLOWED:
            out.append(f"{where}: PGN {ident.pgn} is not tyrewatch's")
            continue
        if ident.priority != ALLOWED[ident.pgn]:
            out.append(f"{where}: priority {ident.priority}")
        if ident.pgn == PGN_ADDRESS_CLAIMED:
            if bytes(m.data) != OURS.encode() or ident.destination != GLOBAL:
                out.append(f"{where}: a claim not of our NAME to all")
            if ident.source == NULL_ADDRESS:
                address = None
            elif ident.source != address:
                address, claimed_at = ident.source, t
            continue
        if address is None or ident.source != address:
            out.append(f"{where}: from 0x{ident.source:02X}, not the claimed address {address}")
        elif t - claimed_at < CLAIM_WAIT * 1e9:
            out.append(f"{where}: {(t - claimed_at) / 1e6:.0f} ms after the claim")
        if ident.pgn in (PGN_TP_CM, PGN_TP_DT) and ident.destination != GLOBAL:
            out.append(f"{where}: transport to 0x{ident.destination:02X}")
        if ident.pgn == PGN_TP_CM and (m.data[0] != 32 or int.from_bytes(m.data[5:8], "little") != PGN_DM1):
            out.append(f"{where}: a transport session other than a BAM of DM1")
    return out


def pgns(tx: list[tuple[int, can.Message]]) -> Counter[int]:
    return Counter(parse_id(m.arbitration_id).pgn for _, m in tx)


def sources(tx: list[tuple[int, can.Message]]) -> set[int]:
    return {m.arbitration_id & 0xFF for _, m in tx}


def claims(tx: list[tuple[int, can.Message]]) -> list[tuple[float, int]]:
    return [(round((t - WALL0) / 1e9, 2), m.arbitration_id & 0xFF) for t, m in tx
            if parse_id(m.arbitration_id).pgn == PGN_ADDRESS_CLAIMED]


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def dlc(simulated: Callable[..., Path]) -> Path:
    return simulated("dlc")


@pytest.fixture(scope="module")
def clean(dlc: Path, tmp_path_factory: pytest.TempPathFactory) -> Run:
    frames = drive(dlc)
    return run_daemon(dlc, tmp_path_factory.mktemp("clean"), frames, 1200)


@pytest.fixture(scope="module")
def imitated(dlc: Path, tmp_path_factory: pytest.TempPathFactory) -> Run:
    """The clean drive with the imitator from before the drive starts (its VDC2 is heard
    first) to 11 s, nothing else changed."""
    frames = drive(dlc) + imitator(0.3, 11.0, PREFERRED)
    return run_daemon(dlc, tmp_path_factory.mktemp("imitated"), frames, 1200, mcap=True)


# ------------------------------------------------------------- (a) what goes on the bus


@pytest.mark.parametrize("name", SCENARIOS)
def test_only_own_frames_from_the_claimed_address_through_every_scenario_and_fault(
        name: str, simulated: Callable[..., Path], tmp_path: Path) -> None:
    folder = simulated(name)
    frames = faulted(drive(folder), seed=SCENARIOS.index(name))
    r = run_daemon(folder, tmp_path, frames, cycles_of(frames))
    assert violations(r.tx) == []
    sent = pgns(r.tx)
    # Every kind of frame it may send was sent, so each rule above was exercised.
    assert set(sent) == set(ALLOWED), sorted(set(ALLOWED) - set(sent))
    # Claims: at start, two answers to the requests to all and to us (none to 0x17's), the
    # defence against the weaker NAME, then the move away from the stronger one — to 0xA2,
    # not to the sensor node's 0xA1, which sends without claiming.
    assert claims(r.tx) == [(0.01, PREFERRED), (12.01, PREFERRED), (12.51, PREFERRED), (14.01, PREFERRED),
                            (18.01, 0xA2)]
    assert sources(r.tx) == {PREFERRED, 0xA2}
    # Nothing from 0xA0 from the cycle that heard the stronger claim on.
    assert max(t for t, m in r.tx if m.arbitration_id & 0xFF == PREFERRED) < at(18.01)
    # The estimates went on through the faults: one TFE_LAT per cycle but the claims' waits.
    lat = [t for t, m in r.tx if parse_id(m.arbitration_id).pgn == TFE_LAT]
    cycles = r.daemon.pipeline.cycles
    assert len(lat) == cycles - 2 * round(CLAIM_WAIT * 100)


@pytest.mark.parametrize("name", SCENARIOS)
def test_listen_only_sends_nothing_at_all_through_every_scenario_and_fault(
        name: str, simulated: Callable[..., Path], tmp_path: Path) -> None:
    folder = simulated(name)
    frames = faulted(drive(folder), seed=SCENARIOS.index(name))
    r = run_daemon(folder, tmp_path, frames, cycles_of(frames), transmit=False)
    assert r.tx == []
    assert r.daemon.link.counters["tx"] == 0 and r.daemon.pipeline.frames_sent == 0
    # It listened the whole time: everything the peer sent was received, and estimated on.
    assert r.daemon.pipeline.frames_received == len(r.fed)
    assert r.daemon.pipeline.cycles == cycles_of(frames)


def test_losing_every_address_ends_in_cannot_claim_and_silence(dlc: Path, tmp_path: Path) -> None:
    """A node that takes every address tyrewatch claims, with a NAME of priority: tyrewatch
    walks the dynamic range, sends Cannot Claim from 254, answers a request with it again,
    and sends nothing else."""

    def take(t: int, m: can.Message) -> list[tuple[int, can.Message]]:
        ident = parse_id(m.arbitration_id)
        if ident.pgn == PGN_ADDRESS_CLAIMED and ident.source != NULL_ADDRESS and t >= at(2.0):
            return [frame(t + 2_000_000, make_id(PGN_ADDRESS_CLAIMED, ident.source, 6), STRONGER.encode())]
        return []

    frames = [*drive(dlc), claim(2.0, STRONGER, PREFERRED), request(5.0, PGN_ADDRESS_CLAIMED, 0xF9, GLOBAL)]
    r = run_daemon(dlc, tmp_path, frames, 700, react=take)
    assert violations(r.tx) == []
    moved = [a for _, a in claims(r.tx)]
    # 0xA0, then every address of 128-247 after it (wrapping) but the sensor node's 0xA1
    # and the lost 0xA0, then Cannot Claim twice (the loss, the request).
    order = [a for a in itertools.chain(range(0xA2, 248), range(128, 0xA0))]
    assert moved == [PREFERRED, *order, NULL_ADDRESS, NULL_ADDRESS]
    last_claim = max(t for t, m in r.tx if m.arbitration_id & 0xFF != NULL_ADDRESS)
    cannot_claim = make_id(PGN_ADDRESS_CLAIMED, NULL_ADDRESS, 6)
    assert [m.arbitration_id for t, m in r.tx if t > last_claim] == [cannot_claim] * 2
    c = r.daemon.node.claimer
    assert c.state == "cannot_claim" and c.counters["lost"] == len(order) + 1
    # It holds no address now, so the frames of 0xA0's new holder are not ours to count.
    assert r.daemon.pipeline.imitation.address is None


# ----------------------------------------------- (b) frames that imitate tyrewatch


def test_imitating_frames_never_reach_the_estimator(clean: Run, imitated: Run) -> None:
    """With the imitator on the bus the daemon sends exactly the estimates it sends
    without: the forged VDC2 from our address, heard before the real one, did not take
    the group over; no TFE_* frame from another address was read as anything."""

    def estimates(r: Run) -> list[tuple[int, int, bytes]]:
        return [(t, m.arbitration_id, bytes(m.data)) for t, m in r.tx
                if parse_id(m.arbitration_id).pgn in OWN_PGNS]

    assert estimates(imitated) == estimates(clean)
    assert len(estimates(clean)) > 5000
    p = imitated.daemon.pipeline
    assert p.decoder.active_sources[VDC2] == 0x0B
    # … and the decoder saw what it saw without, but the claim of our NAME from 0x99
    # (network management, not an input group)
    assert p.decoder.counters == clean.daemon.pipeline.decoder.counters + Counter(not_input=1)


def test_imitating_frames_are_counted_by_kind_and_source(imitated: Run) -> None:
    n = round((11.0 - 0.3) / 0.1)  # each of the three streams, every 100 ms
    d = imitated.daemon.pipeline.diagnostics()["imitation"]
    keys = ("frames", "own_pgn_other_source", "from_own_address", "by_source", "by_pgn")
    assert {k: d[k] for k in keys} == {
        "frames": 3 * n, "own_pgn_other_source": n, "from_own_address": 2 * n,
        "by_source": {"0x17": n, "0xA0": 2 * n},
        "by_pgn": {str(VDC2): n, str(TFE_LAT): n, str(TFE_STATUS): n}}
    assert d["first_ns"] == at(0.3031) and d["last_id"] == f"0x{make_id(VDC2, PREFERRED, 3):08X}"
    # Our NAME claimed from 0x99: counted, and not taken for a contest of our address.
    claims_ = imitated.daemon.node.diagnostics()["claim_contests"]
    assert claims_ == {"contested": 0, "defended": 0, "lost": 0, "own_name_elsewhere": 1}


def test_imitation_is_in_the_mcap_diagnostics(imitated: Run) -> None:
    assert imitated.mcap is not None
    (path,) = imitated.mcap.glob("*.mcap")
    diags = [body for _, _, body in iter_messages(path, ["/diagnostics"], ReadStats())]
    last = diags[-1]
    n = round((11.0 - 0.3) / 0.1)
    assert last["imitation"]["frames"] == 3 * n
    assert last["j1939"]["claim_contests"]["own_name_elsewhere"] == 1
    # The imitating frames are in the log as received: what was on the bus, for the record.
    frames = Counter(m["id"] for _, _, m in iter_messages(path, ["/can/frames"], ReadStats())
                     if m["direction"] == "rx")
    assert frames[make_id(VDC2, PREFERRED, 3)] == n and frames[make_id(TFE_LAT, STRANGER, 6)] == n


def test_claims_of_our_address_are_counted_defended_or_yielded(dlc: Path, tmp_path: Path) -> None:
    frames = [*drive(dlc), claim(3.0, WEAKER, PREFERRED), claim(3.5, WEAKER, PREFERRED),
              claim(5.0, STRONGER, PREFERRED), claim(6.0, WEAKER, 0xA2)]
    r = run_daemon(dlc, tmp_path, frames, 800, mcap=True)
    # (each answer in the cycle after the claim: it is applied 1 ms after its stamp)
    assert claims(r.tx) == [(0.01, PREFERRED), (3.01, PREFERRED), (3.51, PREFERRED), (5.01, 0xA2),
                            (6.01, 0xA2)]
    diag = r.daemon.node.diagnostics()
    assert diag["claim_contests"] == {"contested": 4, "defended": 3, "lost": 1, "own_name_elsewhere": 0}
    assert diag["last_contender"] == str(WEAKER) and diag["address"] == 0xA2
    assert violations(r.tx) == []


def test_after_a_move_the_new_address_is_guarded_the_old_one_released(dlc: Path, tmp_path: Path) -> None:
    frames = [*drive(dlc), claim(3.0, STRONGER, PREFERRED), *imitator(4.0, 5.0, PREFERRED),
              *imitator(6.0, 7.0, 0xA2)]
    r = run_daemon(dlc, tmp_path, frames, 800)
    d = r.daemon.pipeline.imitation
    # From 0xA0 after the move: its new holder's (the TFE_STATUS is an imitation all the
    # same, as one of our PGNs from another address; its VDC2 is just a second VDC2 source).
    assert d.counters == {"own_pgn_other_source": 30, "from_own_address": 20}
    assert d.by_source == {STRANGER: 20, PREFERRED: 10, 0xA2: 20}
    assert r.daemon.pipeline.decoder.counters["conflicting_source"] == 10
    assert violations(r.tx) == []


def test_an_interface_that_echoes_our_frames_is_not_an_imitator(dlc: Path, tmp_path: Path) -> None:
    r = run_daemon(dlc, tmp_path, drive(dlc), 300, echo=True)
    p = r.daemon.pipeline
    assert p.imitation.frames == 0
    # Our own TFE_* came back and were recognised as ours, never decoded as inputs.
    assert p.decoder.counters["own_output"] > 5 * 200
    assert violations(r.tx) == []


def test_listen_only_counts_only_what_tyrewatch_never_sends(dlc: Path, tmp_path: Path) -> None:
    """Without an address of its own a listener cannot tell another tyrewatch at 0xA0
    from an imitator by its TFE_* frames; a VDC2 from 0xA0 it can."""
    r = run_daemon(dlc, tmp_path, drive(dlc) + imitator(1.0, 2.0, PREFERRED), 300, transmit=False)
    assert r.tx == []
    d = r.daemon.pipeline.imitation
    assert d.counters == {"own_pgn_other_source": 10, "from_own_address": 10}
    assert r.daemon.pipeline.decoder.counters["own_output"] == 10


def test_replay_keeps_recorded_own_outputs_and_drops_imitations(dlc: Path) -> None:
    """A candump of the truck's bus holds tyrewatch's own TFE_* as received frames: in a
    replay those are its outputs (counted by the decoder as own_output), but a VDC2 from
    its address is an imitation there too."""
    p = Pipeline(load_config(dlc / "vehicle.toml"))
    t = at(1.0)
    for k, can_id in enumerate((make_id(TFE_LAT, PREFERRED, 6), make_id(PGN_DM1, PREFERRED, 6),
                                make_id(VDC2, PREFERRED, 3), make_id(TFE_LAT, STRANGER, 6),
                                make_id(VDC2, 0x0B, 3))):
        p.receive(frame(t + k * 1000, can_id, bytes(8))[1])
    assert p.imitation.counters == {"from_own_address": 1, "own_pgn_other_source": 1}
    assert p.decoder.counters == {"own_output": 1, "not_input": 1}
    assert p.decoder.decoded == {"VDC2": 1} and p.decoder.active_sources[VDC2] == 0x0B


def test_a_flood_from_our_address_is_bounded_in_memory_and_in_the_journal(
        dlc: Path, caplog: pytest.LogCaptureFixture) -> None:
    p = Pipeline(load_config(dlc / "vehicle.toml"), transmit=True, log_outputs=False)
    with caplog.at_level("WARNING", logger="tyrewatch.security"):
        for pgn in range(0, 0x40000, 0x100):
            p.receive(frame(at(1.0), make_id(pgn & 0x3FF00 if (pgn >> 8) & 0xFF < 240 else pgn, PREFERRED, 6),
                            bytes(8))[1])
    d = p.diagnostics()["imitation"]
    # 1 024 PGNs but Address Claimed (a contest, the claimer's business)
    assert d["from_own_address"] == 1023 and len(d["by_pgn"]) == 33 and d["by_pgn"]["other"] == 1023 - 32
    assert len(caplog.records) == 1
    assert "tyrewatch's own address, not sent by tyrewatch" in caplog.records[0].getMessage()


# ------------------------------------------------------------------ tyrewatch diag


def write_candump(path: Path, frames: Iterable[tuple[int, can.Message]]) -> Path:
    with path.open("w") as f:
        for t, m in sorted(frames, key=lambda x: x[0]):
            f.write(f"({t // 1_000_000_000}.{t // 1000 % 1_000_000:06d}) can0 "
                    f"{m.arbitration_id:08X}#{bytes(m.data).hex().upper()}\n")
    return path


def diag_findings(*args: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, list[dict[str, Any]]]:
    import json
    code = main(["diag", *args, "--json"])
    report = json.loads(capsys.readouterr().out)
    return code, [f for f in report["findings"] if f["subject"] == "imitation"]


def test_diag_of_a_recording_reports_the_imitator(dlc: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    ours = [claim(0.0, OURS, PREFERRED), *[frame(at(0.5 + k / 100), make_id(TFE_LAT, PREFERRED, 6), bytes(8))
                                           for k in range(100)]]
    log = write_candump(tmp_path / "bus.log", drive(dlc)[:3000] + ours + imitator(1.0, 2.0, PREFERRED))
    _, found = diag_findings(str(log), "--config", str(dlc / "vehicle.toml"), capsys=capsys)
    assert [f["text"] for f in found] == [
        f"tyrewatch's NAME {OURS} claimed from 0x99, 0xA0: tyrewatch moved (a lost claim), or another node "
        "claims with its NAME (a second unit with the same bus.name_identity)",
        "10 frames of tyrewatch's own PGNs (TFE_*) from 0x17, not tyrewatch's address (0x99, 0xA0): "
        "another tyrewatch or a node imitating it; a receiver that matches by PGN takes them for "
        "tyrewatch's estimates",
        "10 frames from 0xA0, tyrewatch's address, that tyrewatch did not send: another node uses its "
        "address (tyrewatch ignores them)"]
    assert all(f["level"] == "warning" for f in found)


def test_diag_of_a_tyrewatch_mcap_reports_every_frame_from_its_address(
        imitated: Run, dlc: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert imitated.mcap is not None
    (path,) = imitated.mcap.glob("*.mcap")
    n = round((11.0 - 0.3) / 0.1)
    _, found = diag_findings(str(path), "--config", str(dlc / "vehicle.toml"), capsys=capsys)
    texts = [f["text"] for f in found]
    assert texts[0].startswith(f"{n} frames of tyrewatch's own PGNs (TFE_*) from 0x17")
    # The MCAP marks what tyrewatch sent: its TFE_STATUS imitated from 0xA0 counts too.
    assert texts[1].startswith(f"{2 * n} frames from 0xA0, tyrewatch's address, that tyrewatch did not send")
