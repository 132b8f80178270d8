"""One estimator cycle's plumbing, shared by ``tyrewatch run`` and ``tyrewatch replay``.

frames in → :class:`InputDecoder` → :class:`Estimator` → TFE_* frames out → the MCAP log.
Nothing here reads a clock or touches a bus: the daemon passes its monotonic cycle
times and sends what :meth:`Pipeline.cycle` returns; replay passes log times and
discards them. So a recording replayed gives what the truck computed live.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol

import can

from tyrewatch.config import Config
from tyrewatch.estimator.core import Estimate, Estimator, EstimatorParams
from tyrewatch.j1939.codec import ROLLOVER_WARNINGS, STALE_BIT, STATES, InputDecoder, OutputEncoder
from tyrewatch.j1939.imitation import OWN_PGNS, ImitationGuard
from tyrewatch.replay import APPLY_GUARD_NS, step_by_log_time

#: TFE_STATUS goes out at this period and on every change (INTERFACE.md section 2).
STATUS_PERIOD_NS = 100_000_000
#: /diagnostics is a slow topic: its counters change little from one cycle to the next.
DIAGNOSTICS_PERIOD_NS = 1_000_000_000


class Log(Protocol):
    """What the pipeline needs of a log (``tyrewatch.mcaplog.EstimateLog``)."""

    def frame(self, t_ns: int, arbitration_id: int, extended: bool, data: bytes, direction: str) -> None: ...
    def inputs(self, t_ns: int, values: dict[str, float | None]) -> None: ...
    def forces(self, t_ns: int, values: dict[str, float | None], state: str) -> None: ...
    def status(self, t_ns: int, fields: dict[str, Any]) -> None: ...
    def diagnostics(self, t_ns: int, counters: dict[str, Any]) -> None: ...


class DeferredLog:
    """A :class:`Log` that holds each record until :meth:`flush` writes it to ``target``.

    The daemon's cycle puts its TFE_* frames on the bus before it spends time on the
    MCAP writer (encoding, a chunk's compression now and then): the records keep their
    order and content, only the moment they are written moves after the send.
    """

    def __init__(self, target: Any) -> None:
        self.target = target
        self._held: list[tuple[Callable[..., None], tuple[Any, ...]]] = []

    def frame(self, t_ns: int, arbitration_id: int, extended: bool, data: bytes, direction: str) -> None:
        self._held.append((self.target.frame, (t_ns, arbitration_id, extended, data, direction)))

    def inputs(self, t_ns: int, values: dict[str, float | None]) -> None:
        self._held.append((self.target.inputs, (t_ns, values)))

    def forces(self, t_ns: int, values: dict[str, float | None], state: str) -> None:
        # The estimator may reuse its dict for the next step: hold a copy.
        self._held.append((self.target.forces, (t_ns, dict(values), state)))

    def status(self, t_ns: int, fields: dict[str, Any]) -> None:
        self._held.append((self.target.status, (t_ns, fields)))

    def diagnostics(self, t_ns: int, counters: dict[str, Any]) -> None:
        self._held.append((self.target.diagnostics, (t_ns, counters)))

    def flush(self) -> None:
        held, self._held = self._held, []
        for write, args in held:
            write(*args)


_MAX_TIME_NS = 1 << 63  # a log time tyrewatch writes (MCAP's are u64; below it for int64 readers)


def frame_time_ns(msg: can.Message) -> int:
    """A frame's time in ns; logs and kernel timestamps carry microseconds, and rounding
    there makes a live run and its recording agree to the nanosecond."""
    return round(msg.timestamp * 1e6) * 1000


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


class Pipeline:
    """Decoder, estimator, encoder and log of one tyrewatch node.

    ``transmit`` false: :meth:`cycle` returns no frame (listen-only; the estimates are
    still computed and logged). ``source_address`` is the claimed address; change it with
    :meth:`set_address` after an address claim. ``log_outputs``: log the frames
    :meth:`cycle` returns as sent (replay, which sends nothing, records what it would
    send); the daemon logs with :meth:`log_sent` what really went out.
    """

    def __init__(self, config: Config, *, log: Log | None = None, transmit: bool = True,
                 source_address: int | None = None, log_outputs: bool = True,
                 **estimator_overrides: Any) -> None:
        self.config = config
        rate = config.estimator.rate_hz
        self.estimator = Estimator(EstimatorParams.from_config(config, rate_hz=rate, **estimator_overrides))
        self.period_ns = round(1e9 / rate)
        address = config.bus.preferred_address if source_address is None else source_address
        self.decoder = InputDecoder.for_bus(config.bus)
        self.decoder.own_address = address
        self.encoder = OutputEncoder(address)
        self.log = log
        self.transmit = transmit
        self.log_outputs = log_outputs
        self.estimate: Estimate | None = None
        self.cycles = 0
        self.frames_received = 0
        self.frames_sent = 0
        self._sequence = 0
        self._status_key: tuple[int, int, int] | None = None
        self._status_ns: int | None = None
        self._diagnostics_ns: int | None = None
        #: Extra /diagnostics sections (the daemon's loop, J1939 and bus figures), asked
        #: for only when a /diagnostics message is due: computing them costs the daemon's
        #: loop more than the record itself.
        self.extra_diagnostics: Callable[[], dict[str, Any]] | None = None
        #: (first, resumed) cycle instants of each silence replay cut (step_by_log_time)
        self.silences: list[tuple[int, int]] = []
        # group → signal → time (ns) of the last frame carrying that signal's error code
        self._errors: dict[str, dict[str, int]] = {}
        # Frames imitating tyrewatch are dropped before the decoder. Strict (every frame from
        # our address is someone else's) only where the caller sends and reports each frame
        # with log_sent: a recording or a listener sees tyrewatch's own frames as received.
        self.imitation = ImitationGuard(address, strict=transmit and not log_outputs)
        # Bound once: receive runs for every frame, and the two objects never change.
        self._decode = self.decoder.decode
        self._handle = self.estimator.handle

    def set_address(self, address: int | None) -> None:
        """Our source address changed (address claim): outputs go from it, and frames
        from it are recognised as our own. None: we hold none (the claim was lost and no
        address was free); outputs keep the last one (nothing is sent then) and frames from
        it belong to its new holder."""
        if address is not None:
            self.encoder.source_address = address
        self.decoder.own_address = address
        self.imitation.address = address

    def receive(self, msg: can.Message) -> None:
        """One frame from the bus or the recording: logged, decoded, handed over.

        Its timestamp is first rounded to the microsecond a log keeps, so the estimator
        sees the same times live as in the replay of the log. A frame that imitates
        tyrewatch (:mod:`tyrewatch.j1939.imitation`) is logged and counted, never decoded."""
        self.frames_received += 1
        try:
            t_ns = round(msg.timestamp * 1e6) * 1000  # frame_time_ns, without its call
        except (ValueError, OverflowError, TypeError):  # NaN, ±inf, None: no time to apply it at
            t_ns = -1
        if not 0 <= t_ns < _MAX_TIME_NS:  # nor one an MCAP log time (u64 ns) can hold
            self.decoder.counters["bad_timestamp"] += 1
            return
        msg.timestamp = t_ns / 1e9
        can_id = msg.arbitration_id
        if self.log is not None:
            self.log.frame(t_ns, can_id, msg.is_extended_id, bytes(msg.data), "rx")
        guard = self.imitation
        # Two integer tests per frame here; the full check only for frames from our address
        # or of our PGNs (none, on a bus without an imitator).
        try:
            imitates = (can_id & 0xFF == guard.address or (can_id >> 8) & 0x3FFFF in OWN_PGNS) \
                and guard.check(msg, t_ns)
        except Exception:  # not a usable frame (a fuzzer's): the decoder counts it as malformed
            imitates = False
        if imitates:
            return
        d = self._decode(msg)
        if d is not None:
            self._handle(d.timestamp, d.name, d.values)
            if d.errors:
                seen = self._errors.setdefault(d.name, {})
                for signal in d.errors:
                    seen[signal] = t_ns

    def erratic_inputs(self) -> frozenset[tuple[str, str]]:
        """(group, DBC signal) of the inputs the estimator's plausibility checks find wrong
        now (for DM1's FMI 2)."""
        return self.estimator.checks.erratic

    def erratic_names(self) -> list[str]:
        """``erratic_inputs`` as "GROUP.Signal", sorted: how the log, the summary and the
        monitor name them."""
        return [f"{g}.{sig}" for g, sig in sorted(self.estimator.checks.erratic)]

    def recent_errors(self, t_ns: int, window_ns: int = 1_000_000_000) -> dict[str, list[str]]:
        """Input group → the signals that arrived with the J1939 error indicator within
        ``window_ns`` before ``t_ns`` (for DM1's FMI 19)."""
        out = {}
        for group, signals in sorted(self._errors.items()):
            recent = sorted(s for s, t in signals.items() if t_ns - t <= window_ns)
            if recent:
                out[group] = recent
        return out

    def log_sent(self, t_ns: int, msg: can.Message) -> None:
        """A frame the caller sent (with ``log_outputs`` false: every frame it sent)."""
        self.frames_sent += 1
        self.imitation.sent(msg)
        if self.log is not None:
            self.log.frame(t_ns, msg.arbitration_id, msg.is_extended_id, bytes(msg.data), "tx")

    def cycle(self, t_ns: int, missed: int = 0) -> list[can.Message]:
        """Step the estimator at ``t_ns``; the TFE_* frames due now (none when not
        transmitting). ``missed``: the daemon's missed-deadline count so far."""
        e = self.estimator.step(t_ns / 1e9)
        self.estimate = e
        self.cycles += 1
        t = t_ns / 1e9
        out = self.encoder.encode(e.values, t) if self.transmit else []
        key = (int(e.state), int(e.rollover), int(e.stale))
        status_due = (key != self._status_key or self._status_ns is None
                      or t_ns - self._status_ns >= STATUS_PERIOD_NS)
        if status_due:
            if self.transmit:
                out.append(self.encoder.encode_status(*key, missed, self._sequence, t))
            self._status_key, self._status_ns = key, t_ns
        log = self.log
        if log is not None:
            log.inputs(t_ns, self.input_values())
            log.forces(t_ns, e.values, STATES[key[0]])
            if status_due:
                log.status(t_ns, self.status_fields(e, missed))
            if self._diagnostics_ns is None or t_ns - self._diagnostics_ns >= DIAGNOSTICS_PERIOD_NS:
                log.diagnostics(t_ns, self.diagnostics())
                self._diagnostics_ns = t_ns
            if self.log_outputs:
                for msg in out:
                    log.frame(t_ns, msg.arbitration_id, True, bytes(msg.data), "tx")
        if status_due:
            self._sequence = (self._sequence + 1) % 16
        if self.log_outputs:
            self.frames_sent += len(out)
        return out

    def input_values(self) -> dict[str, float | None]:
        """The estimator's current inputs in SI units (None where never received)."""
        return {name: _finite_or_none(s.value) for name, s in self.estimator.inputs.signals.items()}

    def status_fields(self, e: Estimate, missed: int) -> dict[str, Any]:
        return {
            "state": STATES[int(e.state)],
            "rollover": ROLLOVER_WARNINGS[int(e.rollover)],
            "stale_inputs": int(e.stale),
            "stale": [g for g, bit in STALE_BIT.items() if e.stale >> bit & 1],
            # Inputs that arrive and are wrong: why the state is what it is when no group is stale.
            "erratic": self.erratic_names(),
            "missed_deadlines": int(missed),
            "sequence": self._sequence,
        }

    def diagnostics(self) -> dict[str, Any]:
        d = self.decoder
        out: dict[str, Any] = {
            "frames_received": self.frames_received,
            "frames_sent": self.frames_sent,
            "cycles": self.cycles,
            "rejected": dict(sorted(d.counters.items())),
            "decoded": dict(sorted(d.decoded.items())),
            "active_sources": {str(pgn): sa for pgn, sa in sorted(d.active_sources.items())},
            "imitation": self.imitation.diagnostics(),
        }
        if self.estimate is not None:
            out["estimator"] = {k: _finite_or_none(float(v)) for k, v in self.estimate.diagnostics.items()}
        if self.extra_diagnostics is not None:
            out.update(self.extra_diagnostics())
        return out


def replay_pipeline(config: Config, log: Log | None = None) -> Pipeline:
    """The pipeline of an offline replay (``tyrewatch replay``, ``tyrewatch batch``): it
    sends nothing, but logs what the node would have sent; with no log to keep them the
    TFE_* frames are not encoded at all (5-10 % of a replay). The estimates are the same
    either way."""
    return Pipeline(config, log=log, transmit=config.bus.transmit and log is not None)


def replay_frames(messages: Iterable[can.Message], pipeline: Pipeline) -> Iterator[tuple[int, Estimate]]:
    """Run ``pipeline`` over recorded ``messages`` timed by their timestamps: yields
    (cycle time in ns, its Estimate) for every cycle over the recording's span.
    Frames the recording marks as sent (``is_rx`` false: a tyrewatch log's own
    outputs) are not inputs and are skipped."""

    def cycle(t_ns: int) -> Estimate:
        pipeline.cycle(t_ns)
        assert pipeline.estimate is not None
        return pipeline.estimate

    rx = (m for m in messages if m.is_rx)
    yield from step_by_log_time(rx, pipeline.period_ns, pipeline.receive, cycle,
                                bad_timestamp=lambda: pipeline.decoder.counters.update(["bad_timestamp"]),
                                guard_ns=APPLY_GUARD_NS,
                                silence=lambda start, end: pipeline.silences.append((start, end)))
