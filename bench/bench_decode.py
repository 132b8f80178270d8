"""Decode + dispatch throughput (frames/s) against plain cantools on the same frames, same run.

    python bench/bench_decode.py [--quick] [--scenarios dlc,...] [--rounds 5] [--cache DIR]
                                 [--profile N]

The frames of each bundled scenario's ``drive.log`` (simulated once into ``--cache``, see
bench_replay.py), read into memory first so that no variant pays for parsing the file.
Timed per pass over those frames, CPU time of this process, each variant a fresh object
per pass (so timestamps never run backwards within one; built before the clock starts:
the decoder's construction compiles its per-group functions, which is start-up, not
throughput), the variants round robin so that a change in the machine's load hits all
alike:

- ``cantools decode_message``: ``db.decode_message(frame_id, data)`` on the project DBC,
  cantools' own decoder with its defaults — the baseline. (It matches whole identifiers,
  which J1939 must not, so it is faster than a correct decoder could be built on it; it
  also turns no n/a or error code into a missing value.)
- ``InputDecoder.decode``: tyrewatch's J1939 decoder alone (PGN matching, source
  accounting, n/a / error ranges);
- ``Estimator.handle``: the estimator's input dispatch alone, on frames decoded beforehand;
- ``Pipeline.receive``: the two together as every frame meets them in ``tyrewatch run`` and
  ``tyrewatch replay`` (timestamp rounding, decode, handle, error bookkeeping; no log).
  This is the figure the target (≥ 150 000 frames/s) applies to.
- ``bellow filter (in step)``: the work a bellow frame (ASC4, TRLR_SUSP1/2) still causes
  after its dispatch: ``handle`` queues its pressures and the next ``Estimator.step`` runs
  the bellow filter on them. In the two variants above the queue is not fed (its limit is
  raised for the pass), and this variant times feeding it, so the filter is counted
  once, here. Its frames/s are over all the frames of the pass, like the others', so that
  1/receive + 1/filter is what every frame costs between the bus and the cycle
  (``receive + filter``).

Printed: median and best frames/s of each, the ratio to cantools (median / median) and
µs per frame, with the load average and a float-speed probe of the machine. The target
is also given as a ratio to the baseline (``TARGET_RATIO``: 150 000 frames/s against
cantools' 159 881 in the run of docs/performance.md § 1), which holds on a loaded machine
where absolute figures do not.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import cantools

from bench_replay import DEFAULT_CACHE, SCENARIOS, cpu_seconds, load_line, machine_line, scenario, verdict
from tyrewatch.config import Config, load_config
from tyrewatch.estimator.core import _BELLOWS, Estimator, EstimatorParams
from tyrewatch.j1939.codec import InputDecoder, database
from tyrewatch.pipeline import Pipeline

TARGET = 150_000.0  # frames/s, Pipeline.receive without log (issue 4)
TARGET_RATIO = TARGET / 159_881.0  # the same against cantools' rate of the reference run (0.94×)


class Workload:
    """One scenario's frames in memory, and the same frames decoded once."""

    def __init__(self, folder: Path) -> None:
        self.name = folder.name
        self.config: Config = load_config(folder / "vehicle.toml")
        self.frames = list(can.LogReader(str(folder / "drive.log")))
        dec = InputDecoder.for_bus(self.config.bus)
        self.decoded = [d for d in map(dec.decode, self.frames) if d is not None]
        self.bellow_frames = sum(d.name in _BELLOWS for d in self.decoded)


def _unbounded(estimator: Estimator) -> Estimator:
    """The estimator with its bellow queue never fed by ``handle`` (fed by ``step`` only)."""
    estimator.bellow_queue_limit = sys.maxsize
    return estimator


def run_cantools(w: Workload, db: Any) -> tuple[int, float]:
    decode = db.decode_message
    t0 = cpu_seconds()
    for m in w.frames:
        decode(m.arbitration_id, m.data)
    return len(w.frames), cpu_seconds() - t0


def run_decoder(w: Workload, db: Any) -> tuple[int, float]:
    decode = InputDecoder.for_bus(w.config.bus).decode
    t0 = cpu_seconds()
    for m in w.frames:
        decode(m)
    return len(w.frames), cpu_seconds() - t0


def run_handle(w: Workload, db: Any) -> tuple[int, float]:
    handle = _unbounded(Estimator(EstimatorParams.from_config(w.config))).handle
    t0 = cpu_seconds()
    for d in w.decoded:
        handle(d.timestamp, d.name, d.values)
    return len(w.decoded), cpu_seconds() - t0


def run_receive(w: Workload, db: Any) -> tuple[int, float]:
    p = Pipeline(w.config)
    _unbounded(p.estimator)
    receive = p.receive
    t0 = cpu_seconds()
    for m in w.frames:
        receive(m)
    return len(w.frames), cpu_seconds() - t0


def run_filter(w: Workload, db: Any) -> tuple[int, float]:
    est = _unbounded(Estimator(EstimatorParams.from_config(w.config)))
    for d in w.decoded:
        est.handle(d.timestamp, d.name, d.values)
    t0 = cpu_seconds()
    est._feed_bellows()  # what the next step does first
    return len(w.frames), cpu_seconds() - t0


VARIANTS: dict[str, Callable[[Workload, Any], tuple[int, float]]] = {
    "cantools decode_message": run_cantools,
    "InputDecoder.decode": run_decoder,
    "Estimator.handle": run_handle,
    "Pipeline.receive": run_receive,
    "bellow filter (in step)": run_filter,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="dlc only, 3 rounds (seconds)")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="simulated scenarios (reused)")
    ap.add_argument("--profile", type=int, default=0, metavar="N",
                    help="print the N costliest functions of Pipeline.receive")
    args = ap.parse_args()
    names = ["dlc"] if args.quick else args.scenarios.split(",")
    rounds = 3 if args.quick else args.rounds
    work = [Workload(scenario(n, args.cache)) for n in names]
    db = database().dbc  # cantools.database.can.Database of the project DBC, loaded once
    n_frames = sum(len(w.frames) for w in work)
    n_decoded = sum(len(w.decoded) for w in work)
    n_bellows = sum(w.bellow_frames for w in work)

    print(f"# bench_decode: {n_frames} frames of {', '.join(names)} ({n_decoded} accepted by the decoder, "
          f"{n_bellows} of them bellow groups), {rounds} rounds; python {sys.version.split()[0]}, "
          f"cantools {cantools.__version__}")
    print(f"# at start: {load_line()}; {machine_line()}")
    rates: dict[str, list[float]] = {v: [] for v in VARIANTS}
    for _ in range(rounds):
        for name, run in VARIANTS.items():
            frames, cpu = 0, 0.0
            for w in work:
                n, seconds = run(w, db)
                frames += n
                cpu += seconds
            rates[name].append(frames / cpu)
    # Both costs of a frame added per round (1/rate is CPU per frame), then the median.
    pairs = zip(rates["Pipeline.receive"], rates["bellow filter (in step)"], strict=True)
    rates["receive + filter"] = [1.0 / (1.0 / r + 1.0 / f) for r, f in pairs]

    base = statistics.median(rates["cantools decode_message"])
    print(f"\n  {'variant':24s} {'median f/s':>11s} {'best f/s':>10s} {'µs/frame':>9s} "
          f"{'÷ cantools':>10s} target")
    for name, r in rates.items():
        med = statistics.median(r)
        goal = ""
        if name == "Pipeline.receive":
            goal = (f"≥ {TARGET:,.0f} f/s  {verdict(med >= TARGET)}; "
                    f"≥ {TARGET_RATIO:.2f}× cantools  {verdict(med / base >= TARGET_RATIO)}")
        print(f"  {name:24s} {med:11,.0f} {max(r):10,.0f} {1e6 / med:9.2f} {med / base:9.2f}× {goal}")
    filt = statistics.median(rates["bellow filter (in step)"])
    print(f"\n  the bellow filter: {1e6 / filt * n_frames / n_bellows:.1f} µs per bellow frame, run by the "
          f"next step ({n_bellows / n_frames:.0%} of the frames)")
    receive = statistics.median(rates["Pipeline.receive"])
    print(f"  a 500 kbit/s bus at full load is ~4 000 frames/s: Pipeline.receive keeps up "
          f"{receive / 4000:.0f}× over; a drive's ~620 input frames/s cost {620e2 / receive:.1f} % of a core")
    if args.profile:
        prof = cProfile.Profile()
        prof.runcall(run_receive, work[0], db)
        text = io.StringIO()
        pstats.Stats(prof, stream=text).sort_stats("tottime").print_stats(args.profile)
        body = text.getvalue()
        print(f"\n# cProfile of Pipeline.receive on {work[0].name} (own time; proportions, not µs)")
        print(body[body.find("   ncalls"):].rstrip())
    print(f"\n# at end: {load_line()}")


if __name__ == "__main__":
    main()
