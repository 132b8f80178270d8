"""Per parameter group and sender: how often it came, how steadily, against its cycle.

A *stream* is one PGN from one source address (two ECUs sending the same group are two
streams, each with its own cycle). Its intervals are the times between consecutive
frames; the *jitter* of an interval is its distance from the stream's median interval
(the cycle the sender really keeps), reported as the 50th and 99th percentiles.

Verdicts against the expected cycle T (the DBC's ``GenMsgCycleTime``), first that applies:

* ``missing``: no frame at all (only for groups that are expected, e.g. an input);
* ``slow``: the median interval is more than ``SLOW_FACTOR`` × T — or, with a single frame,
  the observation lasted ``GAP_FACTOR`` × T or more;
* ``irregular``: the 99th-percentile jitter is more than ``JITTER_LIMIT`` × the median
  interval, or a silence (between frames, or before the first / after the last frame
  of the observed span) was longer than ``GAP_FACTOR`` × the median interval — the
  estimator calls an input stale after exactly that (``STALE_PERIODS`` of its cycle);
* ``fast``: the median interval is less than T / ``FAST_FACTOR``;
* ``ok``.

A group that also goes out on change (TFE_STATUS: "100 ms and on change") has short
intervals by design: for it only ``slow`` and silences are judged.

Faster than nominal is ``ok`` up to ``FAST_FACTOR``: J1939 lets a sender choose a faster
rate, and the bundled scenarios send EBC3 and ASC4 every 20 ms against the DBC's 100 ms
(5×). The jitter limit is then relative to the sender's own cycle, so a fast but steady
group passes and a fast, bursty one does not. Groups with no expected cycle (requests,
transport protocol, unknown PGNs) get no verdict (None).
"""

from __future__ import annotations

import math
from array import array
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tyrewatch.estimator.inputs import STALE_PERIODS

SLOW_FACTOR = 1.5
FAST_FACTOR = 10.0
JITTER_LIMIT = 0.5
GAP_FACTOR = STALE_PERIODS

VERDICTS = ("ok", "slow", "fast", "irregular", "missing")


@dataclass
class Stream:
    """One PGN from one source, as it was received."""

    pgn: int
    source: int
    count: int = 0
    first: float = math.nan
    last: float = math.nan
    out_of_order: int = 0  # frames stamped before the one received before them
    priorities: Counter[int] = field(default_factory=Counter)
    destinations: Counter[int] = field(default_factory=Counter)
    intervals: array = field(default_factory=lambda: array("d"))

    def add(self, t: float, priority: int, destination: int) -> None:
        if self.count:
            dt = t - self.last
            if dt < 0:
                self.out_of_order += 1
            else:
                self.intervals.append(dt)
                self.last = t
        else:
            self.first = self.last = t
        self.count += 1
        self.priorities[priority] += 1
        self.destinations[destination] += 1


@dataclass(frozen=True)
class Timing:
    """A stream's timing figures (seconds) and verdict; ``reasons`` explain a verdict other than ok."""

    mean_period: float | None
    median_period: float | None
    jitter_p50: float | None
    jitter_p99: float | None
    longest_silence: float | None
    gaps: int
    verdict: str | None
    reasons: tuple[str, ...]


def _ms(x: float) -> str:
    return f"{x * 1000:.4g} ms"


def judge(stream: Stream | None, cycle: float | None, span: tuple[float, float] | None, *,
          on_change: bool = False) -> Timing:
    """The timing of ``stream`` (None: nothing received) against the expected ``cycle`` (s,
    None: no expected cycle) over the observed ``span`` (start, end) in the frames' clock;
    ``on_change``: the group is also sent whenever it changes."""
    if stream is None or stream.count == 0:
        verdict = "missing" if cycle is not None else None
        return Timing(None, None, None, None, None, 0, verdict, ("no frame received",) if verdict else ())
    d = np.frombuffer(stream.intervals, dtype=np.float64) if stream.intervals else np.empty(0)
    silences = []
    if span is not None:
        silences = [max(stream.first - span[0], 0.0), max(span[1] - stream.last, 0.0)]
    if d.size == 0:
        longest = max(silences, default=None)
        reasons: tuple[str, ...] = ()
        verdict = None
        if cycle is not None:
            observed = span[1] - span[0] if span is not None else 0.0
            slow = observed >= GAP_FACTOR * cycle
            verdict = "slow" if slow else "ok"
            if slow:
                reasons = (f"one frame in {observed:.3g} s (expected every {_ms(cycle)})",)
        return Timing(None, None, None, None, longest, 0, verdict, reasons)
    median = float(np.median(d))
    jitter = np.abs(d - median)
    p50, p99 = (float(x) for x in np.percentile(jitter, [50, 99]))
    limit = GAP_FACTOR * median
    gaps = int(np.count_nonzero(d > limit)) + sum(1 for s in silences if s > limit)
    longest = max(float(d.max()), *silences) if silences else float(d.max())
    timing: dict[str, Any] = dict(mean_period=float(d.mean()), median_period=median, jitter_p50=p50,
                                  jitter_p99=p99, longest_silence=longest, gaps=gaps)
    if cycle is None:
        return Timing(**timing, verdict=None, reasons=())
    reasons_list = []
    if median > SLOW_FACTOR * cycle:
        reasons_list.append(f"every {_ms(median)}, expected {_ms(cycle)}")
    jittery = p99 > JITTER_LIMIT * median and not on_change
    if jittery:
        reasons_list.append(f"jitter p99 {_ms(p99)} on a {_ms(median)} cycle")
    if gaps:
        reasons_list.append(f"{gaps} silence{'s' if gaps != 1 else ''} over {GAP_FACTOR:g} cycles "
                            f"(longest {_ms(longest)})")
    fast = median < cycle / FAST_FACTOR and not on_change
    if fast:
        # median 0: duplicated frames (a damaged or doubled log), not a rate to divide by
        times = f"{cycle / median:.3g}×" if median > 0 else "many times"
        reasons_list.append(f"every {_ms(median)}: {times} the expected rate ({_ms(cycle)})")
    if median > SLOW_FACTOR * cycle:
        verdict = "slow"
    elif jittery or gaps:
        verdict = "irregular"
    elif fast:
        verdict = "fast"
    else:
        verdict = "ok"
    return Timing(**timing, verdict=verdict, reasons=tuple(reasons_list))


class StreamTable:
    """Every (PGN, source) stream of the J1939 frames received (29-bit data frames)."""

    def __init__(self) -> None:
        self.streams: dict[tuple[int, int], Stream] = {}

    def add(self, t: float, pgn: int, source: int, priority: int, destination: int) -> None:
        key = (pgn, source)
        s = self.streams.get(key)
        if s is None:
            s = self.streams[key] = Stream(pgn, source)
        s.add(t, priority, destination)

    def of_pgn(self, pgn: int) -> list[Stream]:
        """The streams of ``pgn``, most frames first."""
        streams = (s for (p, _), s in self.streams.items() if p == pgn)
        return sorted(streams, key=lambda s: (-s.count, s.source))
