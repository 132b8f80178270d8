"""Deterministic replay: frames in log order → decoder → estimator, stepped by log time.

The estimator's cycles fall on multiples of its period in absolute time (10 ms at
100 Hz), which is also where ``truth.csv`` has its rows; before each cycle every frame
stamped up to ``APPLY_GUARD_NS`` before that instant has been handled. The same frames always give the same
estimates: nothing here reads a clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

import can

from tyrewatch.estimator.core import Estimate, Estimator
from tyrewatch.j1939.codec import InputDecoder

T = TypeVar("T")

#: A cycle at t applies the frames stamped up to t − APPLY_GUARD_NS. Live, a frame is
#: stamped on reception and reaches the loop a little later; the guard gives it that
#: time, so the daemon applies every frame in the cycle that replay of its log applies it
#: in, and the two compute the same estimates. Every replay path uses it.
APPLY_GUARD_NS = 1_000_000
#: Longest silence in a log that replay steps through cycle by cycle (step_by_log_time):
#: as --to-bus's SKIP_GAP_S. Past a few seconds every input is stale and the estimate in
#: fault; a minute of that shows it, and a longer gap adds only cycles of n/a.
MAX_SILENCE_NS = 60_000_000_000


def step_by_log_time(messages: Iterable[can.Message], period_ns: int,
                     receive: Callable[[can.Message], None], cycle: Callable[[int], T],
                     bad_timestamp: Callable[[], None] = lambda: None,
                     guard_ns: int = APPLY_GUARD_NS, max_silence_ns: int | None = None,
                     silence: Callable[[int, int], None] = lambda start, end: None,
                     ) -> Iterator[tuple[int, T]]:
    """Interleave ``receive(frame)`` and ``cycle(t_ns)`` in log time: every cycle on the
    ``period_ns`` grid from the first frame to the last sees exactly the frames stamped
    up to ``guard_ns`` before its instant. Yields (t_ns, what ``cycle`` returned).

    A silence (no frame) longer than ``max_silence_ns`` (default ``MAX_SILENCE_NS``) is
    stepped through for that long only: ``silence(first, resumed)`` is told the cycle
    instants the cut leaves out, and the cycles go on at the grid point where the next
    frame is due (the estimator takes one long step). A log whose clock jumped forward
    for good would otherwise take a cycle per 10 ms of the jump (a year: 3 × 10⁹ cycles)."""
    limit = MAX_SILENCE_NS if max_silence_ns is None else max_silence_ns
    next_ns: int | None = None
    for msg in messages:
        ts = msg.timestamp
        if not math.isfinite(ts):
            bad_timestamp()
            continue
        ts_ns = round(ts * 1e6) * 1000  # logs carry microseconds
        # Every reader and the kernel give the same microseconds as slightly different
        # floats (ns / 1e9, text parsing); the estimator sees one value for each.
        msg.timestamp = ts_ns / 1e9
        ts_ns += guard_ns
        if next_ns is None:
            next_ns = -(-ts_ns // period_ns) * period_ns
        elif ts_ns - next_ns > limit:
            # The silence began at the last frame: its first ``limit`` is stepped (the
            # estimate goes stale, then to fault, as it did live), the rest is cut.
            stop = next_ns + limit
            while next_ns < stop:
                yield next_ns, cycle(next_ns)
                next_ns += period_ns
            resumed = -(-ts_ns // period_ns) * period_ns - period_ns
            if resumed > next_ns:
                silence(next_ns, resumed)
                next_ns = resumed
        while ts_ns > next_ns:
            yield next_ns, cycle(next_ns)
            next_ns += period_ns
        receive(msg)
    if next_ns is not None:
        yield next_ns, cycle(next_ns)


def estimate_frames(messages: Iterable[can.Message], estimator: Estimator,
                    decoder: InputDecoder | None = None) -> Iterator[tuple[int, Estimate]]:
    """Yield (cycle time in ns since the epoch, its ``Estimate``) for every estimator
    cycle over the span of ``messages`` (the bare estimator: no encoder, no log)."""
    dec = decoder or InputDecoder()

    def receive(msg: can.Message) -> None:
        d = dec.decode(msg)
        if d is not None:
            estimator.handle(d.timestamp, d.name, d.values)

    yield from step_by_log_time(messages, round(1e9 / estimator.p.rate_hz), receive,
                                lambda t_ns: estimator.step(t_ns / 1e9),
                                bad_timestamp=lambda: dec.counters.update(["bad_timestamp"]))
