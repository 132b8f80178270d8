"""The daemon's loop at 100 Hz: jitter, input-to-output latency, CPU, and RSS over a soak.

    python bench/bench_loop.py [--quick] [--seconds 60] [--soak-minutes 30] [--scenario dlc]
                               [--mcap on,off] [--shift-ms MS] [--breakdown] [--no-realtime]
                               [--no-soak] [--profile N] [--cache DIR]

Part 1, real time on python-can's ``virtual`` bus (as tests/daemon/test_run_virtual.py):
``tyrewatch.daemon.node.Daemon`` runs ``run()`` in a thread with the config of a bundled
scenario (simulated once into ``--cache``, see bench_replay.py) on a virtual channel, with
its MCAP log on (as the systemd unit runs it) and then off (``--mcap``). A second node on
the channel plays the scenario's ``drive.log`` on a thread at the log's pace, looped with
shifted times for ``--seconds``, its first frame at the phase of the 10 ms wall-clock grid
that the recording had (``--shift-ms`` moves it): all ~620 input frames/s, which with the
daemon's ~511 TFE_*, DM1 and status frames/s make ~1 130 frames/s on the bus. The same
node receives what the daemon sends, on another thread. Everything is one process, so
the three threads share the GIL: the figures include that contention, which a truck (the
peer is another ECU) does not have.

The daemon is subclassed only to record, per cycle, at entry to and exit from
``Daemon._cycle``: the monotonic and wall clocks, the thread's CPU clock, the deadline,
and the virtual-bus stamp of the newest frame the cycle applied. From those, after the
first ``WARMUP`` seconds (address claim, estimator convergence):

- **jitter**: |interval between the starts of consecutive cycles that send − 10 ms| (a
  missed deadline counts as the long interval it makes in the TFE_* stream), and the
  **start lag**: cycle start − its deadline (what the Ratekeeper reports; for a cycle
  caught up late, from its own deadline);
- **latency** (input to output): for each cycle that sent estimates, the virtual bus's
  timestamp of its TFE_LAT frame (taken when the daemon sends it, which is when the other
  node has it) − the virtual bus's timestamp of the newest input frame that cycle applied
  (taken when the peer sent it). The daemon applies at a cycle at t every frame stamped
  up to t − 1 ms (``APPLY_GUARD_NS``, so that live and replay agree), so this is
  (t − 1 ms − newest stamp: where the traffic happens to fall) + 1 ms (the guard) +
  (t → TFE_LAT: wake-up lag and the cycle's work), each printed;
- **CPU**: the daemon thread's CPU time (``time.thread_time``) over the wall time of the
  window, in % of one core; its CPU per cycle (entry to exit of ``_cycle``); and the whole
  process's (peer and receiver included) for comparison. ``--breakdown`` splits the
  thread's CPU by part of the loop (decode, step, MCAP, send ...).

Part 2, the soak (a child process, this file with ``--soak-worker``): the same daemon on a
simulated clock and a scripted bus, as tests/daemon/test_run_clocked.py does — the clock
moves only when the loop sleeps, so the loop runs as fast as the machine allows — for
``--soak-minutes`` of simulated time (default 30; the drive looped), MCAP log on. VmRSS
is sampled every 10 simulated seconds; printed: RSS before / warm (10 %) / end / peak, its
slope in MB per simulated hour, and the wall and CPU time per simulated hour.

Targets (issue 5, host): p99 jitter ≤ 1 ms, p99 latency ≤ 2 ms, CPU ≤ 15 % of one core,
no RSS growth (≤ 2 MB after warm-up over the soak). ``--profile N`` runs 60 simulated
seconds of the soak's loop under cProfile and prints its N costliest functions.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import pstats
import subprocess
import sys
import tempfile
import threading
import time
from functools import partial
from pathlib import Path
from typing import Any

import can

from bench_replay import DEFAULT_CACHE, load_line, machine_line, scenario, verdict
from bench_replay_memory import FLAT_MB, WARM_FRACTION, peak_rss_kb, slope_mb_per_hour, vm_rss_kb
from tyrewatch.config import Config, load_config
from tyrewatch.daemon.node import Daemon, Hooks
from tyrewatch.j1939.codec import database, parse_id
from tyrewatch.mcaplog import EstimateLog
from tyrewatch.pipeline import APPLY_GUARD_NS
from tyrewatch.sdnotify import Notifier

WARMUP = 2.0  # s of the real-time run not counted: address claim (0.25 s), convergence
PERIOD_NS = 10_000_000
TFE_LAT = database().group("TFE_LAT").pgn
TARGET_JITTER_MS = 1.0
TARGET_LATENCY_MS = 2.0
TARGET_CPU_PCT = 15.0


def bench_config(folder: Path, tmp: Path, channel: str) -> Config:
    path = tmp / "vehicle.toml"
    path.write_text(f'[bus]\ninterface = "virtual"\nchannel = "{channel}"\n'
                    + (folder / "vehicle.toml").read_text())
    return load_config(path)


def drive_frames(folder: Path) -> tuple[list[tuple[int, can.Message]], int, int]:
    """(ns after the first frame, a sendable copy) of the drive's frames; the period (ns,
    on the 10 ms grid) after which the drive repeats with every group's phase kept; and
    the first frame's phase in the 10 ms grid of the recording."""
    frames = list(can.LogReader(str(folder / "drive.log")))
    t0 = round(frames[0].timestamp * 1e6)
    out = [((round(m.timestamp * 1e6) - t0) * 1000,
            can.Message(arbitration_id=m.arbitration_id, data=bytes(m.data), is_extended_id=True))
           for m in frames if m.is_rx]
    period = -(-(out[-1][0] + PERIOD_NS) // PERIOD_NS) * PERIOD_NS
    return out, period, t0 * 1000 % PERIOD_NS


def pct(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    s = sorted(values)
    return s[min(len(s) - 1, round(q / 100 * (len(s) - 1)))]


# ------------------------------------------------------------------ part 1: real time


class CountingFile:
    """A file for EstimateLog that counts its writes, so a cycle that wrote an MCAP chunk
    can be told from one that did not (the once-a-second flush is the MCAP log's cost
    in the tail of the cycle times)."""

    def __init__(self, path: Path, counter: list[int]) -> None:
        self._f = path.open("wb")
        self._counter = counter

    def write(self, b: bytes) -> int:
        self._counter[0] += 1
        return self._f.write(b)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._f, name)


class ProbedDaemon(Daemon):
    """The daemon as it is, recording what each cycle did (a few µs per cycle).

    ``breakdown``: also the thread CPU time of each part of the loop (the parts are
    disjoint calls; each wrapper costs ~1 µs, so the figures run a little high)."""

    def __init__(self, config: Config, *, breakdown: bool = False, **kwargs: Any) -> None:
        self.writes = [0]  # MCAP file writes so far
        hooks = kwargs.get("hooks") or Hooks()
        hooks.log_factory = partial(EstimateLog, opener=lambda path: CountingFile(path, self.writes))
        kwargs["hooks"] = hooks
        super().__init__(config, **kwargs)
        self.rec: list[tuple[Any, ...]] = []
        self.parts: dict[str, list[int]] = {}
        self.parts_from: int | None = None  # index in ``rec`` from which ``parts`` count
        self._breakdown = breakdown
        self._newest = math.nan
        self._applied = 0
        receive = self.pipeline.receive

        def probed_receive(msg: can.Message) -> None:
            self._newest = msg.timestamp  # frames are applied oldest first
            self._applied += 1
            receive(msg)

        self.pipeline.receive = probed_receive  # type: ignore[method-assign]
        if breakdown:
            p = self.pipeline
            for part, obj, names in (
                    ("bus receive (drain)", self.link, ("drain",)),
                    ("decode", p.decoder, ("decode",)),
                    ("Estimator.handle", p.estimator, ("handle",)),
                    ("Estimator.step", p.estimator, ("step",)),
                    ("encode TFE_*", p.encoder, ("encode", "encode_status")),
                    ("bus send", self.link, ("send",)),
                    ("J1939 node (claim, DM1)", self.node, ("handle", "poll", "dm1")),
                    ("loop figures (diagnostics)", self, ("_loop_figures",)),
                    ("gc in the slack", self, ("_collect_garbage",))):
                for name in names:
                    self._wrap(part, obj, name)

    def _wrap(self, part: str, obj: Any, name: str) -> None:
        acc = self.parts.setdefault(part, [0, 0])
        inner = getattr(obj, name)
        clock = time.thread_time_ns

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                acc[0] += clock() - t0
                acc[1] += 1

        setattr(obj, name, timed)

    def _cycle(self, t_ns: int, now: float, missed: int, send: bool = True) -> None:
        if self._breakdown and self.log is not None and "MCAP log" not in self.parts:
            for name in ("frame", "inputs", "forces", "status", "diagnostics"):
                self._wrap("MCAP log", self.log, name)
        mono0, wall0, cpu0 = time.monotonic_ns(), time.time(), time.thread_time_ns()
        if self.parts_from is None and self.rec and mono0 >= self.rec[0][3] + WARMUP * 1e9:
            self.parts_from = len(self.rec)  # the breakdown counts the steady window only
            for acc in self.parts.values():
                acc[0] = acc[1] = 0
        deadline = self.ratekeeper.deadline_ns
        self._newest, self._applied = math.nan, 0
        writes = self.writes[0]
        super()._cycle(t_ns, now, missed, send)
        self.rec.append((t_ns, send, deadline, mono0, wall0, cpu0, time.thread_time_ns(), time.time(),
                         self._newest, self._applied, time.process_time_ns(), self.writes[0] > writes))


def play(bus: can.BusABC, frames: list[tuple[int, can.Message]], period: int, seconds: float,
         stop: threading.Event, sent: list[int], phase_ns: int) -> None:
    """Send ``frames`` at the log's pace, looped every ``period``, for ``seconds``: the
    first at ``phase_ns`` into a 10 ms period of the wall clock (the daemon's cycles are
    on that grid), so the traffic falls where it fell against the recording's cycles."""
    wall, mono = time.time_ns(), time.monotonic_ns()
    start_wall = -(-(wall + 50_000_000) // PERIOD_NS) * PERIOD_NS + phase_ns
    t0 = mono + (start_wall - wall)
    end = seconds * 1e9
    k = 0
    while not stop.is_set():
        for rel, msg in frames:
            due = k * period + rel
            if due > end or stop.is_set():
                return
            wait = due - (time.monotonic_ns() - t0)
            if wait > 0:
                time.sleep(wait / 1e9)
            bus.send(msg)
            sent[0] += 1
        k += 1


def listen(bus: can.BusABC, stop: threading.Event, got: list[tuple[float, int]]) -> None:
    while not stop.is_set():
        msg = bus.recv(0.05)
        if msg is not None:
            got.append((msg.timestamp, msg.arbitration_id))


def cpu_jiffies() -> tuple[int, int]:
    """(steal, all) CPU time of the machine so far, in jiffies (/proc/stat): on a shared
    virtual machine the hypervisor's steal shows in the jitter as nothing else does."""
    try:
        with open("/proc/stat") as f:
            fields = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return 0, 0
    # user nice system idle iowait irq softirq steal [guest guest_nice: inside user/nice]
    return (fields[7] if len(fields) > 7 else 0), sum(fields[:8])


def realtime(folder: Path, seconds: float, mcap: bool, shift_ms: float, breakdown: bool) -> dict[str, Any]:
    steal0, all0 = cpu_jiffies()
    frames, period, phase = drive_frames(folder)
    with tempfile.TemporaryDirectory(prefix="bench-loop-") as tmp_name:
        tmp = Path(tmp_name)
        config = bench_config(folder, tmp, f"bench-loop-{os.getpid()}")
        daemon = ProbedDaemon(config, breakdown=breakdown, mcap_dir=tmp if mcap else None,
                              command_line="bench_loop",
                              hooks=Hooks(notifier=Notifier(environ={})))
        # The other node: one bus object, sending from one thread and receiving on another
        # (so it never receives its own frames, as a real ECU would not).
        other = can.Bus(interface="virtual", channel=str(config.bus.channel))
        stop = threading.Event()
        got: list[tuple[float, int]] = []
        sent = [0]
        rss0 = vm_rss_kb()
        status: list[int] = []
        runner = threading.Thread(target=lambda: status.append(daemon.run()), name="daemon")
        receiver = threading.Thread(target=listen, args=(other, stop, got), name="receiver")
        runner.start()
        receiver.start()
        time.sleep(0.05)
        phase = (phase + round(shift_ms * 1e6)) % PERIOD_NS
        player = threading.Thread(target=play, args=(other, frames, period, seconds, stop, sent, phase),
                                  name="peer")
        player.start()
        player.join()
        time.sleep(0.05)
        daemon.request_stop()
        runner.join(5)
        stop.set()
        receiver.join()
        other.shutdown()
        rss1 = vm_rss_kb()
        assert status == [0], status
        mcap_bytes = sum(p.stat().st_size for p in daemon.log.paths) if daemon.log is not None else 0
    steal1, all1 = cpu_jiffies()
    return analyse(daemon, got, sent[0], rss0, rss1, mcap_bytes) | {
        "steal_pct": 100 * (steal1 - steal0) / (all1 - all0) if all1 > all0 else math.nan}


def analyse(daemon: ProbedDaemon, got: list[tuple[float, int]], peer_sent: int, rss0: int, rss1: int,
            mcap_bytes: int) -> dict[str, Any]:
    rec = daemon.rec
    start = rec[0][3] + WARMUP * 1e9
    steady = [r for r in rec if r[3] >= start]
    on_time = [r for r in steady if r[1]]
    # Jitter as whoever reads TFE_* sees it: between the starts of consecutive cycles that
    # send, so a deadline the loop missed (cycles skipped, or caught up unsent) counts as
    # the long period it is. The lag of a caught-up cycle is from its own deadline: that of
    # the cycle it was computed in less the cycles between them.
    jitter, lag = [], []
    prev_sent = None
    pending: list[tuple[Any, ...]] = []
    for r in steady:
        if not r[1]:
            pending.append(r)
            continue
        lag.append((r[3] - r[2]) / 1e6)
        lag += [(q[3] - (r[2] - (r[0] - q[0]))) / 1e6 for q in pending]
        pending = []
        if prev_sent is not None:
            jitter.append(abs(r[3] - prev_sent[3] - PERIOD_NS) / 1e6)
        prev_sent = r
    ours = [(t, i) for t, i in got if i & 0xFF == daemon.pipeline.encoder.source_address]
    lat_stamps = sorted(t for t, i in ours if parse_id(i).pgn == TFE_LAT)
    latency, phase, work = [], [], []
    j = 0
    for r in on_time:
        t_ns, wall0, wall1, newest = r[0], r[4], r[7], r[8]
        while j < len(lat_stamps) and lat_stamps[j] < wall0:
            j += 1
        if j == len(lat_stamps) or lat_stamps[j] > wall1 or not math.isfinite(newest):
            continue  # this cycle sent no TFE_LAT (claim still pending) or applied nothing
        tfe = lat_stamps[j]
        latency.append((tfe - newest) * 1e3)
        phase.append((t_ns / 1e9 - APPLY_GUARD_NS / 1e9 - newest) * 1e3)
        work.append((tfe - t_ns / 1e9) * 1e3)
    cycle_cpu = [(r[6] - r[5]) / 1e3 for r in steady]
    # The MCAP chunk (compress + write ~1 s of messages) is the largest once-a-second cost:
    # what the cycles that wrote one cost, and how much of the slow tail they are.
    flush_cpu = [us for r, us in zip(steady, cycle_cpu, strict=True) if r[11]]
    tail = pct(cycle_cpu, 99)
    slow = [r[11] for r, us in zip(steady, cycle_cpu, strict=True) if us >= tail]
    flushes = {"n": len(flush_cpu), "cpu_us": sum(flush_cpu) / len(flush_cpu) if flush_cpu else math.nan,
               "share_of_slowest": sum(slow) / len(slow) if slow else math.nan}
    first, last = steady[0], steady[-1]
    wall = (last[3] - first[3]) / 1e9
    window = (first[4], last[4])
    out_frames = sum(1 for t, _ in ours if window[0] <= t <= window[1])
    return {
        "cycles": len(steady), "on_time": len(on_time), "late_cycles": daemon.late_cycles,
        "missed": daemon.ratekeeper.missed, "late_frames": daemon.late_frames,
        "jitter": jitter, "lag": lag, "latency": latency, "phase": phase, "work": work,
        "cycle_cpu_us": cycle_cpu, "wall": wall, "flushes": flushes,
        "thread_cpu_pct": 100 * (last[5] - first[5]) / 1e9 / wall,
        "process_cpu_pct": 100 * (last[10] - first[10]) / 1e9 / wall,
        "in_per_s": sum(r[9] for r in steady) / wall, "out_per_s": out_frames / wall,
        "thread_cpu_per_cycle_us": (last[5] - first[5]) / 1e3 / (len(steady) - 1),
        "parts_us": {k: v[0] / 1e3 / (len(rec) - (daemon.parts_from or 0)) for k, v in daemon.parts.items()},
        "peer_sent": peer_sent, "rss0_mb": rss0 / 1024, "rss1_mb": rss1 / 1024, "mcap_bytes": mcap_bytes,
    }


def report_realtime(r: dict[str, Any], seconds: float, mcap: bool) -> list[tuple[str, bool]]:
    def three(xs: list[float]) -> str:
        return f"{pct(xs, 50):7.3f} {pct(xs, 99):7.3f} {max(xs, default=math.nan):7.3f}"

    print(f"\n## part 1: real time, virtual bus, {seconds:g} s ({r['wall']:.1f} s after {WARMUP:g} s "
          f"warm-up), MCAP {'on' if mcap else 'off'}; {load_line()}; the hypervisor's steal "
          f"{r['steal_pct']:.1f} % of the machine's CPU time over the run")
    print(f"  traffic: {r['in_per_s']:.0f} input frames/s applied, {r['out_per_s']:.0f} frames/s sent by the "
          f"daemon: {r['in_per_s'] + r['out_per_s']:.0f} frames/s on the bus")
    print(f"  cycles: {r['cycles']} ({r['on_time']} on time, {r['late_cycles']} late: computed, not sent); "
          f"missed deadlines {r['missed']}; frames later than the guard {r['late_frames']}")
    print(f"\n  {'figure (ms)':40s} {'p50':>7s} {'p99':>7s} {'max':>7s}  target")
    verdicts = []
    ok = pct(r["jitter"], 99) <= TARGET_JITTER_MS
    verdicts.append(("p99 jitter", ok))
    print(f"  {'period jitter |Δstart − 10 ms| (sent)':40s} {three(r['jitter'])}  "
          f"p99 ≤ {TARGET_JITTER_MS:g} ms  {verdict(ok)}")
    print(f"  {'start lag (start − deadline)':40s} {three(r['lag'])}")
    ok = pct(r["latency"], 99) <= TARGET_LATENCY_MS
    verdicts.append(("p99 latency", ok))
    print(f"  {'latency: newest input sent → TFE_LAT':40s} {three(r['latency'])}  "
          f"p99 ≤ {TARGET_LATENCY_MS:g} ms  {verdict(ok)}")
    print(f"  {'  = newest input → cutoff (t − 1 ms)':40s} {three(r['phase'])}  "
          f"(over {len(r['latency'])} cycles)")
    print(f"  {'  + the guard (APPLY_GUARD_NS)':40s} {1.0:7.3f} {1.0:7.3f} {1.0:7.3f}")
    print(f"  {'  + deadline t → TFE_LAT sent':40s} {three(r['work'])}")
    cpu = r["thread_cpu_pct"]
    ok = cpu <= TARGET_CPU_PCT
    verdicts.append(("CPU", ok))
    print(f"\n  CPU of the daemon thread: {cpu:.1f} % of one core (≤ {TARGET_CPU_PCT:g} %  {verdict(ok)}); "
          f"per cycle (_cycle) p50 {pct(r['cycle_cpu_us'], 50):.0f} µs, "
          f"p99 {pct(r['cycle_cpu_us'], 99):.0f} µs; whole process (peer, receiver) "
          f"{r['process_cpu_pct']:.1f} %")
    f = r["flushes"]
    if f["n"]:
        print(f"  cycles that wrote an MCAP chunk: {f['n']} (one a second), {f['cpu_us']:.0f} µs CPU each; "
              f"{100 * f['share_of_slowest']:.0f} % of the 1 % costliest cycles")
    print(f"  RSS of the process {r['rss0_mb']:.1f} → {r['rss1_mb']:.1f} MB"
          + (f"; MCAP {r['mcap_bytes'] / 1e6:.1f} MB" if mcap else ""))
    if r["parts_us"]:
        total = r["thread_cpu_per_cycle_us"]
        print(f"\n  where the daemon thread's {total:.0f} µs of CPU per cycle go (--breakdown):")
        for part, us in sorted(r["parts_us"].items(), key=lambda kv: -kv[1]):
            print(f"    {part:34s} {us:7.1f} µs  {100 * us / total:5.1f} %")
        rest = total - sum(r["parts_us"].values())
        print(f"    {'the rest (pipeline, loop, service)':34s} {rest:7.1f} µs  {100 * rest / total:5.1f} %")
    return verdicts


# ---------------------------------------------------------------------- part 2: the soak

WALL0 = 1_797_000_000_000_000_000  # ns: the simulated run's wall clock at its start
MONO0 = 5_000_000_000


class SimWorld:
    """Simulated clock and a scripted bus playing the drive looped (made lazily: an hour
    of frames as objects would be a gigabyte, and would be the memory measured)."""

    def __init__(self, frames: list[tuple[int, can.Message]], period: int, every: int) -> None:
        self.mono = MONO0
        self.frames, self.period = frames, period
        self.k = self.i = 0
        self.start = WALL0 + 500_000_000  # the drive starts after the address claim
        self.every = every
        self.sleeps = 0
        self.samples: list[tuple[float, float, float, int]] = []
        self.t_wall, self.t_cpu = time.perf_counter(), time.process_time()

    def monotonic_ns(self) -> int:
        return self.mono

    def wall_ns(self) -> int:
        return self.mono - MONO0 + WALL0

    def sleep(self, seconds: float) -> None:
        self.mono += round(seconds * 1e9)
        self.sleeps += 1
        if self.sleeps % self.every == 0:
            self.sample()

    def sample(self) -> None:
        self.samples.append(((self.mono - MONO0) / 1e9, time.perf_counter() - self.t_wall,
                             time.process_time() - self.t_cpu, vm_rss_kb()))

    def next_frame(self) -> can.Message | None:
        rel, msg = self.frames[self.i]
        t = self.start + self.k * self.period + rel
        if t > self.wall_ns():
            return None
        self.i += 1
        if self.i == len(self.frames):
            self.i, self.k = 0, self.k + 1
        return can.Message(timestamp=t / 1e9, arbitration_id=msg.arbitration_id, data=msg.data,
                           is_extended_id=True)


class ScriptedBus:
    def __init__(self, world: SimWorld, **_: Any) -> None:
        self.world = world

    def recv(self, timeout: float | None = None) -> can.Message | None:
        return self.world.next_frame()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def shutdown(self) -> None:
        pass


def soak_worker(folder: Path, minutes: float, mcap: bool, profile_top: int) -> None:
    frames, period, _ = drive_frames(folder)
    world = SimWorld(frames, period, every=1000)
    with tempfile.TemporaryDirectory(prefix="bench-soak-") as tmp_name:
        tmp = Path(tmp_name)
        config = bench_config(folder, tmp, "bench-soak")
        hooks = Hooks(bus_factory=partial(ScriptedBus, world), monotonic_ns=world.monotonic_ns,
                      wall_ns=world.wall_ns, sleep=world.sleep, notifier=Notifier(environ={}))
        daemon = Daemon(config, mcap_dir=tmp if mcap else None, command_line="bench_loop soak", hooks=hooks)
        before = vm_rss_kb()
        world.t_wall, world.t_cpu = time.perf_counter(), time.process_time()
        world.sample()
        cycles = round(minutes * 60 * 100)
        if profile_top:
            prof = cProfile.Profile()
            prof.runcall(daemon.run, max_cycles=cycles)
            text = io.StringIO()
            pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(profile_top)
            body = text.getvalue()
            print(body[body.find("   ncalls"):].rstrip(), file=sys.stderr)
        else:
            daemon.run(max_cycles=cycles)
        world.sample()
        mcap_bytes = sum(p.stat().st_size for p in daemon.log.paths) if daemon.log is not None else 0
    json.dump({"before_kb": before, "peak_kb": peak_rss_kb(), "samples": world.samples, "cycles": cycles,
               "missed": daemon.ratekeeper.missed, "late_frames": daemon.late_frames,
               "mcap_bytes": mcap_bytes, "frames_in": daemon.pipeline.frames_received}, sys.stdout)


def soak(folder: Path, minutes: float, mcap: bool, profile_top: int = 0) -> dict[str, Any]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--soak-worker", str(folder), str(minutes),
           "1" if mcap else "0", str(profile_top)]
    done = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True)
    return json.loads(done.stdout)


def report_soak(r: dict[str, Any], minutes: float, mcap: bool) -> list[tuple[str, bool]]:
    samples = r["samples"]
    sim, wall, cpu = samples[-1][0], samples[-1][1], samples[-1][2]
    series = [(s, kb / 1024) for s, _, _, kb in samples]
    rest = [(s, mb) for s, mb in series if s >= WARM_FRACTION * sim]
    warm, end = rest[0][1], series[-1][1]
    slope = slope_mb_per_hour(rest)
    peak = max(r["peak_kb"] / 1024, max(mb for _, mb in series))
    growth = end - warm
    ok = growth <= FLAT_MB and not slope * sim / 3600 > FLAT_MB
    print(f"\n## part 2: soak on a simulated clock, {minutes:g} simulated min, "
          f"MCAP {'on' if mcap else 'off'}; {load_line()}")
    print(f"  {r['cycles']} cycles, {r['frames_in']} frames in, missed deadlines {r['missed']}, "
          f"late frames {r['late_frames']}" + (f", MCAP {r['mcap_bytes'] / 1e6:.0f} MB" if mcap else ""))
    print(f"  time per simulated hour: wall {wall / sim * 3600:.0f} s, CPU {cpu / sim * 3600:.0f} s "
          f"({sim / cpu:.1f}× real time by CPU; {1e6 * cpu / r['cycles']:.0f} µs CPU per cycle = "
          f"{100 * cpu / sim:.1f} % of one core at 100 Hz)")
    print(f"  RSS MB: before {r['before_kb'] / 1024:.1f}, warm {warm:.1f}, end {end:.1f}, peak {peak:.1f}; "
          f"growth after warm-up {growth:+.2f} MB, slope {slope:+.2f} MB/h  "
          f"(flat: ≤ {FLAT_MB:g} MB  {verdict(ok)})")
    return [("RSS flat", ok)]


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--soak-worker":
        soak_worker(Path(sys.argv[2]), float(sys.argv[3]), sys.argv[4] == "1", int(sys.argv[5]))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="6 s real time, a 2-minute soak")
    ap.add_argument("--seconds", type=float, default=60.0, help="real-time run length")
    ap.add_argument("--soak-minutes", type=float, default=30.0, help="simulated minutes of the soak")
    ap.add_argument("--scenario", default="dlc")
    ap.add_argument("--mcap", default=None, metavar="on,off",
                    help="real-time runs with the MCAP log on and/or off (default: on,off; --quick: on)")
    ap.add_argument("--shift-ms", type=float, default=0.0,
                    help="move the input traffic this far against the daemon's cycle grid (default: "
                         "where the recording has it)")
    ap.add_argument("--breakdown", action="store_true", help="time each part of the loop (real time)")
    ap.add_argument("--no-realtime", action="store_true")
    ap.add_argument("--no-soak", action="store_true")
    ap.add_argument("--profile", type=int, default=0, metavar="N",
                    help="profile 60 simulated s of the loop, print the N costliest functions")
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="simulated scenarios (reused)")
    args = ap.parse_args()
    import tyrewatch.estimator.core as core

    if args.breakdown and not core.__file__.endswith(".py"):
        # It times each part by replacing the part's methods on its instance, which the
        # compiled estimator's native classes do not allow.
        ap.error(f"--breakdown needs the interpreted estimator; this one is compiled ({core.__file__})")
    seconds = 6.0 if args.quick else args.seconds
    minutes = 2.0 if args.quick else args.soak_minutes
    mcap_modes = [m == "on" for m in (args.mcap or ("on" if args.quick else "on,off")).split(",")]
    folder = scenario(args.scenario, args.cache)
    print(f"# bench_loop: {args.scenario}, 100 Hz; python {sys.version.split()[0]}, "
          f"python-can {can.__version__}")
    print(f"# at start: {load_line()}; {machine_line()}")
    verdicts: list[tuple[str, bool]] = []
    if not args.no_realtime:
        for mcap in mcap_modes:
            result = realtime(folder, seconds, mcap, args.shift_ms, args.breakdown)
            found = report_realtime(result, seconds, mcap)
            verdicts += [(f"{name} (MCAP {'on' if mcap else 'off'})", ok) for name, ok in found]
    mcap = mcap_modes[0]
    if not args.no_soak:
        verdicts += report_soak(soak(folder, minutes, mcap), minutes, mcap)
    if args.profile:
        print(f"\n# cProfile of 60 simulated s of the loop (own time; proportions, not µs); {load_line()}",
              flush=True)
        soak(folder, 1.0, mcap, args.profile)
    print("\n  " + ", ".join(f"{name} {verdict(ok)}" for name, ok in verdicts))
    print(f"# at end: {load_line()}")


if __name__ == "__main__":
    main()
