"""``tyrewatch monitor``'s loop: frames → pipeline → snapshots → a full-screen rich view.

Frames come from the live bus (listen only: the pipeline does not transmit and nothing
claims an address) or from a recording played at the pace it was recorded. The loop
runs the estimator cycle by cycle like the daemon (live: on the wall-clock grid of its
period, frames stamped after a cycle's instant waiting for the next; replay: the log's
own timing through :func:`tyrewatch.pipeline.replay_frames`), and every
``SNAPSHOT_EVERY_NS`` publishes an immutable snapshot. rich's :class:`~rich.live.Live`
redraws the latest one ``REFRESH_HZ`` times a second on its own thread, so drawing costs
the loop nothing but the snapshot (reception is never held up by the screen: live frames
wait, stamped, in the interface's queue, and each cycle drains them).

Keys: ``q`` quits (the terminal is in cbreak mode while the view is up, so a key needs
no Enter); Ctrl-C quits the same way. At the end of a recording the last view stays
until ``q``.
"""

from __future__ import annotations

import math
import os
import select
import sys
import termios
import time
import tty
from collections.abc import Callable, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

import can
from rich.console import Console
from rich.live import Live

from tyrewatch.config import Config
from tyrewatch.daemon.buslink import BusLink
from tyrewatch.diag.monitor_state import MonitorState, Snapshot
from tyrewatch.diag.monitor_view import view
from tyrewatch.pipeline import APPLY_GUARD_NS, Pipeline, frame_time_ns, replay_frames

REFRESH_HZ = 8  # screen redraws per second (≥ 5 Hz)
SNAPSHOT_EVERY_NS = 100_000_000  # a new snapshot every 100 ms of bus time: 10 Hz, above the redraws
KEY_POLL = 0.05  # s, waiting for q at the end of a recording
MAX_BEHIND = 10  # live: cycles the loop may fall behind before it jumps to the present
FOOTER = "q or Ctrl-C quits"


class BusOpenError(RuntimeError):
    """The live bus could not be opened."""


class Keys:
    """Key presses from a terminal on standard input, without Enter and without
    blocking (cbreak mode while in use); reads nothing when stdin is not a terminal."""

    def __init__(self) -> None:
        self.fd: int | None = None
        self._saved: list[Any] | None = None

    def __enter__(self) -> Keys:
        if sys.stdin.isatty():
            self.fd = sys.stdin.fileno()
            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self.fd is not None and self._saved is not None:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)

    def read(self) -> str:
        if self.fd is None:
            return ""
        text = ""
        while select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, 64)
            if not chunk:
                break
            text += chunk.decode("utf-8", "ignore")
        return text

    def quit(self) -> bool:
        return "q" in self.read().lower()


class Monitor:
    """One monitor run: ``log`` None is the live bus of ``config``; ``seconds`` stops it
    after that much bus time (live: wall clock; replay: log time)."""

    def __init__(self, config: Config, log: Path | None = None, seconds: float | None = None) -> None:
        self.config = config
        self.log = log
        self.seconds = seconds
        self.pipeline = Pipeline(config, transmit=False)
        bus = config.bus
        label = f"replay {log.name}" if log is not None else f"live {bus.interface} {bus.channel}"
        self.state = MonitorState(self.pipeline, label)
        self.latest: Snapshot = self.state.snapshot(None, "waiting for frames")
        self.note: str | None = None

    # ----------------------------------------------------------------- cycle sources

    def _replay(self, realtime: bool, wait: Callable[[float], bool]) -> Iterator[int]:
        from tyrewatch.logs import open_log

        path = self.log
        assert path is not None
        state = self.state

        def frames() -> Iterator[can.Message]:
            for msg in open_log(path):
                if msg.is_rx:
                    state.frame(msg)
                yield msg

        wall0: float | None = None
        log0 = 0  # set with wall0
        for t_ns, _ in replay_frames(frames(), self.pipeline):
            if realtime:
                if wall0 is None:
                    wall0, log0 = time.monotonic(), t_ns
                if not wait(wall0 + (t_ns - log0) / 1e9):
                    return
            yield t_ns

    def _live(self, wait: Callable[[float], bool]) -> Iterator[int]:
        link = BusLink(self.config.bus)
        if not link.open(time.time()):
            raise BusOpenError(link.problem or "cannot open the bus")
        period = self.pipeline.period_ns
        pending: list[can.Message] = []
        next_ns = -(-time.time_ns() // period) * period
        try:
            while True:
                if not wait(time.monotonic() + (next_ns - time.time_ns()) / 1e9):
                    return
                now = time.time()
                if link.poll(now) is not None:
                    self.note = None  # the bus is back
                received, event = link.drain(now)
                if event is not None:
                    self.note = event
                cutoff = next_ns - APPLY_GUARD_NS
                frames, pending = pending + received, []
                for msg in frames:
                    if frame_time_ns(msg) > cutoff:
                        pending.append(msg)  # stamped after this cycle's instant: the next one's
                        continue
                    self.state.frame(msg)
                    self.pipeline.receive(msg)
                self.pipeline.cycle(next_ns)
                yield next_ns
                next_ns += period
                now_ns = time.time_ns()
                if now_ns - next_ns > MAX_BEHIND * period:
                    next_ns = -(-now_ns // period) * period
        finally:
            link.close()

    def _cycles(self, realtime: bool, wait: Callable[[float], bool]) -> Iterator[int]:
        """Cycle times (ns) until ``seconds`` of bus time have gone."""
        source = self._replay(realtime, wait) if self.log is not None else self._live(wait)
        first = None
        for t_ns in source:
            first = t_ns if first is None else first
            yield t_ns
            if self.seconds is not None and (t_ns - first) / 1e9 >= self.seconds:
                return

    # ----------------------------------------------------------------- the two modes

    def once(self, console: Console) -> None:
        """Run (a recording at full speed, the bus for ``seconds``) and print one snapshot."""
        last = None
        for t_ns in self._cycles(realtime=False, wait=_sleep_until):
            last = t_ns
        note = None
        if self.log is not None:
            note = f"after {self.seconds:g} s of the log" if self.seconds is not None else "end of the log"
        console.print(view(self.state.snapshot(last, note)))

    def screen(self, console: Console) -> None:
        """The full-screen view until q, Ctrl-C or the end of ``seconds``."""
        quit_pressed = False
        with Keys() as keys, Live(get_renderable=lambda: view(self.latest, footer=FOOTER), console=console,
                                  screen=True, auto_refresh=True, refresh_per_second=REFRESH_HZ,
                                  redirect_stdout=False, redirect_stderr=False):
            def wait(until: float) -> bool:
                """Sleep until ``until`` (monotonic), watching the keys; False once q is pressed."""
                nonlocal quit_pressed
                while not quit_pressed:
                    quit_pressed = keys.quit()
                    left = until - time.monotonic()
                    if quit_pressed or left <= 0:
                        break
                    time.sleep(min(left, KEY_POLL))
                return not quit_pressed

            last = last_snapshot = None
            for t_ns in self._cycles(realtime=True, wait=wait):
                last = t_ns
                if last_snapshot is None or t_ns - last_snapshot >= SNAPSHOT_EVERY_NS:
                    self.latest = self.state.snapshot(t_ns, self.note)
                    last_snapshot = t_ns
            if not quit_pressed:
                # Ended by itself: the last view stays up to be read.
                done = f"stopped after {self.seconds:g} s" if self.seconds is not None else "end of the log"
                self.latest = self.state.snapshot(last, f"{done}; q quits")
                wait(math.inf)


def _sleep_until(until: float) -> bool:
    left = until - time.monotonic()
    if left > 0:
        time.sleep(left)
    return True
