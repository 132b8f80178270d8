"""Replay speed as a multiple of real time, against reading the log alone in the same run.

    python bench/bench_replay.py [--quick] [--scenarios dlc,...] [--rounds 3] [--cache DIR]
                                 [--no-cli] [--profile N]

For each bundled scenario (``tyrewatch simulate SCENARIO``, made once into ``--cache``,
default ``<tmp>/tyrewatch-bench``, and reused by every bench that takes ``--cache``),
five in-process variants over its ``drive.log``, each a fresh object, round robin so a
change in the machine's load hits all alike, best of ``--rounds`` by CPU time (user +
system of this process; the machine is shared and wall time would include other jobs):

- ``read python-can``: ``can.LogReader`` over the file, nothing else (the baseline);
- ``read tyrewatch``: ``tyrewatch.logs.open_log``, the reader ``tyrewatch replay`` uses
  (python-can's parser plus damage accounting and timestamp normalisation);
- ``+ receive``: every frame through ``Pipeline.receive`` (decode + ``Estimator.handle``),
  no estimator cycle;
- ``pipeline``: ``replay_frames`` with a ``Pipeline`` and a ``Summary``, as
  ``tyrewatch replay`` runs it without ``--mcap`` (cycles, TFE_* encoding included);
- ``pipeline + MCAP``: the same with a ``tyrewatch.mcaplog.EstimateLog`` (the full log:
  every frame, /inputs, /estimate/*, /diagnostics; closed inside the timing).

Then the CLI end to end (``python -m tyrewatch replay LOG --config vehicle.toml --quiet``
with and without ``--mcap``), timed by the child's CPU time, interpreter start-up and
imports included; the start-up alone (the same imports, no replay) is timed beside it.

Printed: CPU seconds, the log's duration over CPU seconds (× real time), the ratio to the
python-can read, the targets (≥ 200× without MCAP, ≥ 50× with it) with PASS/MISS, and the
cost per second of log split into read / receive / cycles / MCAP. ``--profile N`` prints the
N costliest functions (cProfile, own time) of the first scenario's pipeline and MCAP runs.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import timeit
from collections.abc import Callable, Iterable
from pathlib import Path

import can

from tyrewatch import __version__
from tyrewatch.config import Config, load_config
from tyrewatch.logs import open_log
from tyrewatch.mcaplog import EstimateLog
from tyrewatch.pipeline import Pipeline, replay_frames
from tyrewatch.sim.bundle import is_current
from tyrewatch.summary import Summary

SCENARIOS = ("dlc", "brake_turn", "step_steer", "sine_sweep", "straight_rough")
DEFAULT_CACHE = Path(tempfile.gettempdir()) / "tyrewatch-bench"
TARGET_PLAIN = 200.0  # × real time, without MCAP (issue 4)
TARGET_MCAP = 50.0  # × real time, with the full MCAP log
#: What ``tyrewatch replay`` imports before it reads a frame: the CLI start-up cost.
STARTUP_IMPORTS = ("import tyrewatch.cli, tyrewatch.commands.replay, tyrewatch.logs, tyrewatch.pipeline, "
                   "tyrewatch.mcaplog, tyrewatch.summary")


# ------------------------------------------------------------- shared with the other benches


def scenario(name: str, cache: Path) -> Path:
    """The folder ``tyrewatch simulate name`` wrote, simulated on first use (~15-40 s).

    Simulated in a child process into a side folder renamed when complete, so a bench
    interrupted mid-simulation never leaves a half-written cache behind, and the
    simulator's memory never counts in this process's figures."""
    folder = cache / name
    if is_current(folder, name):  # else missing, or simulated for another truck description
        return folder
    cache.mkdir(parents=True, exist_ok=True)
    partial = cache / f"{name}.partial"
    shutil.rmtree(partial, ignore_errors=True)
    print(f"# simulating {name} into {folder} (once; reused with --cache)", flush=True)
    subprocess.run([sys.executable, "-m", "tyrewatch", "simulate", name, "--out", str(partial), "--quiet"],
                   check=True)
    shutil.rmtree(folder, ignore_errors=True)
    partial.rename(folder)
    return folder


def load_line() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} / {five:.2f} / {fifteen:.2f} (1 / 5 / 15 min) on {os.cpu_count()} CPUs"


def machine_line() -> str:
    """How fast the (shared) machine runs plain Python right now: a figure to compare
    runs by, since another tenant's load slows every benchmark alike."""
    best = min(timeit.repeat("a * b + a", "a, b = 1.5, 2.5", number=200_000, repeat=5)) / 200_000
    return f"float a*b+a {best * 1e9:.0f} ns"


def verdict(ok: bool) -> str:
    return "PASS" if ok else "MISS"


def cpu_seconds() -> float:
    """User + system CPU of this process (all threads)."""
    return time.process_time()


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def log_span(frames: Iterable[can.Message]) -> tuple[int, float]:
    """(frames, seconds from the first to the last timestamp)."""
    n, first, last = 0, None, 0.0
    for m in frames:
        n += 1
        if first is None:
            first = m.timestamp
        last = m.timestamp
    return n, last - (first or 0.0)


# ------------------------------------------------------------------------------ variants


def read_python_can(path: Path, config: Config, tmp: Path) -> int:
    return sum(1 for _ in can.LogReader(str(path)))


def read_tyrewatch(path: Path, config: Config, tmp: Path) -> int:
    return sum(1 for _ in open_log(path))


def receive_only(path: Path, config: Config, tmp: Path) -> int:
    p = Pipeline(config, transmit=config.bus.transmit)
    receive = p.receive
    for m in open_log(path):
        if m.is_rx:
            receive(m)
    return p.frames_received


def pipeline(path: Path, config: Config, tmp: Path, log: EstimateLog | None = None) -> int:
    """What ``tyrewatch replay`` does per frame and cycle (no CSV, no report lines)."""
    p = Pipeline(config, log=log, transmit=config.bus.transmit)
    summary = Summary(p.period_ns)
    try:
        for t_ns, estimate in replay_frames(open_log(path), p):
            summary.add(t_ns, estimate)
    finally:
        if log is not None:
            log.close()
    return summary.cycles


def pipeline_mcap(path: Path, config: Config, tmp: Path) -> int:
    log = EstimateLog(tmp / "estimates.mcap", metadata={
        "version": __version__, "config": config.source_text, "command_line": "bench_replay"})
    return pipeline(path, config, tmp, log)


VARIANTS: dict[str, Callable[[Path, Config, Path], int]] = {
    "read python-can": read_python_can,
    "read tyrewatch": read_tyrewatch,
    "+ receive": receive_only,
    "pipeline": pipeline,
    "pipeline + MCAP": pipeline_mcap,
}


def time_variants(path: Path, config: Config, rounds: int, tmp: Path) -> tuple[dict[str, float], int]:
    """Best CPU seconds of each variant over ``rounds`` round-robin rounds; cycles run."""
    best = dict.fromkeys(VARIANTS, float("inf"))
    cycles = 0
    for _ in range(rounds):
        for name, run in VARIANTS.items():
            t0 = cpu_seconds()
            n = run(path, config, tmp)
            best[name] = min(best[name], cpu_seconds() - t0)
            if name == "pipeline":
                cycles = n
    return best, cycles


def time_cli(path: Path, folder: Path, tmp: Path) -> dict[str, float]:
    """Child CPU seconds of the CLI without and with ``--mcap``, and of the start-up alone."""
    base = [sys.executable, "-m", "tyrewatch", "replay", str(path), "--config", str(folder / "vehicle.toml"),
            "--quiet"]
    commands = {"CLI start-up only": [sys.executable, "-c", STARTUP_IMPORTS],
                "CLI replay": base,
                "CLI replay --mcap": [*base, "--mcap", str(tmp / "cli.mcap")]}
    out = {}
    for name, cmd in commands.items():
        t0 = children_cpu()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        out[name] = children_cpu() - t0
    return out


def profile(path: Path, config: Config, tmp: Path, top: int) -> None:
    for name in ("pipeline", "pipeline + MCAP"):
        prof = cProfile.Profile()
        prof.runcall(VARIANTS[name], path, config, tmp)
        text = io.StringIO()
        pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(top)
        print(f"\n# cProfile of {name!r} on {path.parent.name} (own time; the profiler inflates "
              "every call, so read proportions, not µs)")
        body = text.getvalue()
        print(body[body.find("   ncalls"):].rstrip())


# ------------------------------------------------------------------------------ report


def row(name: str, cpu: float, span: float, baseline: float, target: float | None) -> str:
    factor = span / cpu if cpu > 0 else float("inf")
    goal = f"≥ {target:.0f}×  {verdict(factor >= target)}" if target is not None else ""
    return f"  {name:22s} {cpu:8.3f} {factor:9.1f}× {cpu / baseline:9.2f} {goal}"


TARGETS = {"pipeline": TARGET_PLAIN, "pipeline + MCAP": TARGET_MCAP,
           "CLI replay": TARGET_PLAIN, "CLI replay --mcap": TARGET_MCAP}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="dlc only, one round (a few seconds)")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="simulated scenarios (reused)")
    ap.add_argument("--no-cli", action="store_true", help="skip the command-line runs")
    ap.add_argument("--profile", type=int, default=0, metavar="N", help="print the N costliest functions")
    args = ap.parse_args()
    names = ["dlc"] if args.quick else args.scenarios.split(",")
    rounds = 1 if args.quick else args.rounds
    folders = {n: scenario(n, args.cache) for n in names}

    print(f"# bench_replay: {len(names)} scenario(s), best of {rounds} round(s) by CPU time; "
          f"python {sys.version.split()[0]}, python-can {can.__version__}")
    print(f"# at start: {load_line()}; {machine_line()}")
    totals: dict[str, float] = {}
    total_span = 0.0
    parts_total = [0.0, 0.0, 0.0, 0.0]
    with tempfile.TemporaryDirectory(prefix="bench-replay-") as tmp_name:
        tmp = Path(tmp_name)
        for name, folder in folders.items():
            path = folder / "drive.log"
            config = load_config(folder / "vehicle.toml")
            n_frames, _ = log_span(can.LogReader(str(path)))
            best, cycles = time_variants(path, config, rounds, tmp)
            span = cycles * 0.01  # s of log time the replay covered: one period per cycle
            if not args.no_cli:
                best.update(time_cli(path, folder, tmp))
            print(f"\n## {name}: {n_frames} frames, {span:.2f} s of log, {cycles} cycles; {load_line()}")
            print(f"  {'variant':22s} {'CPU s':>8s} {'speed':>10s} {'÷ read':>9s} target")
            baseline = best["read python-can"]
            for variant, cpu in best.items():
                print(row(variant, cpu, span, baseline, TARGETS.get(variant)))
            if "CLI replay" in best:
                start = best["CLI start-up only"]
                print(f"  {'CLI less start-up':22s} {best['CLI replay'] - start:8.3f} "
                      f"{span / (best['CLI replay'] - start):9.1f}×   (--mcap: "
                      f"{span / (best['CLI replay --mcap'] - start):.1f}×)")
            parts = [best["read tyrewatch"], best["+ receive"] - best["read tyrewatch"],
                     best["pipeline"] - best["+ receive"], best["pipeline + MCAP"] - best["pipeline"]]
            print("  per second of log (ms CPU): " + ", ".join(
                f"{label} {1000 * v / span:.1f}" for label, v in zip(("read", "receive", "cycles", "MCAP"),
                                                                      parts, strict=True))
                  + f"; cycle {1e6 * parts[2] / cycles:.0f} µs, receive {1e6 * parts[1] / n_frames:.1f} µs"
                  f"/frame, MCAP {1e6 * parts[3] / cycles:.0f} µs/cycle")
            total_span += span
            for variant, cpu in best.items():
                totals[variant] = totals.get(variant, 0.0) + cpu
            parts_total = [a + b for a, b in zip(parts_total, parts, strict=True)]
        if len(names) > 1:
            print(f"\n## all {len(names)} scenarios: {total_span:.2f} s of log")
            print(f"  {'variant':22s} {'CPU s':>8s} {'speed':>10s} {'÷ read':>9s} target")
            for variant, cpu in totals.items():
                print(row(variant, cpu, total_span, totals["read python-can"], TARGETS.get(variant)))
            print("  per second of log (ms CPU): " + ", ".join(
                f"{label} {1000 * v / total_span:.1f}"
                for label, v in zip(("read", "receive", "cycles", "MCAP"), parts_total, strict=True)))
        if args.profile:
            first = next(iter(folders.values()))
            profile(first / "drive.log", load_config(first / "vehicle.toml"), tmp, args.profile)
    print(f"\n# at end: {load_line()}")


if __name__ == "__main__":
    main()
