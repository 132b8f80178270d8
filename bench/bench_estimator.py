"""Cost of one estimator cycle, against a straightforward numpy implementation of the same equations.

    python bench/bench_estimator.py [--scenario dlc] [--cycles 2000] [--rounds 2]
                                    [--methods super_twisting,smo,kalman,least_squares]

Decodes a simulated recording once, then times one cycle as the daemon runs it: the
frames stamped within the cycle handed to ``handle``, then ``step``. Two implementations
of the same equations are timed in the same run, on the same inputs:

- ``Estimator`` (tyrewatch.estimator.core): the scalar fast path;
- ``ReferenceEstimator`` (tyrewatch.estimator.reference): the baseline, the cycle on
  numpy arrays (the 9 × 8 system, ``numpy.linalg.solve``, the vectorised
  differentiator), as the estimator was first written.

The two run in alternating rounds, each round a fresh pair over the same cycles, so that
a change in the machine's load hits both alike; the first ``WARMUP`` cycles of every run
are dropped (cold start: caches, the differentiator's line fit). Printed per method:
median and 99th percentile µs per cycle of each, the median of ``handle`` alone, and the
ratio of the medians. A 5-element numpy add and a two-operation float expression are
timed alongside, for the machine's speed at that moment; so is the load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
import timeit
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import can
import numpy as np

from tyrewatch.cli import main as cli
from tyrewatch.estimator.core import Estimator, EstimatorParams
from tyrewatch.estimator.reference import ReferenceEstimator
from tyrewatch.j1939.codec import InputDecoder
from tyrewatch.sim.bundle import is_current

WARMUP = 100  # cycles dropped at the start of every run
CYCLE = 0.01  # s
METHODS = ("super_twisting", "smo", "kalman", "least_squares")


def cycles_of(frames: Sequence[can.Message], n: int) -> list[tuple[float, list[Any]]]:
    """(cycle time, decoded frames stamped within the cycle) for ``n`` cycles of 10 ms
    from the first frame on, decoded once, as bench and daemon see them."""
    dec = InputDecoder()
    decoded = [d for d in (dec.decode(m) for m in frames) if d is not None]
    t = decoded[0].timestamp
    i = 0
    out = []
    for _ in range(n):
        t += CYCLE
        batch = []
        while i < len(decoded) and decoded[i].timestamp <= t:
            batch.append(decoded[i])
            i += 1
        out.append((t, batch))
    return out


def cycle_costs(make: Callable[[EstimatorParams], Any], params: EstimatorParams,
                cycles: list[tuple[float, list[Any]]]) -> tuple[list[float], list[float]]:
    """(µs of each whole cycle, µs of its ``handle`` calls) of a fresh ``make(params)``
    over ``cycles``, after ``WARMUP``."""
    est = make(params)
    clock = time.perf_counter
    total, handled = [], []
    for t, batch in cycles:
        t0 = clock()
        for d in batch:
            est.handle(d.timestamp, d.name, d.values)
        t1 = clock()
        est.step(t)
        t2 = clock()
        total.append((t2 - t0) * 1e6)
        handled.append((t1 - t0) * 1e6)
    return total[WARMUP:], handled[WARMUP:]


def p99(x: list[float]) -> float:
    return float(np.percentile(x, 99))


def machine_speed() -> tuple[float, float]:
    """(ns of ``a * b + a`` on floats, µs of a 5-element numpy add): best of 5."""
    flt = min(timeit.repeat("a * b + a", "a, b = 1.5, 2.5", number=200_000, repeat=5)) / 200_000 * 1e9
    arr = min(timeit.repeat("a + a", "import numpy as np; a = np.ones(5)", number=20_000, repeat=5))
    return flt, arr / 20_000 * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="dlc")
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--rounds", type=int, default=2, help="alternating fast / baseline runs per method")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    args = ap.parse_args()
    folder = args.out / args.scenario
    if not is_current(folder, args.scenario):  # missing, or simulated for another truck description
        cli(["simulate", args.scenario, "--out", str(folder), "--quiet"])
    cfg = tomllib.loads((folder / "vehicle.toml").read_text())
    cycles = cycles_of(list(can.LogReader(str(folder / "drive.log"))), args.cycles + WARMUP)

    flt, arr = machine_speed()
    print(f"# {args.scenario}: {args.cycles} cycles (after {WARMUP} warm-up) x {args.rounds} rounds per "
          f"implementation, alternating; load average {os.getloadavg()[0]:.1f}; "
          f"float a*b+a {flt:.0f} ns, numpy add of 5 {arr:.2f} µs")
    print(f"{'method':15s} {'fast median':>11s} {'p99':>7s} {'handle':>7s} | {'numpy median':>12s} "
          f"{'p99':>7s} {'handle':>7s} | ratio (µs per cycle)")
    for method in args.methods.split(","):
        params = EstimatorParams.from_config(cfg, method=method)
        fast: tuple[list[float], list[float]] = ([], [])
        base: tuple[list[float], list[float]] = ([], [])
        for _ in range(args.rounds):
            for make, acc in ((Estimator, fast), (ReferenceEstimator, base)):
                total, handled = cycle_costs(make, params, cycles)
                acc[0].extend(total)
                acc[1].extend(handled)
        fm, bm = statistics.median(fast[0]), statistics.median(base[0])
        print(f"{method:15s} {fm:11.1f} {p99(fast[0]):7.1f} {statistics.median(fast[1]):7.1f} | "
              f"{bm:12.1f} {p99(base[0]):7.1f} {statistics.median(base[1]):7.1f} | {bm / fm:.1f}x faster")


if __name__ == "__main__":
    main()
