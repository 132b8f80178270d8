"""Memory of replaying a one-hour recording: RSS over log time, in a child process.

    python bench/bench_replay_memory.py [--quick] [--minutes 60] [--source straight_rough]
                                        [--modes read,plain,mcap] [--every 1000] [--cli]
                                        [--cache DIR]

The recording: a bundled scenario's ``drive.log`` (simulated once into ``--cache``, see
bench_replay.py) repeated end to end with shifted timestamps into a candump -L file of
``--minutes`` (default 60; ``--quick``: 2), written once into the cache and reused. Each
repetition starts on the 10 ms grid where the previous one would have gone on, so every
group keeps its rate and phase; at the joins the inputs jump (the estimator sees a
truck that teleports every ~25 s, which costs it nothing in memory but a few cycles of
degraded state). straight_rough by default: it starts and ends at the same speed.

Each mode runs in a fresh child (this file with ``--worker``), so no earlier run's
memory counts; it samples its own VmRSS (``/proc/self/status``) and peak RSS
(``getrusage`` ``ru_maxrss``) before the replay (interpreter, numpy, cantools, the DBC
loaded) and every ``--every`` estimator cycles (default 1000 = 10 s of log):

- ``read``: ``tyrewatch.logs.open_log`` over the file, nothing kept — the baseline;
- ``plain``: what ``tyrewatch replay LOG --config F`` runs (reader, ``Pipeline``,
  ``replay_frames``, ``Summary``), no MCAP;
- ``mcap``: the same with the full ``EstimateLog`` (``--mcap OUT``), into a temporary file.

``--cli`` also runs ``python -m tyrewatch replay LOG --config F --mcap OUT --quiet`` end to
end, its VmRSS polled by this process every 0.5 s and its peak from ``wait4``.

Printed per mode: RSS before the replay, after 10 % of the log (warm: caches and lazily
built tables in place), at the end, the peak, the least-squares slope of VmRSS over the
rest of the log in MB per hour of log, CPU seconds; the target (peak ≤ 150 MB, flat:
growth after warm-up ≤ 2 MB, by the last sample and by the fitted slope over the run's
length: 2 MB/h for the hour) with PASS/MISS, and the peak's ratio to the read-only
baseline's.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_replay import DEFAULT_CACHE, load_line, machine_line, scenario, verdict

TARGET_MB = 150.0
FLAT_MB = 2.0  # growth after warm-up over the run, and slope per hour of log
WARM_FRACTION = 0.1
CYCLE_US = 10_000


# ------------------------------------------------------------------------ the recording


def _stamp_us(line: str) -> int:
    """The timestamp of a candump -L line, in integer µs (no float drift over an hour)."""
    sec, frac = line[1:line.index(")")].split(".")
    return int(sec) * 1_000_000 + int(frac.ljust(6, "0")[:6])


def long_log(source: Path, minutes: float, out: Path) -> Path:
    """``source`` repeated to ``minutes`` of log (made once; kept while it is newer than
    ``source``, which ``scenario`` re-simulates when the truck's description changed)."""
    if out.exists() and out.stat().st_mtime >= source.stat().st_mtime:
        return out
    lines = [ln for ln in source.read_text().splitlines() if ln.startswith("(")]
    stamps = [_stamp_us(ln) for ln in lines]
    first = stamps[0]
    rest = [ln[ln.index(")"):] for ln in lines]
    # On the 10 ms grid one period after the last frame: rates and phases go on unchanged.
    period = -(-(stamps[-1] - first + CYCLE_US) // CYCLE_US) * CYCLE_US
    end = round(minutes * 60e6)
    partial = out.with_name(out.name + ".partial")
    with partial.open("w", encoding="ascii") as f:
        for k in range(math.ceil(end / period)):
            base = first + k * period
            chunk = []
            for t, tail in zip(stamps, rest, strict=True):
                t += base - first
                if t - first >= end:
                    break
                chunk.append(f"({t // 1_000_000}.{t % 1_000_000:06d}{tail}\n")
            f.writelines(chunk)
    partial.rename(out)
    return out


# ------------------------------------------------------------------------------ the child


def vm_rss_kb() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def peak_rss_kb() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kB on Linux


def worker(log: Path, config_path: Path, mode: str, every: int) -> None:
    """One replay in this process; prints a JSON object of samples on stdout."""
    from tyrewatch import __version__
    from tyrewatch.config import load_config
    from tyrewatch.logs import open_log
    from tyrewatch.mcaplog import EstimateLog
    from tyrewatch.pipeline import Pipeline, replay_frames
    from tyrewatch.summary import Summary

    config = load_config(config_path)
    samples: list[tuple[float, float, int]] = []  # (s of log, CPU s, VmRSS kB)
    out: dict[str, Any] = {"mode": mode}
    with tempfile.TemporaryDirectory(prefix="bench-memory-") as tmp:
        estimate_log = None
        if mode == "mcap":
            estimate_log = EstimateLog(Path(tmp) / "estimates.mcap", metadata={
                "version": __version__, "config": config.source_text, "command_line": "bench_replay_memory"})
        p = Pipeline(config, log=estimate_log, transmit=config.bus.transmit)
        out["before_kb"] = vm_rss_kb()
        samples.append((0.0, time.process_time(), out["before_kb"]))
        cpu0 = time.process_time()
        if mode == "read":
            first = None
            for i, msg in enumerate(open_log(log)):
                if first is None:
                    first = msg.timestamp
                # ~6.2 frames per 10 ms cycle in the bundled drives
                if i % (6 * every) == 0:
                    samples.append((msg.timestamp - first, time.process_time(), vm_rss_kb()))
            out["seconds"] = msg.timestamp - (first or 0.0)
        else:
            summary = Summary(p.period_ns)
            for t_ns, estimate in replay_frames(open_log(log), p):
                summary.add(t_ns, estimate)
                if summary.cycles % every == 0:
                    samples.append((summary.seconds, time.process_time(), vm_rss_kb()))
            if estimate_log is not None:
                estimate_log.close()
                out["mcap_bytes"] = sum(q.stat().st_size for q in estimate_log.paths)
            out["seconds"] = summary.seconds
            out["valid_fraction"] = summary.valid_fraction
        out["cpu"] = time.process_time() - cpu0
        samples.append((out["seconds"], time.process_time(), vm_rss_kb()))
    out["peak_kb"] = peak_rss_kb()
    out["samples"] = samples
    json.dump(out, sys.stdout)


# ------------------------------------------------------------------------------ analysis


def slope_mb_per_hour(points: list[tuple[float, float]]) -> float:
    """Least-squares slope of (s of log, MB) in MB per hour."""
    if len(points) < 3:
        return float("nan")
    n = len(points)
    mx = sum(x for x, _ in points) / n
    my = sum(y for _, y in points) / n
    sxx = sum((x - mx) ** 2 for x, _ in points)
    sxy = sum((x - mx) * (y - my) for x, y in points)
    return sxy / sxx * 3600 if sxx else float("nan")


def judge(name: str, before_mb: float | None, series: list[tuple[float, float]], peak_mb: float,
          seconds: float, cpu: float | None, baseline_peak: float | None) -> bool:
    """Print one row; True when the target is met."""
    warm_at = WARM_FRACTION * seconds
    rest = [(t, mb) for t, mb in series if t >= warm_at]
    warm = rest[0][1] if rest else series[-1][1]
    end = series[-1][1]
    slope = slope_mb_per_hour(rest)
    growth = end - warm
    # Over the run's own length: a 2-minute run cannot say what an hour does.
    flat = growth <= FLAT_MB and not slope * seconds / 3600 > FLAT_MB
    ok = peak_mb <= TARGET_MB and flat
    ratio = f"{peak_mb / baseline_peak:5.2f}×" if baseline_peak else "    —"
    speed = f"{seconds / cpu:6.1f}×" if cpu else "     —"
    before = f"{before_mb:7.1f}" if before_mb is not None else f"{'—':>7s}"
    print(f"  {name:12s} {before} {warm:7.1f} {end:7.1f} {peak_mb:7.1f} {growth:+7.2f} {slope:+8.2f} "
          f"{ratio} {cpu or 0.0:7.1f} {speed}  ≤ {TARGET_MB:.0f} MB, flat  {verdict(ok)}")
    return ok


def run_worker(log: Path, config: Path, mode: str, every: int) -> dict[str, Any]:
    cmd = [sys.executable, __file__, "--worker", str(log), str(config), mode, str(every)]
    done = subprocess.run(cmd, check=True, stdout=subprocess.PIPE, text=True)
    return json.loads(done.stdout)


def run_cli(log: Path, config: Path, seconds: float) -> tuple[list[tuple[float, float]], float, float]:
    """(series of (s of log, MB), peak MB, child CPU s) of the CLI
    with --mcap; log time estimated from wall time (the replay proceeds at a steady pace)."""
    with tempfile.TemporaryDirectory(prefix="bench-memory-cli-") as tmp:
        cmd = [sys.executable, "-m", "tyrewatch", "replay", str(log), "--config", str(config),
               "--mcap", str(Path(tmp) / "cli.mcap"), "--quiet"]
        t0 = time.monotonic()
        child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
        polls: list[tuple[float, float]] = []
        status = Path(f"/proc/{child.pid}/status")
        while True:
            # wait4, not Popen.poll: its rusage is this child's own (RUSAGE_CHILDREN's
            # peak would be the largest of every child so far, the workers included).
            pid, code, usage = os.wait4(child.pid, os.WNOHANG)
            if pid:
                break
            try:
                for line in status.read_text().splitlines():
                    if line.startswith("VmRSS:"):
                        polls.append((time.monotonic() - t0, int(line.split()[1]) / 1024))
            except (FileNotFoundError, ProcessLookupError):
                pass
            time.sleep(0.5)
        child.returncode = os.waitstatus_to_exitcode(code)
        wall = time.monotonic() - t0
    if child.returncode:
        raise SystemExit(f"{' '.join(cmd)}: exit status {child.returncode}")
    series = [(t / wall * seconds, mb) for t, mb in polls]
    return series, usage.ru_maxrss / 1024, usage.ru_utime + usage.ru_stime


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--worker":
        worker(Path(sys.argv[2]), Path(sys.argv[3]), sys.argv[4], int(sys.argv[5]))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a 2-minute recording, read and mcap modes")
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--source", default="straight_rough", help="the scenario repeated")
    ap.add_argument("--modes", default="read,plain,mcap")
    ap.add_argument("--every", type=int, default=1000, help="cycles between samples")
    ap.add_argument("--cli", action="store_true", help="also the CLI end to end with --mcap")
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="simulated scenarios (reused)")
    args = ap.parse_args()
    minutes = 2.0 if args.quick else args.minutes
    modes = ["read", "mcap"] if args.quick else args.modes.split(",")
    every = 100 if args.quick else args.every
    folder = scenario(args.source, args.cache)
    t0 = time.monotonic()
    log = long_log(folder / "drive.log", minutes, args.cache / f"{args.source}-{minutes:g}min.log")
    made = time.monotonic() - t0
    config = folder / "vehicle.toml"
    print(f"# bench_replay_memory: {log.name} ({log.stat().st_size / 1e6:.0f} MB, {minutes:g} min of "
          f"{args.source} repeated{f'; written in {made:.0f} s' if made > 1 else ''}), samples every "
          f"{every} cycles; python {sys.version.split()[0]}")
    print(f"# at start: {load_line()}; {machine_line()}")
    print(f"\n  {'mode':12s} {'before':>7s} {'warm':>7s} {'end':>7s} {'peak':>7s} {'growth':>7s} "
          f"{'MB/h':>8s} {'÷read':>6s} {'CPU s':>7s} {'speed':>7s}  target (MB of RSS)")
    baseline = None
    results = []
    for mode in modes:
        r = run_worker(log, config, mode, every)
        series = [(t, kb / 1024) for t, _, kb in r["samples"]]
        peak = max(r["peak_kb"] / 1024, max(mb for _, mb in series))
        ok = judge(mode, r["before_kb"] / 1024, series, peak, r["seconds"], r["cpu"],
                   baseline if mode != "read" else None)
        if mode == "read":
            baseline = peak
        results.append((mode, ok, r))
    if args.cli:
        seconds = results[-1][2]["seconds"] if results else minutes * 60
        series, peak, cpu = run_cli(log, config, seconds)
        # No "before" for the CLI: its first poll is the interpreter still starting.
        judge("CLI --mcap", None, series, peak, seconds, cpu, baseline)
    print()
    for mode, _, r in results:
        if "mcap_bytes" in r:
            print(f"  {mode}: MCAP file {r['mcap_bytes'] / 1e6:.0f} MB "
                  f"({r['mcap_bytes'] / r['seconds'] * 3600 / 1e6:.0f} MB per hour of log)")
        if "valid_fraction" in r:
            print(f"  {mode}: estimate valid {100 * r['valid_fraction']:.1f} % of cycles (the joins of the "
                  "repeated drive cost a few each)")
    if args.quick:
        print(f"\n  (a {minutes:g}-minute run: the slope is extrapolated from minutes, indicative only)")
    print(f"\n# at end: {load_line()}")


if __name__ == "__main__":
    main()
