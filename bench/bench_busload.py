"""The daemon's loop on a fully loaded 500 kbit/s bus: rate, jitter, lost frames, CPU.

    python bench/bench_busload.py [--quick] [--seconds 60] [--load 100] [--scenario dlc]
                                  [--mcap on|off] [--cache DIR]

Real time on python-can's ``virtual`` bus, as bench/bench_loop.py part 1 (whose probed
daemon, peer and analysis this reuses): ``tyrewatch.daemon.node.Daemon.run()`` in a thread
with the scenario's config and its MCAP log on, and another node on the channel — one bus
object, a thread sending and a thread receiving — that plays the scenario's ``drive.log``
at the log's pace, looped (≈ 620 input frames/s; with the daemon's ≈ 511 TFE_*, status and
DM1 frames/s, ≈ 1 130 frames/s on the bus).

Two runs of ``--seconds`` each, in this order, in one process:

- **baseline**: the inputs alone;
- **full load**: the same, plus filler frames of PGNs tyrewatch does not read (standard
  groups of the engine, transmission, brakes and body from their usual source addresses,
  proprietary B groups of other nodes; random data, fixed seed), spread evenly in time at
  the rate that brings the bus to ``--load`` % of its bit rate (default 100 %: ≈ 4 000
  frames/s in all). The filler's rate is computed from the exact bits of every frame
  (stuffing included, ``tyrewatch.diag.busload.exact_bits``): the inputs' from the
  recording, the daemon's from what it sent in the baseline run.

Printed for each, after the first ``WARMUP`` seconds (bench_loop.py defines the figures):
the bus load achieved (exact bits of every frame sent by either node over the window's
wall time) and frames/s; cycles and their rate, missed deadlines, late cycles, period
jitter and start lag p50 / p99 / max; latency p50 / p99; the CPU of the daemon's thread
in % of one core (and of the whole process, the peer included), and its µs per cycle;
per input PGN the frames sent by the peer and received by the daemon's pipeline, plus the
ones still in the daemon's queue when it stopped: **lost = sent − received − queued**
must be 0; the receive loop's ``drain_limit`` count (cycles that left frames for the next
one). Then the full-load figures over the baseline's (the ratio), and the CPU cost per
ignored frame.

The virtual bus has no arbitration: "100 %" is the rate of frames a real bus at 100 %
would carry, not contention for it. Everything is one process, so the peer's two threads
(≈ 3 400 sends a second, each a deep copy per receiver) take the GIL from the daemon as a
real ECU would not: the figures are an upper bound of the daemon's cost.

Then (``--no-clocked`` skips it) the same two traffics on a simulated clock, as
bench/soak.py runs the daemon (the clock moves only when the loop sleeps, the peer sends
from the loop's sleep): the daemon's CPU per simulated second is then what it needs at
that traffic whatever else the machine runs — the real-time CPU figure above is only
what it got. The peer's sends happen on the daemon's thread there and are timed apart
and taken out.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import can

from bench_loop import PERIOD_NS, WARMUP, ProbedDaemon, analyse, bench_config, drive_frames, pct
from bench_replay import DEFAULT_CACHE, load_line, machine_line, scenario
from bench_replay_memory import vm_rss_kb
from soak import Feed, World
from tyrewatch.daemon.node import Daemon, Hooks
from tyrewatch.diag.busload import exact_bits
from tyrewatch.j1939.codec import INPUT_GROUPS, database, make_id, parse_id
from tyrewatch.sdnotify import Notifier

BITRATE = 500_000
#: Filler streams: (PGN, source address, priority): groups a truck's bus carries that
#: tyrewatch does not read (J1939-71 names), from their usual senders, and proprietary B
#: groups of other nodes. Each filler frame takes the next stream in turn.
FILLER = (
    (61442, 0x03, 3),  # ETC1, transmission
    (61443, 0x00, 3),  # EEC2, engine
    (61441, 0x0B, 6),  # EBC1, brakes
    (61440, 0x10, 6),  # ERC1, retarder
    (65247, 0x00, 6),  # EEC3
    (65215, 0x0B, 6),  # EBC2
    (65262, 0x00, 6),  # ET1
    (65263, 0x00, 6),  # EFL/P1
    (65266, 0x00, 6),  # LFE1
    (65269, 0x00, 6),  # AMB
    (65271, 0x00, 6),  # VEP1
    (65276, 0x17, 6),  # DD1, instrument cluster
    (65132, 0xEE, 6),  # TCO1, tachograph
    (64917, 0x03, 6),  # TRF1
    (0x0000, 0x0B, 3),  # TSC1 to the engine (PDU1), from the brakes
    (0x0400, 0x2A, 3),  # XBR to the brakes (PDU1)
    *((0xFF00 + k, 0x30 + k, 6) for k in range(16)),  # proprietary B of other nodes
)


def input_pgns() -> dict[int, str]:
    db = database()
    return {db.group(g).pgn: g for g in INPUT_GROUPS}


def filler_frames(rate: float, period_ns: int, seed: int = 1) -> list[tuple[int, can.Message]]:
    """``rate`` frames/s of filler over one ``period_ns``, evenly spaced, streams in turn."""
    rng = random.Random(seed)
    n = round(rate * period_ns / 1e9)
    out = []
    for k in range(n):
        pgn, sa, prio = FILLER[k % len(FILLER)]
        dest = 0x00 if pgn == 0x0000 else 0x0B if pgn == 0x0400 else 0xFF
        out.append((round(k * period_ns / n), can.Message(arbitration_id=make_id(pgn, sa, prio, dest),
                                                          data=rng.randbytes(8), is_extended_id=True)))
    return out


def bits_per_second(frames: list[tuple[int, can.Message]], period_ns: int) -> float:
    return sum(exact_bits(m) for _, m in frames) / (period_ns / 1e9)


class CountingDaemon(ProbedDaemon):
    """bench_loop's probed daemon, also counting what its pipeline received, per PGN."""

    def __init__(self, config: Any, **kwargs: Any) -> None:
        super().__init__(config, **kwargs)
        self.received: Counter[int] = Counter()
        receive, received = self.pipeline.receive, self.received

        def counted(msg: can.Message) -> None:
            received[(msg.arbitration_id >> 8) & (0x3FF00 if (msg.arbitration_id >> 16) & 0xFF < 240
                                                   else 0x3FFFF)] += 1
            receive(msg)

        self.pipeline.receive = counted  # type: ignore[method-assign]


def play(bus: can.BusABC, frames: list[tuple[int, can.Message]], period: int, seconds: float,
         stop: threading.Event, sent: Counter[int], phase_ns: int) -> None:
    """Send ``frames`` at their pace, looped every ``period``, for ``seconds``; every frame
    due within the next 0.5 ms goes at once (a sleep per frame at 4 000 frames/s would be
    mostly the sleep's own overshoot). The first frame at ``phase_ns`` into a 10 ms period
    of the wall clock, as bench_loop.play does."""
    wall, mono = time.time_ns(), time.monotonic_ns()
    start_wall = -(-(wall + 50_000_000) // PERIOD_NS) * PERIOD_NS + phase_ns
    t0 = mono + (start_wall - wall)
    end = seconds * 1e9
    pgn_of = [(parse_id(m.arbitration_id).pgn, m) for _, m in frames]
    k = 0
    while not stop.is_set():
        for (rel, _), (pgn, msg) in zip(frames, pgn_of, strict=True):
            due = k * period + rel
            if due > end or stop.is_set():
                return
            wait = due - (time.monotonic_ns() - t0)
            if wait > 500_000:
                time.sleep((wait - 500_000) / 1e9)
            bus.send(msg)
            sent[pgn] += 1
        k += 1


def listen(bus: can.BusABC, stop: threading.Event, got: list[can.Message]) -> None:
    while not stop.is_set():
        msg = bus.recv(0.05)
        if msg is not None:
            got.append(msg)


def run(folder: Path, seconds: float, filler_rate: float, mcap: bool) -> dict[str, Any]:
    frames, period, phase = drive_frames(folder)
    traffic = frames
    if filler_rate:
        traffic = sorted(frames + filler_frames(filler_rate, period), key=lambda f: f[0])
    with tempfile.TemporaryDirectory(prefix="bench-busload-") as tmp_name:
        tmp = Path(tmp_name)
        config = bench_config(folder, tmp, f"bench-busload-{os.getpid()}-{filler_rate:.0f}")
        daemon = CountingDaemon(config, mcap_dir=tmp if mcap else None, command_line="bench_busload",
                                hooks=Hooks(notifier=Notifier(environ={})))
        other = can.Bus(interface="virtual", channel=str(config.bus.channel))
        stop = threading.Event()
        got: list[can.Message] = []
        sent: Counter[int] = Counter()
        rss0 = vm_rss_kb()
        status: list[int] = []
        runner = threading.Thread(target=lambda: status.append(daemon.run()), name="daemon")
        receiver = threading.Thread(target=listen, args=(other, stop, got), name="receiver")
        runner.start()
        receiver.start()
        time.sleep(0.05)
        t_start = time.time()
        player = threading.Thread(target=play, args=(other, traffic, period, seconds, stop, sent, phase),
                                  name="peer")
        player.start()
        player.join()
        t_end = time.time()
        # Let the daemon drain what is still queued (a starved loop can be seconds behind).
        bus = daemon.link.bus
        backlog = bus.queue.qsize() if bus is not None else 0  # a VirtualBus: its receive queue
        waited = time.monotonic()
        while bus is not None and bus.queue.qsize() and time.monotonic() - waited < 10.0:
            time.sleep(0.05)
        time.sleep(0.05)
        daemon.request_stop()
        runner.join(10)
        stop.set()
        receiver.join()
        # What the daemon had not applied when it stopped: waiting for the next cycle, or
        # still in the bus's queue (the link closed it; the queue object stays). Neither is lost.
        queued: Counter[int] = Counter(parse_id(m.arbitration_id).pgn for m in daemon._pending)
        if bus is not None:
            while not bus.queue.empty():
                queued[parse_id(bus.queue.get_nowait().arbitration_id).pgn] += 1
        other.shutdown()
        rss1 = vm_rss_kb()
        assert status == [0], status
        mcap_bytes = sum(p.stat().st_size for p in daemon.log.paths) if daemon.log is not None else 0
    stamps = [(m.timestamp, m.arbitration_id) for m in got]
    result = analyse(daemon, stamps, sum(sent.values()), rss0, rss1, mcap_bytes)
    # Load over the peer's sending window: its frames (the recording's and the filler's
    # bits per period) and the daemon's own, from what the receiver got in that window.
    window = t_end - t_start
    ours = [m for m in got if t_start <= m.timestamp <= t_end]
    peer_bits = sum(exact_bits(m) for _, m in traffic) * (window / (period / 1e9))
    own_bits = sum(exact_bits(m) for m in ours)
    result.update(sent=dict(sent), received=dict(daemon.received), queued=dict(queued), backlog=backlog,
                  drained_s=time.monotonic() - waited,
                  drain_limit=daemon.link.counters["drain_limit"], window=window,
                  load_pct=100 * (peer_bits + own_bits) / BITRATE / window,
                  frames_per_s=(sum(sent.values()) + len(ours)) / window,
                  own_bits_per_s=own_bits / window, filler_rate=filler_rate,
                  rejected=dict(daemon.pipeline.decoder.counters))
    return result


def report(name: str, r: dict[str, Any]) -> bool:
    inputs = input_pgns()
    print(f"\n## {name}: {r['window']:.1f} s of traffic; {load_line()}")
    print(f"  bus: {r['load_pct']:.1f} % of {BITRATE // 1000} kbit/s (exact bits), {r['frames_per_s']:.0f} "
          f"frames/s: {r['filler_rate']:.0f} filler frames/s sent, {r['in_per_s']:.0f} frames/s applied, "
          f"{r['out_per_s']:.0f} sent by the daemon")
    rate = r["cycles"] / r["wall"]
    print(f"  loop: {r['cycles']} cycles in {r['wall']:.1f} s = {rate:.2f} Hz ({r['on_time']} sent, "
          f"{r['late_cycles']} late); missed deadlines {r['missed']}; frames later than the guard "
          f"{r['late_frames']}; cycles that hit DRAIN_MAX {r['drain_limit']}; frames in the daemon's queue "
          f"when the traffic stopped {r['backlog']}")
    three = lambda xs: f"{pct(xs, 50):.3f} / {pct(xs, 99):.3f} / {max(xs, default=math.nan):.3f}"  # noqa: E731
    print(f"  jitter p50 / p99 / max {three(r['jitter'])} ms; start lag {three(r['lag'])} ms; latency "
          f"{three(r['latency'])} ms")
    cycle = r["cycle_cpu_us"]
    print(f"  CPU: daemon thread {r['thread_cpu_pct']:.1f} % of one core "
          f"({r['thread_cpu_per_cycle_us']:.0f} µs per cycle; _cycle p50 {pct(cycle, 50):.0f} µs, "
          f"p99 {pct(cycle, 99):.0f} µs); whole process (peer's threads included) "
          f"{r['process_cpu_pct']:.1f} %")
    print(f"  {'input PGN':>16s} {'sent':>8s} {'received':>9s} {'queued':>7s} {'lost':>5s}")
    lost_any = False
    for pgn, group in sorted(inputs.items(), key=lambda kv: kv[1]):
        s, got, q = r["sent"].get(pgn, 0), r["received"].get(pgn, 0), r["queued"].get(pgn, 0)
        if not s:
            continue
        lost = s - got - q
        lost_any |= lost != 0
        print(f"  {group:>10s} {pgn:5d} {s:8d} {got:9d} {q:7d} {lost:5d}")
    filler = {p for p, _, _ in FILLER}
    fs = sum(n for p, n in r["sent"].items() if p in filler)
    fr = sum(n for p, n in r["received"].items() if p in filler)
    fq = sum(n for p, n in r["queued"].items() if p in filler)
    if fs:
        print(f"  {'filler':>16s} {fs:8d} {fr:9d} {fq:7d} {fs - fr - fq:5d}")
        lost_any |= fs - fr - fq != 0
    print(f"  no frame lost: {'PASS' if not lost_any else 'MISS'}; decoder rejections {r['rejected']}")
    return not lost_any


def clocked(folder: Path, seconds: float, filler_rate: float, mcap: bool) -> dict[str, Any]:
    """The daemon's thread CPU per simulated second at this traffic (see the docstring)."""
    frames, period, _ = drive_frames(folder)
    traffic = sorted(frames + filler_frames(filler_rate, period), key=lambda f: f[0]) if filler_rate \
        else frames
    feed = Feed([(t, m.arbitration_id, bytes(m.data)) for t, m in traffic], period)
    with tempfile.TemporaryDirectory(prefix="bench-busload-clocked-") as tmp_name:
        tmp = Path(tmp_name)
        config = bench_config(folder, tmp, f"bench-busload-clocked-{os.getpid()}-{filler_rate:.0f}")
        world = World(feed, bus="virtual", channel=str(config.bus.channel), sample_ns=1 << 62,
                      stall_every_ns=None, stall_ns=0, notify_path=tmp / "notify")
        peer_ns = [0]
        sleep = world.sleep

        def timed_sleep(seconds: float) -> None:
            t0 = time.thread_time_ns()
            sleep(seconds)
            peer_ns[0] += time.thread_time_ns() - t0

        daemon = Daemon(config, mcap_dir=tmp if mcap else None, command_line="bench_busload clocked",
                        hooks=Hooks(monotonic_ns=world.monotonic_ns, wall_ns=world.wall_ns, sleep=timed_sleep,
                                    notifier=Notifier(environ={})))
        cycles = round(seconds * 100)
        t0 = time.thread_time_ns()
        daemon.run(max_cycles=cycles)
        total = time.thread_time_ns() - t0
        world.close()
    sim = cycles / 100
    return {"cpu_pct": 100 * (total - peer_ns[0]) / 1e9 / sim, "peer_pct": 100 * peer_ns[0] / 1e9 / sim,
            "frames_in": daemon.pipeline.frames_received / sim, "cycles": daemon.pipeline.cycles,
            "missed": daemon.ratekeeper.missed, "late_frames": daemon.late_frames}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 s per run")
    ap.add_argument("--seconds", type=float, default=60.0, help="real time per run (default 60)")
    ap.add_argument("--load", type=float, default=100.0, help="bus load to reach, %% of 500 kbit/s")
    ap.add_argument("--scenario", default="dlc")
    ap.add_argument("--mcap", choices=("on", "off"), default="on")
    ap.add_argument("--no-clocked", action="store_true", help="skip the simulated-clock CPU figures")
    ap.add_argument("--switch-interval", type=float, default=None, metavar="MS",
                    help="sys.setswitchinterval for the real-time runs (default Python's 5 ms): how long the "
                         "peer's threads may keep the GIL from the daemon's when it wakes")
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="simulated scenarios (reused)")
    args = ap.parse_args()
    seconds = 8.0 if args.quick else args.seconds
    folder = scenario(args.scenario, args.cache)
    if args.switch_interval is not None:
        sys.setswitchinterval(args.switch_interval / 1000)
    mcap = args.mcap == "on"
    print(f"# bench_busload: {args.scenario}, MCAP {args.mcap}, {seconds:g} s per run (first {WARMUP:g} s "
          f"not counted); python {sys.version.split()[0]}, python-can {can.__version__}")
    print(f"# at start: {load_line()}; {machine_line()}; GIL switch interval "
          f"{sys.getswitchinterval() * 1000:g} ms", flush=True)
    base = run(folder, seconds, 0.0, mcap)
    ok = report("baseline: the inputs alone", base)
    frames, period, _ = drive_frames(folder)
    inputs_bps = bits_per_second(frames, period)
    sample = filler_frames(1000.0, 1_000_000_000)
    per_frame = sum(exact_bits(m) for _, m in sample) / len(sample)
    room = args.load / 100 * BITRATE - inputs_bps - base["own_bits_per_s"]
    rate = max(room, 0.0) / per_frame
    print(f"\n# inputs {inputs_bps / 1e3:.1f} kbit/s, the daemon's frames "
          f"{base['own_bits_per_s'] / 1e3:.1f} kbit/s (baseline): filler {rate:.0f} frames/s of "
          f"{per_frame:.1f} bits for {args.load:g} %", flush=True)
    full = run(folder, seconds, rate, mcap)
    ok &= report(f"full load: {args.load:g} % of 500 kbit/s", full)
    print("\n## full load ÷ baseline")
    print(f"  CPU of the daemon thread {full['thread_cpu_pct']:.1f} / {base['thread_cpu_pct']:.1f} % = "
          f"{full['thread_cpu_pct'] / base['thread_cpu_pct']:.2f}×; per ignored frame "
          f"{(full['thread_cpu_pct'] - base['thread_cpu_pct']) / 100 / rate * 1e6:.1f} µs of the daemon's "
          "CPU")
    for key, label in (("jitter", "jitter"), ("lag", "start lag"), ("latency", "latency")):
        b99, f99 = pct(base[key], 99), pct(full[key], 99)
        print(f"  {label} p99 {f99:.3f} / {b99:.3f} ms = {f99 / b99:.2f}×")
    print(f"  missed deadlines {full['missed']} / {base['missed']}; rate "
          f"{full['cycles'] / full['wall']:.2f} / {base['cycles'] / base['wall']:.2f} Hz")
    if not args.no_clocked:
        print(f"\n## on a simulated clock ({seconds:g} simulated s each, MCAP {args.mcap}); {load_line()}",
              flush=True)
        cb = clocked(folder, seconds, 0.0, mcap)
        cf = clocked(folder, seconds, rate, mcap)
        for name, c in (("baseline", cb), ("full load", cf)):
            print(f"  {name:9s}: {c['frames_in']:.0f} frames/s in, daemon CPU {c['cpu_pct']:.1f} % of one "
                  f"core (the peer's sends {c['peer_pct']:.1f} %, taken out); {c['cycles']} cycles, missed "
                  f"{c['missed']}, late frames {c['late_frames']}")
        print(f"  full load ÷ baseline {cf['cpu_pct'] / cb['cpu_pct']:.2f}×; per ignored frame "
              f"{(cf['cpu_pct'] - cb['cpu_pct']) / 100 / rate * 1e6:.1f} µs")
    print(f"\n  no input frame lost {'PASS' if ok else 'MISS'}")
    print(f"# at end: {load_line()}")


if __name__ == "__main__":
    main()
