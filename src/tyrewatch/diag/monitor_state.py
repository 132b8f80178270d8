"""What ``tyrewatch monitor`` shows, as immutable snapshots of a running :class:`Pipeline`.

The monitor's loop feeds frames (:meth:`MonitorState.frame`, then the pipeline) and
cycles the pipeline on its own thread; the screen is drawn on rich's refresh thread. The
two share only :class:`Snapshot` objects, built here on the loop's thread and never
changed afterwards, so drawing never reads the estimator while it is being updated.

Rates are frames per second of each PGN over the last ``RATE_WINDOW`` of frame time;
freshness is the age of an input group's last valid frame (the estimator's own
``group_time``) at the snapshot's cycle.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import can

from tyrewatch.estimator.core import TRAILER_ADOPTED, TRAILER_REFUSED, TRAILER_WEIGHING, Estimator
from tyrewatch.j1939.codec import INPUT_GROUPS, ROLLOVER_WARNINGS, STALE_BIT, STATES, database
from tyrewatch.names import OUTPUT_NAMES
from tyrewatch.pipeline import Pipeline

RATE_WINDOW = 1.0  # s
KMH = 3.6  # km/h per m/s

#: Group → (estimator input, label, unit, factor from the estimator's SI value to the unit shown).
DISPLAY: dict[str, tuple[tuple[str, str, str, float], ...]] = {
    "VDC2": (("steer_wheel_angle", "steer", "rad", 1.0), ("yaw_rate", "yaw", "rad/s", 1.0),
             ("ay_sensor", "ay", "m/s²", 1.0), ("ax_sensor", "ax", "m/s²", 1.0)),
    "HRW": (("speed_front", "v front", "km/h", KMH), ("omega_rear", "ω rear", "rad/s", 1.0)),
    "EEC1": (("engine_torque_pct", "torque", "%", 1.0), ("engine_speed", "engine", "rpm", 1.0)),
    "ETC2": (("gear_ratio", "gear ratio", "", 1.0),),
    "EBC3": (("brake_torque_front", "brake front", "kN m", 1e-3),
             ("brake_torque_rear", "brake rear", "kN m", 1e-3)),
    "ASC4": tuple((f"bellow_{i}", label, "kPa", 1.0) for i, label in enumerate(("FL", "FR", "RL", "RR"))),
    "TRLR_DYN": (("trailer_yaw_rate", "yaw", "rad/s", 1.0), ("trailer_ay_sensor", "ay", "m/s²", 1.0),
                 ("trailer_ax_sensor", "ax", "m/s²", 1.0), ("articulation", "θ", "rad", 1.0)),
    "TRLR_WS": (("omega_trailer", "ω", "rad/s", 1.0),),
    "TRLR_SUSP1": tuple((f"bellow_{4 + i}", label, "kPa", 1.0)
                        for i, label in enumerate(("1L", "1R", "2L", "2R"))),
    "TRLR_SUSP2": (("bellow_8", "3L", "kPa", 1.0), ("bellow_9", "3R", "kPa", 1.0),
                   ("brake_torque_trailer", "brake", "kN m", 1e-3)),
    "CCVS1": (),
}


@dataclass(frozen=True)
class InputValue:
    label: str
    value: float | None
    unit: str


@dataclass(frozen=True)
class GroupLine:
    group: str
    pgn: int
    rate_hz: float
    nominal_hz: float | None
    age_s: float | None  # since its last valid frame; None: never
    stale: bool
    source: int | None
    values: tuple[InputValue, ...]


@dataclass(frozen=True)
class Snapshot:
    source: str
    t: float | None  # s, the cycle's time (epoch)
    elapsed_s: float
    state: str
    rollover: str
    stale: tuple[str, ...]
    groups: tuple[GroupLine, ...]
    estimates: tuple[tuple[str, float | None], ...]  # OUTPUT_NAMES order, None: not valid
    other_rates: tuple[tuple[int, str, float], ...]  # (PGN, name, frames/s) of the other PGNs seen
    frames: int
    cycles: int
    note: str | None
    trailer: str = ""  # the trailer the estimator computes with (weighed by its bellows or not)
    erratic: tuple[str, ...] = ()  # "GROUP.Signal" the plausibility checks find wrong (DM1's FMI 2)

    def estimate(self, name: str) -> float | None:
        return dict(self.estimates)[name]


class MonitorState:
    """Per-PGN frame times for the rate column; snapshots of ``pipeline``."""

    def __init__(self, pipeline: Pipeline, source: str) -> None:
        self.pipeline = pipeline
        self.source = source
        self.db = database()
        self._times: dict[int, deque[float]] = {}
        self._first: float | None = None
        self._pgn_of = {g: self.db.group(g).pgn for g in INPUT_GROUPS}

    def frame(self, msg: can.Message) -> None:
        """A frame about to go to the pipeline (every frame, of any PGN)."""
        if msg.is_error_frame or not msg.is_extended_id:
            return
        can_id = msg.arbitration_id
        pgn = (can_id >> 8) & (0x3FF00 if (can_id >> 16) & 0xFF < 240 else 0x3FFFF)
        times = self._times.get(pgn)
        if times is None:
            times = self._times[pgn] = deque()
        times.append(msg.timestamp)
        if self._first is None:
            self._first = msg.timestamp

    def _rate(self, pgn: int, t: float) -> float:
        times = self._times.get(pgn)
        if not times:
            return 0.0
        while times and times[0] <= t - RATE_WINDOW:
            times.popleft()
        return sum(1 for x in times if x <= t) / RATE_WINDOW

    def snapshot(self, t_ns: int | None, note: str | None = None) -> Snapshot:
        p = self.pipeline
        e = p.estimate
        t = t_ns / 1e9 if t_ns is not None else None
        inputs = p.estimator.inputs
        stale_bits = int(e.stale) if e is not None else 0
        lines = []
        for g in INPUT_GROUPS:
            pgn = self._pgn_of[g]
            seen = inputs.group_time.get(g)
            age = t - seen if t is not None and seen is not None else None
            bit = STALE_BIT.get(g)
            values = tuple(InputValue(label, _scaled(inputs.get(name), factor), unit)
                           for name, label, unit, factor in DISPLAY[g])
            cycle = self.db.group(g).cycle_ms
            lines.append(GroupLine(g, pgn, self._rate(pgn, t) if t is not None else 0.0,
                                   1000.0 / cycle if cycle else None, age,
                                   bit is not None and bool(stale_bits >> bit & 1),
                                   p.decoder.active_sources.get(pgn), values))
        inputs_pgns = set(self._pgn_of.values())
        others = []
        for pgn in sorted(self._times):
            if pgn in inputs_pgns or t is None:
                continue
            group = self.db.by_pgn.get(pgn)
            others.append((pgn, group.name if group is not None else "unknown", self._rate(pgn, t)))
        if e is None:
            estimates: tuple[tuple[str, float | None], ...] = tuple((n, None) for n in OUTPUT_NAMES)
            state, rollover = "starting", "none"
        else:
            estimates = tuple((n, _finite(e.values.get(n))) for n in OUTPUT_NAMES)
            state, rollover = STATES[int(e.state)], ROLLOVER_WARNINGS[int(e.rollover)]
        elapsed = t - self._first if t is not None and self._first is not None else 0.0
        erratic = tuple(p.erratic_names())
        return Snapshot(self.source, t, max(elapsed, 0.0), state, rollover,
                        tuple(g for g, bit in STALE_BIT.items() if stale_bits >> bit & 1), tuple(lines),
                        estimates, tuple(others), p.frames_received, p.cycles, note,
                        trailer_text(p.estimator), erratic)


def trailer_text(est: Estimator) -> str:
    """The trailer's load as the estimator holds it (estimator/payload.py)."""
    rp = est.p.rigid
    load = f"{rp.m2 / 1000:.1f} t, CoG {rp.lft:.2f} m behind the king pin"
    w = est.trailer_weighing
    if w == TRAILER_WEIGHING:
        # Weighed again after a standstill, the trailer in use may be an adopted one.
        whose = "as its bellows weighed it before" if est.trailer_adoptions else "the config's"
        return f"trailer {load} ({whose}), being weighed by its bellows"
    if w == TRAILER_ADOPTED:
        return f"trailer {load}, as its bellows weighed it"
    if w == TRAILER_REFUSED:
        return f"trailer {load}: the bellows' loads fit no trailer under this tractor"
    return f"trailer {load} (the config's)"


def _finite(x: float | None) -> float | None:
    return x if x is not None and math.isfinite(x) else None


def _scaled(x: float, factor: float) -> float | None:
    return x * factor if math.isfinite(x) else None
