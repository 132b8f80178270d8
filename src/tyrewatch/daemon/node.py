"""The daemon's main loop: one :class:`Daemon` per CAN channel.

Each cycle, at a fixed rate on the monotonic clock: apply the frames received since the
last cycle → estimator step → send the TFE_* frames → log. Around it the J1939 node
duties (address claim, DM1), the service manager (sd_notify), signals and faults.

Cycle times are wall-clock nanoseconds on the estimator's grid (multiples of the period,
as in replay), so frames stamped by the kernel and the cycles that consume them share one
time base, and a recording of the run replays to the same estimates: frames stamped after
a cycle's instant wait for the next cycle, exactly as :func:`replay.step_by_log_time`
orders them.
"""

from __future__ import annotations

import gc
import logging
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can

from tyrewatch import __version__
from tyrewatch.config import Config
from tyrewatch.daemon.buslink import BusLink
from tyrewatch.daemon.ratekeeper import Ratekeeper
from tyrewatch.j1939.codec import STATES
from tyrewatch.pipeline import APPLY_GUARD_NS, DeferredLog, Pipeline, frame_time_ns

log = logging.getLogger("tyrewatch.run")

DM1_PERIOD_NS = 1_000_000_000
#: Cycles missed by at most this many periods are still computed (late, not sent), so
#: the estimator keeps its fixed step and the log replays to the same estimates; beyond
#: it the loop jumps (the estimator takes the longer step).
MAX_CATCH_UP = 10
#: Slack a cycle must have left before the loop spends it on a young-generation garbage
#: collection (automatic collections are off: they would land mid-cycle).
GC_SLACK = 0.5


@dataclass
class Hooks:
    """The daemon's outside world, replaceable in tests."""

    bus_factory: Callable[..., can.BusABC] = can.Bus
    monotonic_ns: Callable[[], int] = time.monotonic_ns
    wall_ns: Callable[[], int] = time.time_ns
    sleep: Callable[[float], None] = time.sleep
    notifier: Any = None
    log_factory: Callable[..., Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)


class Daemon:
    """``tyrewatch run``. :meth:`run` returns the exit status."""

    def __init__(self, config: Config, *, mcap_dir: Path | None = None, command_line: str = "",
                 hooks: Hooks | None = None) -> None:
        self.config = config
        self.hooks = hooks or Hooks()
        self.mcap_dir = mcap_dir
        self.command_line = command_line
        self.transmit = config.bus.transmit
        self.link = BusLink(config.bus, factory=self.hooks.bus_factory)
        self.log: Any = None
        self._deferred: DeferredLog | None = None  # the pipeline's log while self.log is open
        self.pipeline = Pipeline(config, transmit=self.transmit, log_outputs=False)
        self.pipeline.extra_diagnostics = self._diagnostics
        self.period_ns = self.pipeline.period_ns
        self._stop = False
        self._reopen = False
        self._pending: list[can.Message] = []
        self.late_cycles = 0  # computed after their deadline had passed: logged, not sent
        self.late_frames = 0  # reached the loop after the cycle they belong to had run
        self._reported_drops = 0  # kernel receive-buffer drops already warned about
        self._reported_restarts = (0, 0)  # the estimator's (differentiator, observer) restarts, warned
        self._reported_weighing = (0, "")  # the estimator's trailer adoptions and refusal, said
        self._ready_sent = False
        self._status_text = ""
        self._log_error: str | None = None
        from tyrewatch.j1939.node import J1939Node
        self.node = J1939Node(config.bus)
        self.notifier = self.hooks.notifier
        if self.notifier is None:
            from tyrewatch.sdnotify import Notifier
            self.notifier = Notifier()

    # ------------------------------------------------------------------ control
    def request_stop(self, *_: Any) -> None:
        self._stop = True

    def request_reopen(self, *_: Any) -> None:
        self._reopen = True

    def install_signal_handlers(self) -> None:
        signal.signal(signal.SIGTERM, self.request_stop)
        signal.signal(signal.SIGINT, self.request_stop)
        signal.signal(signal.SIGHUP, self.request_reopen)

    # ------------------------------------------------------------------ set-up
    def _open_log(self, start_wall_ns: int) -> None:
        if self.mcap_dir is None:
            return
        from tyrewatch.mcaplog import EstimateLog
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(start_wall_ns / 1e9))
        path = self.mcap_dir / f"tyrewatch-{stamp}.mcap"
        factory = self.hooks.log_factory or EstimateLog
        self.log = factory(path, metadata={
            "version": __version__, "config": self.config.source_text, "command_line": self.command_line,
            "start_time_ns": str(start_wall_ns), "channel": str(self.config.bus.channel),
        }, segment_seconds=self.config.daemon.segment_seconds)
        self.pipeline.log = self._deferred = DeferredLog(self.log)
        log.info("logging to %s", path)

    def apply_system_settings(self) -> list[str]:
        """Real-time priority and CPU affinity from [daemon]; a sentence per setting that
        could not be applied (the daemon runs on without it)."""
        d, problems = self.config.daemon, []
        if d.cpu_affinity:
            try:
                os.sched_setaffinity(0, d.cpu_affinity)
            except OSError as exc:
                problems.append(f"daemon.cpu_affinity {list(d.cpu_affinity)}: not applied ({exc.strerror})")
        if d.realtime_priority:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(d.realtime_priority))
            except OSError as exc:
                problems.append(f"daemon.realtime_priority {d.realtime_priority}: not permitted "
                                f"({exc.strerror}); needs CAP_SYS_NICE or LimitRTPRIO= in the unit; "
                                "running with normal scheduling")
        for p in problems:
            log.warning("%s", p)
        return problems

    # ------------------------------------------------------------------ the loop
    def run(self, max_cycles: int | None = None) -> int:
        h = self.hooks
        self.apply_system_settings()
        mono0, wall0 = h.monotonic_ns(), h.wall_ns()
        offset = wall0 - mono0
        self._open_log(wall0)
        # First deadline where wall time is on the period grid (as replay's cycles are).
        first_wall = -(-(wall0 + self.period_ns) // self.period_ns) * self.period_ns
        rk = Ratekeeper(self.config.estimator.rate_hz, clock=h.monotonic_ns, sleep=h.sleep)
        rk.next_ns = first_wall - offset
        self.ratekeeper = rk
        self.link.open(mono0 / 1e9)
        # Collections happen in the loop's slack time, never mid-cycle.
        gc.collect()
        gc.freeze()
        gc.disable()
        watchdog = self.notifier.watchdog_interval()
        watchdog_period_ns = int(watchdog * 1e9 / 2) if watchdog else None
        last_watchdog = 0
        last_dm1: int | None = None
        cycles = 0
        last_t: int | None = None
        try:
            rk.keep_time()
            while not self._stop:
                t_ns = rk.deadline_ns + offset
                now = t_ns / 1e9
                if last_t is not None and t_ns - last_t <= MAX_CATCH_UP * self.period_ns:
                    for late in range(last_t + self.period_ns, t_ns, self.period_ns):
                        self._cycle(late, late / 1e9, rk.missed, send=False)
                        self.late_cycles += 1
                last_t = t_ns
                self._cycle(t_ns, now, rk.missed)
                if last_dm1 is None or t_ns - last_dm1 >= DM1_PERIOD_NS:
                    e = self.pipeline.estimate
                    self._send(self.node.dm1(t_ns, int(e.stale) if e is not None else 0,
                                             self.pipeline.recent_errors(t_ns),
                                             self.pipeline.erratic_inputs()), t_ns)
                    last_dm1 = t_ns
                self._write_log()
                self._service(t_ns)
                if watchdog_period_ns and t_ns - last_watchdog >= watchdog_period_ns:
                    self.notifier.watchdog()
                    last_watchdog = t_ns
                cycles += 1
                if max_cycles is not None and cycles >= max_cycles:
                    break
                self._collect_garbage(rk, cycles)
                rk.keep_time()
        finally:
            self._shutdown()
        return 0

    def _cycle(self, t_ns: int, now: float, missed: int, send: bool = True) -> None:
        p, node = self.pipeline, self.node
        event = self.link.poll(now)
        if event is not None:
            self._bus_event(event, t_ns)
        received, event = self.link.drain(now)
        if event is not None:
            self._bus_event(event, t_ns)
        frames = self._pending + received
        self._pending = []
        cutoff = t_ns - APPLY_GUARD_NS
        # The node's J1939 timing (the 250 ms after a claim) runs on the real clock: a
        # cycle's work starts after its nominal instant.
        real = self.hooks.wall_ns() / 1e9
        for msg in frames:
            ts = frame_time_ns(msg)
            if ts > cutoff:
                self._pending.append(msg)  # belongs to the next cycle (replay orders it so)
                continue
            if ts <= cutoff - self.period_ns:
                self.late_frames += 1  # replay of the log applies it one cycle earlier
            p.receive(msg)
            self._send(node.handle(msg, real), t_ns)
        self._send(node.poll(real), t_ns)
        if node.address is not None or self.transmit:
            # None only after a lost claim: frames from the address we held are its new
            # holder's, not imitations of ours.
            p.set_address(node.address)
        out = p.cycle(t_ns, missed)
        if send and self.transmit and node.may_send(real):
            for msg in out:
                if self.link.send(msg, now):
                    p.log_sent(t_ns, msg)

    def _diagnostics(self) -> dict[str, Any]:
        link = self.link
        drops = link.socket_drops()
        if drops > self._reported_drops:
            log.warning("%d input frames dropped by the kernel in the last report period (%d in all): "
                        "the loop did not drain the receive buffer in time (loop.missed_deadlines "
                        "and bus.rx_overflow in /diagnostics; docs/deploy.md: net.core.rmem_max)",
                        drops - self._reported_drops, drops)
            self._reported_drops = drops
        self._warn_restarts()
        self._say_trailer()
        return {"loop": self._loop_figures(), "j1939": self.node.diagnostics(),
                "bus": {"state": link.state, "problem": link.problem, **link.counters,
                        "error_frames": dict(link.errors)}}

    def _warn_restarts(self) -> None:
        """Inputs no truck produces (a sender gone mad, a fuzzer) restart the estimator's
        differentiator and observer: said once per report period in which they did."""
        now = self.pipeline.estimator.restarts()
        d, o = now[0] - self._reported_restarts[0], now[1] - self._reported_restarts[1]
        if d or o:
            log.warning("inputs no truck produces: the differentiator restarted %d signal(s) and the "
                        "observer %d time(s) in the last report period (estimator.differentiator_restarts "
                        "and observer_restarts in /diagnostics; DM1 names the inputs found erratic)", d, o)
            self._reported_restarts = now

    def _say_trailer(self) -> None:
        """The trailer's weighing by its bellows (estimator/payload.py), when it changed
        what the estimator computes with, or refused a load that fits no trailer."""
        est = self.pipeline.estimator
        now = (est.trailer_adoptions, est.trailer_refused)
        if now == self._reported_weighing:
            return
        if now[0] != self._reported_weighing[0]:
            rp = est.p.rigid
            log.info("the trailer weighed by its bellows: %.0f kg, CoG %.2f m behind the king pin; "
                     "adopted (estimator.trailer_mass in /diagnostics)", rp.m2, rp.lft)
        elif now[1]:
            log.warning("the trailer weighed by its bellows does not fit the configured tractor (%s): "
                        "not adopted, the config's masses are judged as configured", now[1])
        self._reported_weighing = now

    def _write_log(self) -> None:
        """The cycle's records, after its frames went out (see DeferredLog)."""
        if self._deferred is not None:
            self._deferred.flush()
            self._watch_log()

    def _send(self, frames: list[can.Message], t_ns: int) -> None:
        if not frames or not self.transmit:
            return
        for msg in frames:
            if self.link.send(msg, t_ns / 1e9):
                self.pipeline.log_sent(t_ns, msg)

    def _bus_event(self, event: str, t_ns: int) -> None:
        if event == "bus up":
            log.info("bus %s up again", self.config.bus.channel)
            self._send(self.node.restart(t_ns / 1e9), t_ns)
        else:
            log.warning("%s", event)

    def _watch_log(self) -> None:
        error = self.log.error
        if error != self._log_error:
            if error:
                log.error("MCAP logging stopped: %s (estimating and transmitting go on)", error)
            else:
                log.info("MCAP logging resumed (%d messages were lost)", self.log.dropped)
            self._log_error = error

    def _service(self, t_ns: int) -> None:
        e = self.pipeline.estimate
        state = STATES[int(e.state)] if e is not None else "starting"
        if not self._ready_sent and self.link.state == "up" and (not self.transmit or self.node.claimed):
            self.notifier.ready()
            self._ready_sent = True
            log.info("ready: bus %s open%s", self.config.bus.channel,
                     f", address 0x{self.node.address:02X} claimed" if self.transmit and self.node.address
                     is not None else " (listen only)" if not self.transmit else "")
        text = f"{state}; bus {self.link.state}"
        if self.transmit:
            text += f"; address {self.node.describe()}"
        if self.log is not None and self.log.error:
            text += f"; logging stopped: {self.log.error}"
        if text != self._status_text:
            self.notifier.status(text)
            self._status_text = text
        if self._reopen:
            self._reopen = False
            if self.log is not None:
                self.log.reopen()
                log.info("SIGHUP: log segment reopened")

    def _loop_figures(self) -> dict[str, Any]:
        rk = self.ratekeeper
        p50, p99, worst = rk.lag_percentiles()
        return {"missed_deadlines": rk.missed, "late_cycles": self.late_cycles,
                "late_frames": self.late_frames, "lag_ms_p50": p50, "lag_ms_p99": p99, "lag_ms_max": worst}

    def _collect_garbage(self, rk: Ratekeeper, cycles: int) -> None:
        remaining = rk.next_ns - self.hooks.monotonic_ns()
        if remaining < GC_SLACK * rk.period_ns:
            return
        if cycles % 6000 == 0:
            gc.collect(2)
        elif cycles % 100 == 0:
            gc.collect(1)
        elif cycles % 10 == 0:
            gc.collect(0)

    def _shutdown(self) -> None:
        gc.enable()
        self.notifier.stopping()
        self.link.close()
        if self._deferred is not None:
            self._deferred.flush()
            self.log.close()
            log.info("MCAP closed: %s", ", ".join(str(p) for p in self.log.paths))
