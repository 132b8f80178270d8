"""``tyrewatch batch`` on dask.distributed: recordings per minute, the speed-up from 1 to 2
workers, and a projection for N workers from the measured costs, against a serial run.

    python bench/bench_batch.py [--quick] [--recordings 48] [--seconds 5] [--rounds 2] [--cache DIR]

Recordings: ``--recordings`` windows of ``--seconds`` s cut from the bundled dlc drive
(``tyrewatch simulate dlc``, made once into ``--cache`` as bench_replay.py makes it),
0.1 s apart so that every file is different, written as candump .log files.

Measured in the same run, on the same files:

- ``serial`` (the baseline): every recording through ``tyrewatch.fleet.task.process``,
  one after the other in this process, no Dask: what each task does, and nothing else;
- ``batch, 1 worker`` and ``batch, 2 workers``: a LocalCluster of that many worker
  processes (one thread each, as ``tyrewatch batch`` makes it), every recording one task
  into a fresh DIR, timed from the first submit to the last result; the workers' CPU time
  from their processes. The cluster's start-up and each worker's first import of
  tyrewatch (done before the timing) are printed on their own: a batch pays them once;
- ``no-op tasks``: as many tasks that return a result row of the same size at once,
  through the 2-worker cluster: the price of one task to the scheduler and client, which
  run in this process (its CPU time per task).

Printed: wall and CPU seconds, recordings per minute, seconds of log per second, the
speed-up of 2 workers over 1 and each batch's ratio to the serial baseline; then the
projection: with ``c`` the CPU seconds one recording costs a worker (measured on the
2-worker batch) and ``o`` the CPU seconds one task costs the scheduler (the no-op
tasks), N workers with a core each finish ``60 / max(c / N, o)`` recordings a minute
(the scheduler handles one task at a time: it is the serial part), so the speed-up
grows with N up to ``c / o`` workers. The machine is shared: the load average and the
speed of plain Python are printed at the start and the end; the three runs go round robin
``--rounds`` times and each keeps its fastest round, so that a burst of another tenant's
load hits all alike and the best figures are the machine's own.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bench_replay import DEFAULT_CACHE, load_line, machine_line, scenario
from tyrewatch.fleet import cluster
from tyrewatch.fleet.task import Job, process
from tyrewatch.logs import open_log
from tyrewatch.sim.output import write_candump
from tyrewatch.sim.sensors import Frame


def make_recordings(source: Path, n: int, seconds: float, folder: Path) -> list[Path]:
    """``n`` windows of ``seconds`` of ``source``, 0.1 s apart (wrapping round the drive)."""
    frames = [Frame(round(m.timestamp * 1e6) * 1000, m.arbitration_id, bytes(m.data))
              for m in open_log(source)]
    t0 = frames[0].timestamp_ns
    span = (frames[-1].timestamp_ns - t0) / 1e9
    room = max(span - seconds, 0.1)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(n):
        start = t0 + round((i * 0.1) % room * 1e9)
        window = [f for f in frames if start <= f.timestamp_ns < start + round(seconds * 1e9)]
        path = folder / f"truck-{i % 8}" / f"rec-{i:04d}.log"
        path.parent.mkdir(exist_ok=True)
        write_candump(window, path)
        out.append(path)
    return out


def worker_cpu(client: Any) -> float:
    """User + system CPU seconds of the cluster's worker processes so far."""
    import psutil

    pids = client.run(os.getpid)
    return sum(sum(psutil.Process(pid).cpu_times()[:2]) for pid in pids.values())


def timed(fn: Callable[[], Any]) -> tuple[float, float, Any]:
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    return time.perf_counter() - wall, time.process_time() - cpu, result


def noop(job: Job) -> dict[str, Any]:
    """A task that costs nothing and returns a row as large as a real one."""
    return {f"field_{i}": float(i) for i in range(110)} | {"status": "done", "replayed": True}


def serial(jobs: list[Job]) -> list[dict[str, Any]]:
    return [process(j) for j in jobs]


def warm() -> None:
    """What a worker's first task imports (a second or more of CPU, once per worker)."""
    import tyrewatch.fleet.task
    import tyrewatch.pipeline  # noqa: F401


def batch(workers: int, jobs: list[Job]) -> dict[str, float]:
    from distributed import Client, LocalCluster

    started = time.perf_counter()
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL) as lc, \
            Client(lc) as client:
        client.wait_for_workers(workers)
        startup = time.perf_counter() - started
        client.run(warm)
        startup_imports = time.perf_counter() - started - startup
        before = worker_cpu(client)
        wall, cpu, rows = timed(lambda: cluster.run_jobs(client, jobs, progress=False))
        worker = worker_cpu(client) - before
        assert all(r["status"] == "done" and r["replayed"] for r in rows), rows[:1]
        out = {"startup": startup, "imports": startup_imports, "wall": wall, "client cpu": cpu,
               "worker cpu": worker}
        if workers == 2:
            futures = client.map(noop, jobs, key=[f"noop-{i}" for i in range(len(jobs))], pure=False)
            w, c, _ = timed(lambda: client.gather(futures))
            out |= {"noop wall": w, "noop cpu": c}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="16 recordings of 2 s (about a minute)")
    ap.add_argument("--recordings", type=int, default=48)
    ap.add_argument("--seconds", type=float, default=5.0, help="length of each recording")
    ap.add_argument("--rounds", type=int, default=2, help="round robin, the best of each run kept")
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="simulated scenarios (reused)")
    args = ap.parse_args()
    n, seconds = (16, 2.0) if args.quick else (args.recordings, args.seconds)
    rounds = 1 if args.quick else max(1, args.rounds)
    drive = scenario("dlc", args.cache)
    print(f"# bench_batch: {n} recordings of {seconds:g} s cut from {drive}/drive.log; "
          f"python {sys.version.split()[0]}")
    print(f"# at start: {load_line()}; {machine_line()}")
    with tempfile.TemporaryDirectory(prefix="bench-batch-") as tmp_name:
        tmp = Path(tmp_name)
        files = make_recordings(drive / "drive.log", n, seconds, tmp / "fleet")
        text = (drive / "vehicle.toml").read_text(encoding="utf-8")

        def jobs(name: str) -> list[Job]:
            out = tmp / name
            shutil.rmtree(out, ignore_errors=True)
            return [Job(str(f), str(out), text, "vehicle.toml") for f in files]

        best: dict[str, dict[str, float]] = {}
        log_s = 0.0
        for r in range(rounds):
            s_wall, s_cpu, rows = timed(lambda: serial(jobs("serial")))
            log_s = sum(row["duration_s"] for row in rows)
            results = {"serial": {"wall": s_wall, "cpu": s_cpu}, "one": batch(1, jobs("one")),
                       "two": batch(2, jobs("two"))}
            print(f"# round {r + 1}: " + ", ".join(f"{k} {v['wall']:.1f} s" for k, v in results.items())
                  + f"; {load_line()}", flush=True)
            for k, v in results.items():
                if k not in best or v["wall"] < best[k]["wall"]:
                    best[k] = v
        s_wall, s_cpu = best["serial"]["wall"], best["serial"]["cpu"]
        one, two = best["one"], best["two"]

    def line(label: str, wall: float, cpu: str, base: float | None) -> str:
        ratio = f"{base / wall:8.2f}×" if base else f"{'':9s}"
        return (f"  {label:20s} {wall:8.2f} {cpu:>24s} {60 * n / wall:9.1f} {log_s / wall:9.1f}× {ratio}")

    print(f"\n## {n} recordings, {log_s:.1f} s of log; {load_line()}")
    print(f"  {'run':20s} {'wall s':>8s} {'CPU s':>24s} {'rec/min':>9s} {'log':>10s} {'÷ serial':>9s}")
    print(line("serial (baseline)", s_wall, f"{s_cpu:.2f}", None))
    for label, r in (("batch, 1 worker", one), ("batch, 2 workers", two)):
        cpu = f"{r['worker cpu']:.2f} + client {r['client cpu']:.2f}"
        print(line(label, r["wall"], cpu, s_wall))
    print(f"  speed-up 1 → 2 workers: {one['wall'] / two['wall']:.2f}× (ideal 2.00×); once per batch: "
          f"LocalCluster start-up {one['startup']:.1f} / {two['startup']:.1f} s (1 / 2 workers), "
          f"then the workers' imports {one['imports']:.1f} / {two['imports']:.1f} s")
    c = two["worker cpu"] / n
    o = two["noop cpu"] / n
    c_serial = s_cpu / n
    print(f"  per recording: {1000 * c_serial:.0f} ms CPU serial, {1000 * c:.0f} ms on a worker "
          f"(Dask's share {100 * (c - c_serial) / c_serial:+.0f} %); per task to the scheduler + client "
          f"{1000 * o:.1f} ms CPU ({1000 * two['noop wall'] / n:.1f} ms wall)")
    print(f"\n## projection: N workers with a core each, {seconds:g} s recordings (c = {1000 * c:.0f} ms, "
          f"o = {1000 * o:.1f} ms)")
    print(f"  {'workers':>8s} {'rec/min':>10s} {'speed-up':>9s}")
    for w in (1, 2, 4, 8, 16, 32, 64, 128):
        rate = 60 / max(c / w, o)
        print(f"  {w:8d} {rate:10.0f} {rate / (60 / max(c, o)):8.1f}×")
    print(f"  the scheduler saturates at N = c / o = {c / o:.0f} workers: {60 / o:.0f} recordings/min; "
          "longer recordings raise c and so N (a 1-hour drive costs ~720× a 5 s one)")
    print(f"\n# at end: {load_line()}; {machine_line()}")


if __name__ == "__main__":
    main()
