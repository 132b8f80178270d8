"""Soak: a day (or more) of simulated driving through the daemon's own loop, MCAP on.

    nice -n 10 python bench/soak.py [--hours 24] [--quick] [--segment-seconds 3600]
                                    [--sample-seconds 60] [--stall-every 600] [--stall-ms 35]
                                    [--bus virtual|scripted] [--keep DIR] [--json OUT] [--cache DIR]

``tyrewatch.daemon.node.Daemon`` runs ``run()`` in this process on a simulated clock, as
tests/daemon/test_run_clocked.py does: the monotonic and wall clocks move only when the loop
sleeps, so the loop runs as fast as the machine allows (a day in one to three hours here)
and what it does is a function of the input alone. Everything else is the daemon as the
systemd unit runs it: a python-can ``virtual`` bus (``--bus scripted`` swaps in a
minimal scripted bus, a third faster, to tell python-can's share apart), the MCAP log in
segments (``[daemon] segment_seconds``, default 3600 here as in config/example.toml), a
real sd_notify socket with a 5 s watchdog, the J1939 node (address claim, DM1 each second).

Input: the five bundled scenarios' ``drive.log`` (simulated once into ``--cache``, see
bench_replay.py) end to end, each starting on the 10 ms grid where the previous one would
have gone on, looped with shifted timestamps for the whole run; the frames are made as
the clock reaches them (a day of frames as objects would be the memory measured). The
peer node on the virtual bus sends them when the clock passes their stamp and drains what
the daemon sends (counted per PGN). The dlc truck's config for all five (a memory soak:
the estimates at the joins are not the point).

Deadline misses: every ``--stall-every`` simulated seconds the loop oversleeps by
``--stall-ms`` (default 35 ms: three deadlines, caught up late and not sent), so the count
the daemon reports can be checked against what was injected over the whole day.

Sampled every ``--sample-seconds`` of simulated time: VmRSS, the process's peak RSS,
Python's allocated blocks (``sys.getallocatedblocks``: a leak of small objects shows there
before RSS), open file descriptors (``/proc/self/fd``), threads (``/proc/self/status``),
CPU and wall time. Printed: one row per simulated hour, RSS start / end / max, the growth
of each hour and the ratio of the last hour's to the first's (the baseline measured in the
same run), fds and threads min / max, deadline misses injected and counted, and then every
MCAP segment read back with the ``mcap`` library (summary and chunk index present, every
message read through the index, counts per channel equal to the summary's statistics,
segments contiguous, /estimate/forces messages = estimator cycles, /can/frames = frames
the pipeline received + sent).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import socket
import sys
import tempfile
import threading
import time
from collections import Counter
from functools import partial
from pathlib import Path
from typing import Any

import can

from bench_replay import DEFAULT_CACHE, SCENARIOS, load_line, machine_line, scenario, verdict
from bench_replay_memory import peak_rss_kb, vm_rss_kb
from tyrewatch.config import load_config
from tyrewatch.daemon.node import Daemon, Hooks
from tyrewatch.j1939.codec import parse_id
from tyrewatch.sdnotify import Notifier

WALL0 = 1_797_000_000_000_000_000  # ns: the simulated run's wall clock at its start
MONO0 = 5_000_000_000
PERIOD_NS = 10_000_000
START_NS = 500_000_000  # the drive starts after the address claim's 250 ms
FLAT_MB = 2.0  # growth allowed over the whole run after the first hour (issue 5's figure)
WATCHDOG_USEC = 5_000_000  # systemd/tyrewatch.service WatchdogSec=5s


# ------------------------------------------------------------------------------ the input


def looped_drive(cache: Path, names: tuple[str, ...]) -> tuple[list[tuple[int, int, bytes]], int]:
    """Every received frame of the scenarios' drives end to end as (ns from the start,
    identifier, data), and the period after which the whole sequence repeats. Each drive
    starts on the 10 ms grid one period after the previous one's last frame, keeping the
    phase its groups had against the recording's cycle grid."""
    out: list[tuple[int, int, bytes]] = []
    base = 0
    for name in names:
        frames = [m for m in can.LogReader(str(scenario(name, cache) / "drive.log")) if m.is_rx]
        t0 = round(frames[0].timestamp * 1e6)
        phase = t0 * 1000 % PERIOD_NS
        rel = [((round(m.timestamp * 1e6) - t0) * 1000 + phase, m.arbitration_id, bytes(m.data))
               for m in frames]
        out += [(base + t, i, d) for t, i, d in rel]
        base += -(-(rel[-1][0] + PERIOD_NS) // PERIOD_NS) * PERIOD_NS
    return out, base


class Feed:
    """The looped drive as frames, made only as the simulated clock reaches them."""

    def __init__(self, frames: list[tuple[int, int, bytes]], period: int) -> None:
        self.frames, self.period = frames, period
        self.i = self.k = 0
        self.sent = 0

    def due(self, wall_ns: int) -> can.Message | None:
        rel, can_id, data = self.frames[self.i]
        t = WALL0 + START_NS + self.k * self.period + rel
        if t > wall_ns:
            return None
        self.i += 1
        if self.i == len(self.frames):
            self.i, self.k = 0, self.k + 1
        self.sent += 1
        return can.Message(timestamp=t / 1e9, arbitration_id=can_id, data=data, is_extended_id=True)


# -------------------------------------------------------------------------- the world


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def threads() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("Threads:"):
                return int(line.split()[1])
    return 0


class World:
    """The simulated clock, the peer node on the bus, the sd_notify socket and the sampler.

    The loop's only way out is ``sleep``: there the clock moves on, the peer sends every
    frame stamped up to the new time (so the daemon finds them waiting when it wakes, as
    from a kernel queue), takes what the daemon sent, reads the notifications, and every
    ``sample_ns`` a sample is taken."""

    def __init__(self, feed: Feed, *, bus: str, channel: str, sample_ns: int, stall_every_ns: int | None,
                 stall_ns: int, notify_path: Path) -> None:
        self.mono = MONO0
        self.feed = feed
        self.bus_kind = bus
        self.peer = (can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
                     if bus == "virtual" else None)
        self.tx: Counter[int] = Counter()  # frames the daemon sent, by PGN
        self.tx_sources: Counter[int] = Counter()
        self.sample_ns = sample_ns
        self.next_sample = MONO0
        self.stall_every_ns, self.stall_ns = stall_every_ns, stall_ns
        self.next_stall = MONO0 + stall_every_ns if stall_every_ns else math.inf
        self.stalls = 0
        self.samples: list[dict[str, float]] = []
        # The samples are the one thing here that must grow: ≈ 10 Python blocks each, 600 an
        # hour, which is the whole creep the 6 h run showed. Counted so the report can leave
        # them out of the daemon's figure.
        self.own_blocks = 0
        self.daemon: Daemon | None = None
        self.notes: Counter[str] = Counter()
        self.server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.server.bind(str(notify_path))
        self.server.setblocking(False)
        self.t_wall, self.t_cpu = time.perf_counter(), time.process_time()

    def monotonic_ns(self) -> int:
        return self.mono

    def wall_ns(self) -> int:
        return self.mono - MONO0 + WALL0

    def sleep(self, seconds: float) -> None:
        self.mono += round(seconds * 1e9)
        if self.mono >= self.next_stall:
            # The oversleep of a preempted loop: the Ratekeeper finds its deadlines passed.
            self.mono += self.stall_ns
            self.stalls += 1
            self.next_stall += self.stall_every_ns or 0
        if self.peer is not None:
            self._exchange()
        self._notifications()
        if self.mono >= self.next_sample:
            self.sample()
            self.next_sample += self.sample_ns

    def _exchange(self) -> None:
        peer, tx, sources = self.peer, self.tx, self.tx_sources
        assert peer is not None
        while True:
            msg = peer.recv(0.0)
            if msg is None:
                break
            can_id = msg.arbitration_id
            tx[parse_id(can_id).pgn] += 1
            sources[can_id & 0xFF] += 1
        now, due, send = self.wall_ns(), self.feed.due, peer.send
        while True:
            msg = due(now)
            if msg is None:
                break
            send(msg)

    def _notifications(self) -> None:
        while True:
            try:
                data = self.server.recv(4096)
            except BlockingIOError:
                return
            for line in data.decode().splitlines():
                self.notes[line.split("=", 1)[0]] += 1

    def sample(self) -> None:
        d = self.daemon
        rk = getattr(d, "ratekeeper", None)
        p = d.pipeline if d is not None else None
        log = d.log if d is not None else None
        blocks = sys.getallocatedblocks()
        self.samples.append({
            "sim_s": (self.mono - MONO0) / 1e9, "wall_s": time.perf_counter() - self.t_wall,
            "cpu_s": time.process_time() - self.t_cpu, "rss_kb": vm_rss_kb(), "peak_kb": peak_rss_kb(),
            "blocks": blocks, "blocks_net": blocks - self.own_blocks, "fds": open_fds(), "threads": threads(),
            "py_threads": threading.active_count(),
            "cycles": p.cycles if p is not None else 0,
            "missed": rk.missed if rk is not None else 0,
            "late_cycles": d.late_cycles if d is not None else 0,
            "frames_in": p.frames_received if p is not None else 0,
            "segments": len(log.paths) if log is not None else 0,
            "mcap_dropped": log.dropped if log is not None else 0,
        })
        self.own_blocks += sys.getallocatedblocks() - blocks
        x = self.samples[-1]
        if len(self.samples) > 1 and x["sim_s"] // 3600 > self.samples[-2]["sim_s"] // 3600:
            # A line per simulated hour, so that a day-long run can be followed.
            print(f"# {x['sim_s'] / 3600:.0f} h simulated: RSS {x['rss_kb'] / 1024:.1f} MB, {x['fds']} fds, "
                  f"{x['threads']} threads, {x['cycles']:,} cycles, missed {x['missed']}, wall "
                  f"{x['wall_s']:.0f} s, CPU {x['cpu_s']:.0f} s; {load_line()}", flush=True)

    def close(self) -> None:
        if self.peer is not None:
            self._exchange()
            self.peer.shutdown()
        self._notifications()
        self.server.close()


class ScriptedBus:
    """``--bus scripted``: the daemon's bus without python-can's copies and queues."""

    def __init__(self, world: World, **_: Any) -> None:
        self.world = world

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self.world.feed.due(self.world.wall_ns())

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        w = self.world
        w.tx[parse_id(msg.arbitration_id).pgn] += 1
        w.tx_sources[msg.arbitration_id & 0xFF] += 1

    def shutdown(self) -> None:
        pass


# -------------------------------------------------------------------- MCAP read-back


def verify_segment(path: Path, full: bool) -> dict[str, Any]:
    """One segment read back with the mcap library: the summary, its statistics, the chunk
    index; every chunk read at the offset the index gives, decompressed and checked
    against its CRC, its message index read and counted per channel. ``full``: every
    message parsed too, through the index as a seeking reader (Foxglove) reads it (≈ 50 µs
    a message in Python here, an hour of log per 5 minutes: the first and the last segment
    by default, ``--full-verify`` for all)."""
    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import Chunk, MessageIndex
    from mcap.stream_reader import get_chunk_data_stream

    out: dict[str, Any] = {"path": path.name, "bytes": path.stat().st_size, "problems": [], "full": full}
    problems: list[str] = out["problems"]
    with path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            problems.append("no summary section / statistics")
            return out
        stats = summary.statistics
        if not summary.chunk_indexes or len(summary.chunk_indexes) != stats.chunk_count:
            problems.append(f"{len(summary.chunk_indexes)} chunk indexes for {stats.chunk_count} chunks")
        topics = {cid: ch.topic for cid, ch in summary.channels.items()}
        expected = {topics[cid]: n for cid, n in stats.channel_message_counts.items() if n}
        indexed: Counter[str] = Counter()
        first = last = None
        for ci in summary.chunk_indexes:
            f.seek(ci.chunk_start_offset + 1 + 8)
            try:
                get_chunk_data_stream(Chunk.read(ReadDataStream(f)), validate_crc=True)
            except Exception as exc:  # the library's CRC and decompression errors
                problems.append(f"chunk at {ci.chunk_start_offset}: {type(exc).__name__}: {exc}")
                continue
            for cid, offset in ci.message_index_offsets.items():
                f.seek(offset + 1 + 8)
                entries = MessageIndex.read(ReadDataStream(f)).records
                indexed[topics[cid]] += len(entries)
            first = ci.message_start_time if first is None else min(first, ci.message_start_time)
            last = ci.message_end_time if last is None else max(last, ci.message_end_time)
        if dict(indexed) != expected:
            problems.append(f"message index per topic {dict(indexed)} != statistics {expected}")
        if first != stats.message_start_time or last != stats.message_end_time:
            problems.append("chunk index times disagree with the statistics")
        if full:
            read: Counter[str] = Counter()
            for _, channel, _ in reader.iter_messages(log_time_order=False):
                read[channel.topic] += 1
            if dict(read) != expected:
                problems.append(f"messages read per topic {dict(read)} != statistics {expected}")
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        out.update(messages=stats.message_count, topics=dict(indexed), chunks=stats.chunk_count,
                   start_ns=first, end_ns=last, segment=meta.get("tyrewatch", {}).get("segment"))
    return out


def verify_all(paths: list[Path], cycles: int, frames_in: int, frames_out: int, full: bool) -> dict[str, Any]:
    results = []
    for i, p in enumerate(paths):
        results.append(verify_segment(p, full or i in (0, len(paths) - 1)))
        r = results[-1]
        parsed = ", every message parsed" if r["full"] else ""
        problems = "; " + "; ".join(r["problems"]) if r["problems"] else ""
        print(f"    {r['path']}: {r.get('messages', 0):>10,} messages, {r.get('chunks', 0):>5} chunks, "
              f"{r['bytes'] / 1e6:7.1f} MB{parsed}{problems}", flush=True)
    problems = [f"{r['path']}: {p}" for r in results for p in r["problems"]]
    spans = [(r["start_ns"], r["end_ns"]) for r in results if r.get("start_ns") is not None]
    for (_, end), (start, _) in itertools.pairwise(spans):
        if not 0 < start - end <= PERIOD_NS:
            problems.append(f"segments not contiguous: {end} → {start}")
    forces = sum(r.get("topics", {}).get("/estimate/forces", 0) for r in results)
    frames = sum(r.get("topics", {}).get("/can/frames", 0) for r in results)
    if forces != cycles:
        problems.append(f"/estimate/forces: {forces} messages for {cycles} cycles")
    if frames != frames_in + frames_out:
        problems.append(f"/can/frames: {frames} messages for {frames_in} received + {frames_out} sent")
    return {"segments": results, "problems": problems, "forces": forces, "frames": frames,
            "messages": sum(r.get("messages", 0) for r in results),
            "bytes": sum(r["bytes"] for r in results)}


# ------------------------------------------------------------------------------- the run


def soak_config(folder: Path, tmp: Path, channel: str, segment_seconds: float) -> Path:
    path = tmp / "soak.toml"
    path.write_text(f'[bus]\ninterface = "virtual"\nchannel = "{channel}"\n\n'
                    f"[daemon]\nsegment_seconds = {segment_seconds!r}\n\n"
                    + (folder / "vehicle.toml").read_text())
    return path


def run(args: argparse.Namespace, out_dir: Path) -> dict[str, Any]:
    frames, period = looped_drive(args.cache, SCENARIOS)
    config = load_config(soak_config(scenario("dlc", args.cache), out_dir, f"soak-{os.getpid()}",
                                     args.segment_seconds))
    mcap = out_dir / "mcap"
    mcap.mkdir()
    feed = Feed(frames, period)
    world = World(feed, bus=args.bus, channel=str(config.bus.channel),
                  sample_ns=round(args.sample_seconds * 1e9),
                  stall_every_ns=round(args.stall_every * 1e9) if args.stall_every else None,
                  stall_ns=round(args.stall_ms * 1e6), notify_path=out_dir / "notify")
    notifier = Notifier(environ={"NOTIFY_SOCKET": str(out_dir / "notify"),
                                 "WATCHDOG_USEC": str(WATCHDOG_USEC)})
    hooks = Hooks(monotonic_ns=world.monotonic_ns, wall_ns=world.wall_ns, sleep=world.sleep,
                  notifier=notifier)
    if args.bus == "scripted":
        hooks.bus_factory = partial(ScriptedBus, world)
    daemon = Daemon(config, mcap_dir=mcap, command_line="bench/soak.py", hooks=hooks)
    world.daemon = daemon
    print(f"# input: {len(frames)} frames of {', '.join(SCENARIOS)} looped every {period / 1e9:.2f} s "
          f"({len(frames) / (period / 1e9):.0f} frames/s); bus {args.bus}; MCAP segments of "
          f"{args.segment_seconds:g} s into {mcap}", flush=True)
    cycles = round(args.hours * 3600 * 1e9 / PERIOD_NS)
    world.t_wall, world.t_cpu = time.perf_counter(), time.process_time()
    world.sample()
    world.next_sample = MONO0 + world.sample_ns
    status = daemon.run(max_cycles=cycles)
    world.sample()
    world.close()
    notifier.close()
    p, rk = daemon.pipeline, daemon.ratekeeper
    result = {"status": status, "samples": world.samples, "loop_cycles": cycles, "cycles": p.cycles,
              "missed": rk.missed, "late_cycles": daemon.late_cycles, "late_frames": daemon.late_frames,
              "stalls": world.stalls, "frames_fed": feed.sent, "frames_in": p.frames_received,
              "frames_sent": p.frames_sent, "tx_by_pgn": {str(k): v for k, v in sorted(world.tx.items())},
              "tx_sources": {f"0x{k:02X}": v for k, v in sorted(world.tx_sources.items())},
              "notifications": dict(world.notes), "mcap_dropped": daemon.log.dropped,
              "mcap_error": daemon.log.error, "link": dict(daemon.link.counters),
              "rejected": dict(p.decoder.counters)}
    print(f"# loop done: {p.cycles} cycles in {world.samples[-1]['wall_s']:.0f} s wall, "
          f"{world.samples[-1]['cpu_s']:.0f} s CPU; {load_line()}; reading the MCAP segments back",
          flush=True)
    t0 = time.perf_counter()
    result["mcap"] = verify_all(daemon.log.paths, p.cycles, p.frames_received, p.frames_sent,
                                args.full_verify)
    result["verify_wall_s"] = time.perf_counter() - t0
    return result


# ----------------------------------------------------------------------------- the report


def hourly(samples: list[dict[str, float]], hour_s: float) -> list[dict[str, float]]:
    """The last sample of each simulated hour (and the first sample as hour 0)."""
    rows = [samples[0]]
    mark = hour_s
    for a, b in itertools.pairwise(samples):
        if a["sim_s"] < mark <= b["sim_s"]:
            rows.append(b)
            mark += hour_s
    if rows[-1] is not samples[-1]:
        rows.append(samples[-1])
    return rows


def report(r: dict[str, Any], args: argparse.Namespace) -> list[tuple[str, bool]]:
    s = r["samples"]
    hour_s = 3600.0 if args.hours >= 2 else args.hours * 3600 / 4  # short runs: quarters
    unit = "h" if hour_s == 3600 else f"×{hour_s:g} s"
    rows = hourly(s, hour_s)

    def bn(x: dict[str, float]) -> int:
        return int(x.get("blocks_net", x["blocks"]))

    print(f"\n## per simulated {'hour' if unit == 'h' else f'{hour_s:g} s'} (the last sample of each)")
    print(f"  {'sim':>6s} {'RSS MB':>7s} {'Δ':>6s} {'peak':>6s} {'blocks':>9s} {'Δ':>8s} {'fds':>4s} "
          f"{'thr':>4s} {'CPU s':>7s} {'wall s':>7s} {'µs/cyc':>7s} {'missed':>6s} {'segs':>4s}")
    for a, b in itertools.pairwise(rows):
        cyc = b["cycles"] - a["cycles"]
        print(f"  {b['sim_s'] / 3600:5.2f}h {b['rss_kb'] / 1024:7.1f} "
              f"{(b['rss_kb'] - a['rss_kb']) / 1024:+6.2f} "
              f"{b['peak_kb'] / 1024:6.1f} {bn(b):9,d} {bn(b) - bn(a):+8,d} {b['fds']:4d} "
              f"{b['threads']:4d} {b['cpu_s'] - a['cpu_s']:7.1f} {b['wall_s'] - a['wall_s']:7.1f} "
              f"{1e6 * (b['cpu_s'] - a['cpu_s']) / max(cyc, 1):7.0f} {b['missed']:6d} {b['segments']:4d}")
    verdicts: list[tuple[str, bool]] = []
    rss = [x["rss_kb"] / 1024 for x in s]
    first_h, last_h = rows[1]["rss_kb"] - rows[0]["rss_kb"], rows[-1]["rss_kb"] - rows[-2]["rss_kb"]
    after_first = (s[-1]["rss_kb"] - rows[1]["rss_kb"]) / 1024
    sim_h = s[-1]["sim_s"] / 3600
    print(f"\n## summary: {sim_h:.2f} simulated hours, {r['cycles']:,} estimator cycles, "
          f"{r['frames_in']:,} frames in, {r['frames_sent']:,} out; {load_line()}")
    ok = after_first <= FLAT_MB
    verdicts.append(("RSS flat", ok))
    print(f"  RSS MB: start {rss[0]:.1f}, after the first {unit} {rows[1]['rss_kb'] / 1024:.1f}, "
          f"end {rss[-1]:.1f}, max sampled {max(rss):.1f}, peak (ru_maxrss) {s[-1]['peak_kb'] / 1024:.1f}; "
          f"growth after the first {unit} {after_first:+.2f} MB "
          f"({after_first / max(sim_h - hour_s / 3600, 1e-9):+.3f} MB/h)  "
          f"(≤ {FLAT_MB:g} MB  {verdict(ok)})")
    ratio = f"{last_h / first_h:.2f}" if first_h > 0 else "n/a (first ≤ 0)"
    print(f"  RSS growth of the first {unit} (baseline, warm-up included) {first_h / 1024:+.2f} MB, "
          f"of the last {last_h / 1024:+.2f} MB: ratio last / first {ratio}")
    net = [x.get("blocks_net", x["blocks"]) for x in s]
    first_net = rows[1].get("blocks_net", rows[1]["blocks"])
    print(f"  Python allocated blocks, without the sampler's own records ({s[-1]['blocks'] - net[-1]:,} "
          f"blocks for {len(s)} samples): start {net[0]:,}, after the first {unit} {first_net:,}, "
          f"end {net[-1]:,} ({net[-1] - first_net:+,d} after the first {unit}), max {max(net):,}")
    # While the loop runs (the first sample is before the bus, the MCAP file and the notify
    # socket are open, the last after they are closed) neither may change at all.
    fds = [x["fds"] for x in s[1:-1]]
    thr = [x["threads"] for x in s[1:-1]]
    ok = max(fds) == min(fds) and max(thr) == min(thr)
    verdicts.append(("fds and threads flat", ok))
    print(f"  open fds: before the loop {s[0]['fds']}, during it min {min(fds)} max {max(fds)}, after it "
          f"{s[-1]['fds']}; threads: min {min(thr)}, max {max(thr)} (python threads "
          f"{max(x['py_threads'] for x in s)})  {verdict(ok)}")
    cpu_first = rows[1]["cpu_s"] - rows[0]["cpu_s"]
    cpu_last = rows[-1]["cpu_s"] - rows[-2]["cpu_s"]
    frac_last = (rows[-1]["sim_s"] - rows[-2]["sim_s"]) / (rows[1]["sim_s"] - rows[0]["sim_s"])
    print(f"  CPU per simulated {unit}: first {cpu_first:.0f} s, last {cpu_last / frac_last:.0f} s (ratio "
          f"{cpu_last / frac_last / cpu_first:.2f}); {1e6 * s[-1]['cpu_s'] / r['cycles']:.0f} µs per cycle = "
          f"{100 * s[-1]['cpu_s'] / s[-1]['sim_s']:.1f} % of one core at 100 Hz; "
          f"{s[-1]['sim_s'] / s[-1]['wall_s']:.1f}× real time by wall clock")
    expected = r["stalls"] * int(args.stall_ms * 1e6 // PERIOD_NS)
    ok = r["missed"] == expected and r["late_cycles"] == expected
    verdicts.append(("deadline misses counted", ok))
    print(f"  deadline misses: {r['stalls']} stalls of {args.stall_ms:g} ms injected = {expected} deadlines; "
          f"counted missed_deadlines {r['missed']}, late cycles {r['late_cycles']} (computed, not sent), "
          f"late frames {r['late_frames']}  {verdict(ok)}")
    lost = r["frames_fed"] - r["frames_in"]
    print(f"  frames: fed {r['frames_fed']:,}, received by the pipeline {r['frames_in']:,} (not received "
          f"{lost}: the ones still pending at the end); sent by the daemon {r['frames_sent']:,}, seen by the "
          f"peer {sum(r['tx_by_pgn'].values()):,} from {r['tx_sources']}")
    n = r["notifications"]
    print(f"  sd_notify: {n.get('WATCHDOG', 0):,} watchdog pings (one each {WATCHDOG_USEC / 2e6:g} s "
          f"expected: {int(s[-1]['sim_s'] / (WATCHDOG_USEC / 2e6)):,}), READY {n.get('READY', 0)}, STATUS "
          f"{n.get('STATUS', 0)}; MCAP dropped {r['mcap_dropped']}, error {r['mcap_error']}")
    m = r["mcap"]
    ok = not m["problems"] and r["mcap_dropped"] == 0
    verdicts.append(("MCAP segments readable", ok))
    print(f"  MCAP: {len(m['segments'])} segments, {m['bytes'] / 1e9:.2f} GB, {m['messages']:,} messages "
          f"(every chunk's CRC and message index checked) in {r['verify_wall_s']:.0f} s; "
          f"/estimate/forces {m['forces']:,} (= cycles {r['cycles']:,}), /can/frames {m['frames']:,}  "
          f"{verdict(ok)}")
    for p in m["problems"][:20]:
        print(f"    problem: {p}")
    return verdicts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=24.0, help="simulated hours (default 24)")
    ap.add_argument("--quick", action="store_true", help="six simulated minutes, 60 s segments")
    ap.add_argument("--segment-seconds", type=float, default=3600.0, help="[daemon] segment_seconds")
    ap.add_argument("--sample-seconds", type=float, default=60.0, help="simulated seconds between samples")
    ap.add_argument("--stall-every", type=float, default=600.0,
                    help="inject an oversleep every this many simulated seconds (0: never)")
    ap.add_argument("--stall-ms", type=float, default=35.0, help="length of each injected oversleep")
    ap.add_argument("--bus", choices=("virtual", "scripted"), default="virtual")
    ap.add_argument("--keep", type=Path, default=None, metavar="DIR",
                    help="write the MCAP segments here and keep them (default: a temporary folder)")
    ap.add_argument("--full-verify", action="store_true",
                    help="parse every message of every segment back (default: the first and last segment)")
    ap.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the raw figures here")
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="simulated scenarios (reused)")
    args = ap.parse_args()
    if args.quick:
        args.hours, args.segment_seconds, args.sample_seconds, args.stall_every = 0.1, 60.0, 10.0, 60.0
    print(f"# soak: {args.hours:g} simulated h; python {sys.version.split()[0]}, "
          f"python-can {can.__version__}")
    print(f"# at start: {load_line()}; {machine_line()}", flush=True)
    for name in SCENARIOS:
        scenario(name, args.cache)  # simulated before the measurement starts
    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        result = run(args, Path(tempfile.mkdtemp(prefix="soak-", dir=args.keep)))
    else:
        with tempfile.TemporaryDirectory(prefix="tyrewatch-soak-") as tmp:
            result = run(args, Path(tmp))
    verdicts = report(result, args)
    print("\n  " + ", ".join(f"{name} {verdict(ok)}" for name, ok in verdicts))
    print(f"# at end: {load_line()}")
    if args.json is not None:
        figures = {"args": {k: str(v) for k, v in vars(args).items()}, **result}
        args.json.write_text(json.dumps(figures, indent=1))


if __name__ == "__main__":
    main()
