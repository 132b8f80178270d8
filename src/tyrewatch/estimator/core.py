"""The estimator: fed decoded groups by ``handle``, stepped at a fixed rate by ``step``.

Pure: numbers in, numbers out. The daemon, replay, benchmarks and tests all drive this
class the same way (openpilot's locationd pattern): ``handle(t, group, values)`` for
each decoded frame as it arrives, ``step(t)`` once per cycle, which returns one
``Estimate`` with the output names of INTERFACE.md section 2.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, cast

import numpy as np

from tyrewatch.estimator import dynamics as dyn
from tyrewatch.estimator import payload, validity
from tyrewatch.estimator.differentiator import GATE_TOL_X1, RESET_X1, SIGMA_X1, SuperTwistingDifferentiator
from tyrewatch.estimator.filters import FilteredDifference
from tyrewatch.estimator.inputs import GROUPS, KMH, InputMap, InputState, Signal, _mean, _mean2
from tyrewatch.estimator.observer import (
    RandomWalkKalman,
    SquareSuperTwistingObserver,
    SquareVariableGainSMO,
    least_squares,
    row_scale,
)
from tyrewatch.estimator.plausibility import MOVING, Plausibility
from tyrewatch.estimator.roll import RollEstimator
from tyrewatch.estimator.vertical import (
    AXLE_NAMES,
    P_ATM,
    ROUGH_ROAD_PA,
    AxleArrays,
    BellowPressureFilter,
    RolloverMonitor,
    VerticalForces,
)
from tyrewatch.names import OUTPUT_NAMES

DIFF_TAU = 0.03  # s, the least-squares peer's derivative filter
ROLL_LAG = 0.15  # s, how a body's roll lags its lateral acceleration, without the bellows to say
VELOCITIES = ("yaw_rate", "omega_front", "omega_rear", "trailer_yaw_rate", "omega_trailer")


class State(IntEnum):
    STARTING = 0
    CONVERGING = 1
    VALID = 2
    DEGRADED = 3
    FAULT = 4


# Bellow groups: the axles they carry and their signals, left then right per axle.
_BELLOWS = {
    "ASC4": ((0, 1), ("BellowPressFrontAxleLeft", "BellowPressFrontAxleRight",
                      "BellowPressRearAxleLeft", "BellowPressRearAxleRight")),
    "TRLR_SUSP1": ((2, 3), ("Axle1LeftBellowPressure", "Axle1RightBellowPressure",
                            "Axle2LeftBellowPressure", "Axle2RightBellowPressure")),
    "TRLR_SUSP2": ((4,), ("Axle3LeftBellowPressure", "Axle3RightBellowPressure")),
}


@dataclass(frozen=True)
class AxleParams:
    name: str
    unit: int
    position: float
    mass: float
    roll_inertia: float
    track: float
    spring_track: float
    bellow_area: float
    brake_gain: float
    # Optional [[axle]] keys (config.AXLE_DAMPER_LIMITS): with all three the vertical
    # forces add the dampers' force (vertical.AxleGeometry.from_axle reads them).
    spring_rate: float | None = None
    damper_bump: float | None = None
    damper_rebound: float | None = None


_XYZ = tuple[float, float, float]


@dataclass(frozen=True)
class EstimatorParams:
    rigid: dyn.RigidParams
    axles: tuple[AxleParams, ...]
    sensor_tractor: tuple[float, float, float]
    sensor_trailer: tuple[float, float, float]
    cog_height_tractor: float
    cog_height_trailer: float
    rate_hz: float = 100.0
    roll_gradient: float = 0.16  # rad per g, see roll.py and docs/tuning.md
    tyre_trail: float = 0.045  # m, pneumatic trail of the tyres (aligning moments)
    cornering_coefficient: float = 5.5  # 1/rad, an axle's cornering stiffness per N of load
    # The observer: super_twisting (default: the most accurate on lateral forces across
    # the bundled scenarios, docs/accuracy.md) | smo (the paper's) | kalman | least_squares.
    method: str = "super_twisting"
    # The observers' gains (docs/tuning.md): super-twisting k1 (N^½/s) and k3 (N/s²); the
    # variable-gain SMO's k_min (N/s), k_rel (1/s) and equivalent-value filter tau (s).
    observer_k1: float = 3.0e3
    observer_k3: float = 2.0e5
    smo_k_min: float = 2.0e5
    smo_k_rel: float = 25.0
    smo_tau: float = 0.02
    # The trailer's load: "adopt" the one the bellows weigh when it is not this config's
    # (payload.py), or "config": a mismatch is a fault (for a truck weighed per trip).
    trailer_load: str = "adopt"
    # The trailer's x balance's share w in the hitch's x row (dynamics.SQUARE_ROWS):
    # None = M1²/(M1² + M2²), the masses' inverse-variance weight (dynamics.hitch_x_weight),
    # which follows an adopted trailer's mass; 1 = the trailer's x balance alone.
    hitch_x_weight: float | None = None

    @classmethod
    def from_config(cls, cfg: Any, **overrides: Any) -> EstimatorParams:
        """From a parsed config: a mapping with [tractor], [trailer], [[axle]] (as
        tomllib gives it) or an object with those attributes; the tuning constants from
        its [estimator] table where it has them (``overrides`` win)."""

        def part(name: str) -> Any:
            return cfg[name] if isinstance(cfg, Mapping) else getattr(cfg, name)

        est = (cfg.get("estimator", {}) if isinstance(cfg, Mapping) else getattr(cfg, "estimator", None))
        for name in _TUNING_KEYS:
            value = est.get(name) if isinstance(est, Mapping) else getattr(est, name, None)
            if value is not None and name not in overrides:
                overrides[name] = value

        tractor, trailer = part("tractor"), part("trailer")
        axles_raw = part("axle") if isinstance(cfg, Mapping) else part("axles")

        def val(obj: Any, key: str) -> Any:
            return obj[key] if isinstance(obj, Mapping) else getattr(obj, key)

        def optional(obj: Any, key: str) -> float | None:
            v = obj.get(key) if isinstance(obj, Mapping) else getattr(obj, key, None)
            return None if v is None else float(v)

        axles = tuple(
            AxleParams(str(val(a, "name")), 0 if val(a, "unit") == "tractor" else 1,
                       float(val(a, "position")),
                       float(val(a, "mass")), float(val(a, "roll_inertia")), float(val(a, "track")),
                       float(val(a, "spring_track")), float(val(a, "bellow_area")),
                       float(val(a, "brake_gain")), optional(a, "spring_rate"),
                       optional(a, "damper_bump"), optional(a, "damper_rebound"))
            for a in axles_raw
        )
        return cls(
            rigid=dyn.RigidParams.from_config(tractor, trailer), axles=axles,
            sensor_tractor=cast(_XYZ, tuple(float(x) for x in val(tractor, "sensor_position"))),
            sensor_trailer=cast(_XYZ, tuple(float(x) for x in val(trailer, "sensor_position"))),
            cog_height_tractor=float(val(tractor, "cog_height")),
            cog_height_trailer=float(val(trailer, "cog_height")),
            **overrides,
        )


@dataclass
class Estimate:
    """One cycle's output: INTERFACE.md section 2 names (None when not valid)."""

    t: float
    values: dict[str, float | None]
    state: State
    rollover: int
    stale: int
    diagnostics: dict[str, float] = field(default_factory=dict)


class Estimator:
    """Tyre, hitch and vertical forces of a tractor + semi-trailer from its J1939 inputs.

    Each cycle runs in plain floats: the square system through ``dynamics.SquareSystem``
    (closed-form elimination, only cos/sin of δ and θ change per cycle), the observers'
    ``Square*`` forms, the differentiator's per-signal scalar steps, the wheel loads'
    scalar form. ``tyrewatch.estimator.reference.ReferenceEstimator`` is the same cycle on
    numpy arrays, the baseline the tests and ``bench/bench_estimator.py`` compare with.
    The Kalman and least-squares peers keep numpy (dense 9-row algebra).
    """

    def __init__(self, p: EstimatorParams,
                 differentiator: Callable[[int], Any] | None = None):
        rp = p.rigid
        self.inputs = InputState()
        self.map = InputMap(rp.rw, rp.rwt, tuple(a.brake_gain for a in p.axles))
        self._trailer_brake_gain = 2.0 * sum(self.map.brake_gain[2:])
        self._handlers: dict[str, Callable[[float, Mapping[str, float]], None]] = {
            "VDC2": self._on_vdc2, "HRW": self._on_hrw, "EEC1": self._on_eec1, "ETC2": self._on_etc2,
            "EBC3": self._on_ebc3, "ASC4": self._on_asc4, "TRLR_DYN": self._on_trlr_dyn,
            "TRLR_WS": self._on_trlr_ws, "TRLR_SUSP1": self._on_trlr_susp1,
            "TRLR_SUSP2": self._on_trlr_susp2, "CCVS1": self._on_ccvs1}
        self._bellow_queue: list[tuple[Any, ...]] = []
        #: Bellow frames ``handle`` holds for the next ``step`` (64 ≈ 0.4 s of the three
        #: groups); beyond it, ``handle`` feeds the filter itself, so memory stays bounded
        #: for a caller that never steps.
        self.bellow_queue_limit = 64
        if differentiator is None:
            # Step 1 is the robust exact differentiator; the explicit-inversion peer keeps
            # the filtered finite difference it is defined with (MODEL.md §5).
            differentiator = ((lambda n: FilteredDifference(n, tau=DIFF_TAU)) if p.method == "least_squares"
                              else (lambda n: SuperTwistingDifferentiator(n, SIGMA_X1, reset_error=RESET_X1)))
        self.diff = differentiator(5)
        self._last_used = [-math.inf] * 5
        self.t: float | None = None
        self.observer_restarts = 0
        # The trailer's load (payload.py): weighed by the bellows (from the start and after
        # each standstill), and adopted when it is not the params'.
        self.trailer_weighing = TRAILER_WEIGHING if p.trailer_load == "adopt" else TRAILER_CONFIGURED
        self._standstill_since = -math.inf
        self.trailer_adoptions = 0
        self.trailer_refused = ""  # why the last weighing was not adopted ("" if it was, or none)
        self._build(p, None)

    @property
    def _weighing(self) -> bool:
        return self.trailer_weighing == TRAILER_WEIGHING

    def _build(self, p: EstimatorParams, bellow_filter: BellowPressureFilter | None) -> None:
        """Everything the vehicle's parameters shape, from ``p``: at the start, and again
        when the trailer's load is adopted (then the inputs, the differentiator and the
        bellow filter, which the parameters do not shape, carry on)."""
        self.p = p
        rp = p.rigid
        self.scale = row_scale(rp)
        self.square = dyn.SquareSystem(rp, p.tyre_trail, p.hitch_x_weight)
        scale_sq = [float(self.scale[k]) for k in dyn.SQUARE_ROWS]
        if p.method == "super_twisting":
            self.observer: Any = SquareSuperTwistingObserver(scale_sq, p.observer_k1, p.observer_k3)
        elif p.method == "smo":
            self.observer = SquareVariableGainSMO(scale_sq, p.smo_k_min, p.smo_k_rel, p.smo_tau)
        elif p.method == "kalman":
            self.observer = RandomWalkKalman()
        elif p.method == "least_squares":
            self.observer = SquareVariableGainSMO(scale_sq)  # unused: its residual stays zero
        else:
            raise ValueError(f"unknown method {p.method!r}")
        self._roll = (RollEstimator(p.roll_gradient), RollEstimator(p.roll_gradient))
        self._theta = 0.0
        self.validity = validity.Validity()
        self._residual_lp = [0.0] * 8
        self._converged = False
        self._implausible_since: float | None = None
        self._rollover_level = 0
        # Step 3: the ten wheel loads from the bellows (slip-based trailer split; the
        # damper term on the axles whose config gives spring_rate and damper rates).
        self.vertical = VerticalForces(AxleArrays.from_config(p.axles, rp.rw, rp.rwt),
                                       split="slip", monitor=RolloverMonitor(),
                                       cornering_coefficient=p.cornering_coefficient,
                                       filter_=bellow_filter)
        self._bias_1 = AccelBias()
        self._bias_t = AccelBias()
        self.state = State.STARTING
        self.condition = math.nan
        # Constant for the vehicle, so computed once (the same expressions step used).
        self._loads = self._static_group_loads()
        # Cross-checks of the inputs (plausibility.py): sensors that send wrong numbers.
        self.checks = Plausibility(p.axles, rp.rw, rp.rwt, rp.steering_ratio, self._loads)
        self._doubt = 0  # last cycle's stale (once seen) or erratic groups, for ``_trust``
        # Tractor, trailer: yaw rate and wheels fit to learn biases from; bellows fit for the roll.
        self._ay_lagged = [math.nan, math.nan]  # the lateral accelerometers through ROLL_LAG
        trailer_x = np.array([a.position for a in p.axles if a.unit == 1])
        self._scrub_gain = dyn.tridem_scrub_gain(trailer_x, self._loads[2], p.cornering_coefficient)
        # Per unit, (ℓs·A, index of the left bellow, of the right) of each axle for M_s.
        self._roll_terms = tuple(
            tuple((a.spring_track / 2 * a.bellow_area, 2 * i, 2 * i + 1)
                  for i, a in enumerate(p.axles) if a.unit == unit) for unit in (0, 1))
        self._weight = (rp.m1 + rp.m2) * dyn.G
        self._residual_limit = 0.05 * rp.m1 * dyn.G
        self._x_row_limit = 0.1 * rp.m1 * dyn.G
        # An observer state no truck reaches: a residual row beyond the train's weight, or
        # a super-twisting integral beyond five weights a second. Fault-free the bundled
        # drives stay 12× and 16× below (21 kN cold, 116 kN/s). Garbage inputs (a fuzzer's
        # storm) wind the integral up to 10⁷ and more, which it unwinds at only k3 per
        # second: the estimate stayed *converging* for 10 s of clean frames after one.
        self._observer_limits = (self._weight, 5.0 * self._weight)
        self._roughness: list[float] = []  # the bellow filter's per axle, this cycle (Pa)

    # ------------------------------------------------------------------ inputs
    def handle(self, t: float, group: str, values: Mapping[str, float]) -> None:
        """One decoded input group (its DBC name) received at ``t``; ``values`` by DBC
        signal name in the DBC's units, NaN when missing (``Decoded.values``).

        Each group has its own handler doing what ``InputMap.update`` does for it, the same
        floating-point operations in the same order, without the generic loops (a mapping
        that lacks one of the group's signals takes ``InputMap`` itself). The bellow groups'
        pressures are queued and fed to the bellow filter when ``step`` starts: the same
        updates in the same order, since nothing reads the filter in between, but the
        filter's cost (≈ 14 µs a bellow frame, more than its decode and dispatch together)
        is the cycle's, not the frame's (docs/performance.md § 1).
        """
        if not self.checks.accept(t, group, values):
            return  # older than the group's last frame: a clock stepped back
        on = self._handlers.get(group)
        if on is not None:
            try:
                on(t, values)
                return
            except KeyError:  # handlers read every signal before they change anything
                pass
        if group in _MAPPED_GROUPS:
            self.map.update(self.inputs, group, t, values)
        bellows = _BELLOWS.get(group)
        if bellows is not None:
            axles, names = bellows
            self._queue_bellows((t, axles, *(values.get(n, math.nan) for n in names)))

    def _queue_bellows(self, sample: tuple[Any, ...]) -> None:
        """(t, axles, their pressures in kPa ...) for the bellow filter, at the next step."""
        q = self._bellow_queue
        q.append(sample)
        if len(q) >= self.bellow_queue_limit:
            self._feed_bellows()

    def _feed_bellows(self) -> None:
        """The queued bellow samples into the filter, in arrival order, in Pa (kPa × 1000.0
        here rather than in ``handle``: the same product, and no list per frame).

        A gauge pressure at or below vacuum is no measurement, and the filter would take a
        fractional power of the negative absolute pressure it implies (a complex number,
        then a TypeError): it goes in as NaN, which the filter skips. Decoded frames
        cannot carry one (the J1939 field has no sign); a caller of ``handle`` can."""
        q, self._bellow_queue = self._bellow_queue, []
        on_bellows = self.vertical.on_bellows
        for t, axles, *kpa in q:
            on_bellows(t, axles, [p * 1000.0 if p > _VACUUM_KPA else math.nan for p in kpa])

    def _on_vdc2(self, t: float, v: Mapping[str, float]) -> None:
        steer, yaw, ay, ax = (v["SteerWheelAngle"], v["YawRate"], v["LateralAcceleration"],
                              v["LongitudinalAcceleration"])
        st = self.inputs
        if _isfinite(yaw) or _isfinite(steer) or _isfinite(ay) or _isfinite(ax) or _any_finite(v):
            _arrived(st, "VDC2", t)
        sigs = st.signals
        g = sigs.get
        if _isfinite(steer):
            s = g("steer_wheel_angle") or _signal(sigs, "steer_wheel_angle")
            s.value, s.time, s.count = steer, t, s.count + 1
        if _isfinite(yaw):
            s = g("yaw_rate") or _signal(sigs, "yaw_rate")
            s.value, s.time, s.count = yaw, t, s.count + 1
        if _isfinite(ay):
            s = g("ay_sensor") or _signal(sigs, "ay_sensor")
            s.value, s.time, s.count = ay, t, s.count + 1
        if _isfinite(ax):
            s = g("ax_sensor") or _signal(sigs, "ax_sensor")
            s.value, s.time, s.count = ax, t, s.count + 1

    def _on_hrw(self, t: float, v: Mapping[str, float]) -> None:
        fl, fr, rl, rr = (v["FrontAxleLeftWheelSpeed"], v["FrontAxleRightWheelSpeed"],
                          v["RearAxleLeftWheelSpeed"], v["RearAxleRightWheelSpeed"])
        st = self.inputs
        if _isfinite(fl) or _isfinite(fr) or _isfinite(rl) or _isfinite(rr) or _any_finite(v):
            _arrived(st, "HRW", t)
        sigs = st.signals
        g = sigs.get
        rw = self.map.wheel_radius
        front = _mean2(fl, fr) * KMH  # InputMap._hrw's front * KMH, its first product
        omega = front / rw
        if _isfinite(omega):
            s = g("omega_front") or _signal(sigs, "omega_front")
            s.value, s.time, s.count = omega, t, s.count + 1
        omega = _mean2(rl, rr) * KMH / rw
        if _isfinite(omega):
            s = g("omega_rear") or _signal(sigs, "omega_rear")
            s.value, s.time, s.count = omega, t, s.count + 1
        if _isfinite(front):
            s = g("speed_front") or _signal(sigs, "speed_front")
            s.value, s.time, s.count = front, t, s.count + 1

    def _on_eec1(self, t: float, v: Mapping[str, float]) -> None:
        torque, speed = v["ActualEnginePercentTorque"], v["EngineSpeed"]
        st = self.inputs
        if _isfinite(torque) or _isfinite(speed) or _any_finite(v):
            _arrived(st, "EEC1", t)
        sigs = st.signals
        g = sigs.get
        if _isfinite(torque):
            s = g("engine_torque_pct") or _signal(sigs, "engine_torque_pct")
            s.value, s.time, s.count = torque, t, s.count + 1
        if _isfinite(speed):
            s = g("engine_speed") or _signal(sigs, "engine_speed")
            s.value, s.time, s.count = speed, t, s.count + 1

    def _on_etc2(self, t: float, v: Mapping[str, float]) -> None:
        ratio = v["TransmissionActualGearRatio"]
        st = self.inputs
        if _isfinite(ratio) or _any_finite(v):
            _arrived(st, "ETC2", t)
        sigs = st.signals
        g = sigs.get
        if _isfinite(ratio):
            s = g("gear_ratio") or _signal(sigs, "gear_ratio")
            s.value, s.time, s.count = ratio, t, s.count + 1

    def _on_ebc3(self, t: float, v: Mapping[str, float]) -> None:
        fl, fr, rl, rr = (v["BrkApplPressFrontAxleLeftWheel"], v["BrkApplPressFrontAxleRightWheel"],
                          v["BrkApplPressRearAxle1LeftWheel"], v["BrkApplPressRearAxle1RightWheel"])
        st = self.inputs
        if _isfinite(fl) or _isfinite(fr) or _isfinite(rl) or _isfinite(rr) or _any_finite(v):
            _arrived(st, "EBC3", t)
        sigs = st.signals
        g = sigs.get
        gain = self.map.brake_gain
        torque = gain[0] * (fl + fr)
        if _isfinite(torque):
            s = g("brake_torque_front") or _signal(sigs, "brake_torque_front")
            s.value, s.time, s.count = torque, t, s.count + 1
        torque = gain[1] * (rl + rr)
        if _isfinite(torque):
            s = g("brake_torque_rear") or _signal(sigs, "brake_torque_rear")
            s.value, s.time, s.count = torque, t, s.count + 1

    def _on_asc4(self, t: float, v: Mapping[str, float]) -> None:
        fl, fr, rl, rr = (v["BellowPressFrontAxleLeft"], v["BellowPressFrontAxleRight"],
                          v["BellowPressRearAxleLeft"], v["BellowPressRearAxleRight"])
        st = self.inputs
        if _isfinite(fl) or _isfinite(fr) or _isfinite(rl) or _isfinite(rr) or _any_finite(v):
            _arrived(st, "ASC4", t)
        sigs = st.signals
        g = sigs.get
        if _isfinite(fl):
            s = g("bellow_0") or _signal(sigs, "bellow_0")
            s.value, s.time, s.count = fl, t, s.count + 1
        if _isfinite(fr):
            s = g("bellow_1") or _signal(sigs, "bellow_1")
            s.value, s.time, s.count = fr, t, s.count + 1
        if _isfinite(rl):
            s = g("bellow_2") or _signal(sigs, "bellow_2")
            s.value, s.time, s.count = rl, t, s.count + 1
        if _isfinite(rr):
            s = g("bellow_3") or _signal(sigs, "bellow_3")
            s.value, s.time, s.count = rr, t, s.count + 1
        self._queue_bellows((t, (0, 1), fl, fr, rl, rr))

    def _on_trlr_dyn(self, t: float, v: Mapping[str, float]) -> None:
        yaw, ay, ax, art = (v["TrailerYawRate"], v["TrailerLateralAcceleration"],
                            v["TrailerLongitudinalAcceleration"], v["ArticulationAngle"])
        st = self.inputs
        if _isfinite(yaw) or _isfinite(ay) or _isfinite(ax) or _isfinite(art) or _any_finite(v):
            _arrived(st, "TRLR_DYN", t)
        sigs = st.signals
        g = sigs.get
        if _isfinite(yaw):
            s = g("trailer_yaw_rate") or _signal(sigs, "trailer_yaw_rate")
            s.value, s.time, s.count = yaw, t, s.count + 1
        if _isfinite(ay):
            s = g("trailer_ay_sensor") or _signal(sigs, "trailer_ay_sensor")
            s.value, s.time, s.count = ay, t, s.count + 1
        if _isfinite(ax):
            s = g("trailer_ax_sensor") or _signal(sigs, "trailer_ax_sensor")
            s.value, s.time, s.count = ax, t, s.count + 1
        if _isfinite(art):
            s = g("articulation") or _signal(sigs, "articulation")
            s.value, s.time, s.count = art, t, s.count + 1

    def _on_trlr_ws(self, t: float, v: Mapping[str, float]) -> None:
        a, b, c, d = (v["Axle1LeftWheelSpeed"], v["Axle1RightWheelSpeed"], v["Axle2LeftWheelSpeed"],
                      v["Axle2RightWheelSpeed"])
        st = self.inputs
        if _isfinite(a) or _isfinite(b) or _isfinite(c) or _isfinite(d) or _any_finite(v):
            _arrived(st, "TRLR_WS", t)
        sigs = st.signals
        g = sigs.get
        omega = _mean(a, b, c, d) * KMH / self.map.trailer_wheel_radius
        if _isfinite(omega):
            s = g("omega_trailer") or _signal(sigs, "omega_trailer")
            s.value, s.time, s.count = omega, t, s.count + 1

    def _on_trlr_susp1(self, t: float, v: Mapping[str, float]) -> None:
        l1, r1, l2, r2 = (v["Axle1LeftBellowPressure"], v["Axle1RightBellowPressure"],
                          v["Axle2LeftBellowPressure"], v["Axle2RightBellowPressure"])
        st = self.inputs
        if _isfinite(l1) or _isfinite(r1) or _isfinite(l2) or _isfinite(r2) or _any_finite(v):
            _arrived(st, "TRLR_SUSP1", t)
        sigs = st.signals
        g = sigs.get
        if _isfinite(l1):
            s = g("bellow_4") or _signal(sigs, "bellow_4")
            s.value, s.time, s.count = l1, t, s.count + 1
        if _isfinite(r1):
            s = g("bellow_5") or _signal(sigs, "bellow_5")
            s.value, s.time, s.count = r1, t, s.count + 1
        if _isfinite(l2):
            s = g("bellow_6") or _signal(sigs, "bellow_6")
            s.value, s.time, s.count = l2, t, s.count + 1
        if _isfinite(r2):
            s = g("bellow_7") or _signal(sigs, "bellow_7")
            s.value, s.time, s.count = r2, t, s.count + 1
        self._queue_bellows((t, (2, 3), l1, r1, l2, r2))

    def _on_trlr_susp2(self, t: float, v: Mapping[str, float]) -> None:
        left, right, brake = (v["Axle3LeftBellowPressure"], v["Axle3RightBellowPressure"],
                              v["TrailerBrakePressure"])
        st = self.inputs
        if _isfinite(left) or _isfinite(right) or _isfinite(brake) or _any_finite(v):
            _arrived(st, "TRLR_SUSP2", t)
        sigs = st.signals
        g = sigs.get
        if _isfinite(left):
            s = g("bellow_8") or _signal(sigs, "bellow_8")
            s.value, s.time, s.count = left, t, s.count + 1
        if _isfinite(right):
            s = g("bellow_9") or _signal(sigs, "bellow_9")
            s.value, s.time, s.count = right, t, s.count + 1
        # InputMap._trlr_susp2's 2.0 * sum(gains) * p, its product computed once.
        torque = self._trailer_brake_gain * brake
        if _isfinite(torque):
            s = g("brake_torque_trailer") or _signal(sigs, "brake_torque_trailer")
            s.value, s.time, s.count = torque, t, s.count + 1
        self._queue_bellows((t, (4,), left, right))

    def _on_ccvs1(self, t: float, v: Mapping[str, float]) -> None:
        if _any_finite(v):  # its time only (plausibility and diagnostics)
            _arrived(self.inputs, "CCVS1", t)

    # ------------------------------------------------------------------ one cycle
    def step(self, t: float) -> Estimate:
        if self._bellow_queue:
            self._feed_bellows()
        if self.p.trailer_load == "adopt":
            # Before anything reads the params: an adoption rebuilds them.
            self._weigh_trailer(t)
        p, rp = self.p, self.p.rigid
        dt = 1.0 / p.rate_hz if self.t is None else max(t - self.t, 1e-4)
        # Cycle times are epoch seconds, good to ~0.2 µs as floats: a nominal step comes
        # out as 0.0099999904 s. Snapped, the step no longer depends on where the run
        # starts, so a live run and the replay of its log agree bit for bit.
        if abs(dt - 1.0 / p.rate_hz) < 1e-6:
            dt = 1.0 / p.rate_hz
        self.t = t
        sig = self.inputs.signals
        # First: it takes erratic wheels out of the axle speeds (and judges them knowing
        # whether the road is rough).
        self._roughness = self.vertical.filter.roughness()
        self.checks.update(t, dt, self.inputs, self._roughness)
        if self.p.trailer_load == "adopt":
            self._weigh_if_loaded_standing()
        # Every other input this cycle uses, read once (NaN if never seen).
        (steer, ay_s, ax_s, ay_t, ax_t, brake_f, brake_r, brake_t, gear, engine, omega_t,
         *bellows) = [sig.get(name, _NO_SIGNAL).value for name in _STEP_INPUTS]

        # Step 1: derivatives of the five measured velocities.
        x, xdot = self._derivatives(sig, t, dt)
        r1, r2 = x[0], x[3]
        delta = steer / rp.steering_ratio
        theta = self._articulation(sig.get("articulation", _NO_SIGNAL), t, r1, r2, dt)

        # Accelerations of the units' CoGs (lever arms, roll).
        roll1, roll2 = self._roll
        m1, m2 = self._roll_moments(bellows)
        # Nothing is learned from a unit whose yaw rate or wheels are stale or erratic
        # (``_trust``; found by the fault campaign). Bellows in doubt: the roll is then
        # the roll gradient's γ·a_y, lagged as the body
        # lags the lateral acceleration (without the lag, a lane change's fy_front is off
        # by 14 % of its peak for half a second).
        learn1, learn2, springs1, springs2 = self._trust()
        lag = 1.0 - math.exp(-dt / ROLL_LAG)
        lp = self._ay_lagged
        for k, a in enumerate((ay_s, ay_t)):
            if math.isfinite(a):
                lp[k] = lp[k] + lag * (a - lp[k]) if math.isfinite(lp[k]) else a
        g_phi1 = (roll1.update(m1, ay_s, x[1] * rp.rw, r1 if learn1 else math.nan, xdot[0], dt) if springs1
                  else roll1.update(math.nan, lp[0], math.nan, math.nan, 0.0, dt))
        g_phi2 = (roll2.update(m2, ay_t, x[4] * rp.rwt, r2 if learn2 else math.nan, xdot[3], dt) if springs2
                  else roll2.update(math.nan, lp[1], math.nan, math.nan, 0.0, dt))
        ax1, ay1 = dyn.cog_acceleration(ax_s, ay_s - roll1.bias, r1, xdot[0], RollEstimator.angle(g_phi1),
                                        0.0, p.sensor_tractor, p.cog_height_tractor)
        axt, ayt = dyn.cog_acceleration(ax_t, ay_t - roll2.bias, r2, xdot[3], RollEstimator.angle(g_phi2),
                                        0.0, p.sensor_trailer, p.cog_height_trailer)

        # Longitudinal accelerometer bias (and slow pitch): against the free-rolling
        # wheels' acceleration, learned while no brake acts on them.
        axt = self._bias_t.correct(axt, rp.rwt * xdot[4] if learn2 else math.nan, brake_t, dt)
        ax1 = self._bias_1.correct(ax1, rp.rw * xdot[1] if learn1 else math.nan, brake_f, dt)

        spins = (dyn.spin(x[1]), dyn.spin(x[2]), dyn.spin(x[4]))
        tf, tr, tt = dyn.wheel_torques(engine, gear, _zero_nan(brake_f), _zero_nan(brake_r),
                                       _zero_nan(brake_t), rp, spins)
        loads = self._loads
        speed = omega_t * rp.rwt
        scrub = dyn.scrub_moment(self._scrub_gain, r2, speed)
        b = dyn.right_hand_side_floats(rp, xdot[0], xdot[3], xdot[1], xdot[2], xdot[4], tf, tr, tt,
                                       ax1, ay1, axt, ayt, loads[0], loads[1], loads[2], gear, scrub,
                                       x[1] * rp.rw, x[4] * rp.rwt, *spins)
        ready = math.isfinite(delta) and math.isfinite(theta) and all(map(math.isfinite, b))

        # Steps 2 and 3: the forces, then the wheel loads they imply.
        forces: list[float] | None = None
        fz, ltr = _NO_WHEELS, _NO_LTR
        if ready:
            self.square.set_angles(delta, theta)
            forces = self._observe(delta, theta, b, dt)
            fz, ltr, self._rollover_level = self.vertical.wheel_loads(
                t, forces[0], forces[3], delta, forces[4], forces[5], r2, speed, self._roughness)

        # Step 4: state and per-output validity.
        out = None if forces is None else _output_list(forces, fz, ltr)
        state, stale, ok = self._validity(t, dt, ready, forces, b, out)
        if out is None:
            values: dict[str, float | None] = dict.fromkeys(OUTPUT_NAMES)
        elif state is State.VALID:
            values = dict(zip(_LAYOUT, out, strict=True))
        else:
            values = {k: (v if ok[k] else None) for k, v in zip(_LAYOUT, out, strict=True)}
        return Estimate(t, values, state, self._rollover_level if ok["ltr_trailer"] else 0, stale,
                        {"ay1": ay1, "ayt": ayt, "g_phi1": g_phi1, "g_phi2": g_phi2,
                         "roll_gradient_tractor": roll1.gradient, "roll_gradient_trailer": roll2.gradient,
                         **self._check_diagnostics()})

    def _weigh_trailer(self, t: float) -> None:
        """The trailer as the bellows weigh it (payload.py), once each group's load
        average holds ``payload.ADOPT_AFTER`` of data from the start, from moving off after
        a standstill of ``payload.STANDSTILL_S``, or from the moment the load check finds
        the bellows off the params' while standing: adopted if it differs from the params'
        and is a plausible trailer; if it is not, the load check judges as before (a
        mismatch is a fault)."""
        chk = self.checks
        speed = chk.speed
        if math.isfinite(speed):
            if speed < MOVING:
                if self._standstill_since == -math.inf:
                    self._standstill_since = t
            else:
                if -math.inf < self._standstill_since <= t - payload.STANDSTILL_S:
                    self.trailer_weighing = TRAILER_WEIGHING
                    chk.restart_loads()
                self._standstill_since = -math.inf
        if not self._weighing:
            return
        held = chk.load_seconds
        if min(held, default=0.0) < payload.ADOPT_AFTER:
            if max(held, default=0.0) - min(held, default=0.0) >= payload.WEIGH_TIMEOUT_S:
                # One group's bellows not judged while the others' were for that long
                # (missing, or in doubt): the config's masses stand, and the load check
                # judges what it can, as before.
                self.trailer_weighing = self._kept()
            return
        self.trailer_weighing = self._kept()
        loads = chk.measured_loads()
        if loads is None:
            return
        rp = self.p.rigid
        load = payload.weigh(*loads, rp)
        own = sum(a.mass for a in self.p.axles if a.unit == 1)
        why = payload.implausible(load, rp, own)
        self.trailer_refused = why or ""
        if why is not None:
            self.trailer_weighing = TRAILER_REFUSED
            return
        if not payload.differs(load, rp, chk.rough_road and not chk.jacking_corrected):
            return
        self._build(payload.adapted_params(self.p, load.mass, load.hitch_to_cog), self.vertical.filter)
        self.checks.rejected_frames = chk.rejected_frames
        self.checks.carry_loads(chk)
        self.trailer_adoptions += 1
        self.trailer_weighing = TRAILER_ADOPTED

    def _weigh_if_loaded_standing(self) -> None:
        """The bellows left the params' loads (the load check, this cycle) while the truck
        stands: loaded or unloaded at a stop, which is no fault. Weighed again from now
        (standing, the bellows carry the static loads) and on each later change, before
        the validity sees the mismatch; after a weighing refused (a tractor not the
        config's, say) it stays a fault."""
        chk = self.checks
        if (not chk.loads_ok and chk.speed < MOVING
                and self.trailer_weighing not in (TRAILER_WEIGHING, TRAILER_REFUSED)):
            self.trailer_weighing = TRAILER_WEIGHING
            chk.restart_loads()
            # Not valid from here until weighed: the masses are known to be wrong.
            self._converged = False

    def _kept(self) -> int:
        """``trailer_weighing`` when a weighing keeps the params' trailer: the config's,
        or the one adopted before."""
        return TRAILER_ADOPTED if self.trailer_adoptions else TRAILER_CONFIGURED

    def restarts(self) -> tuple[int, int]:
        """(differentiator signals, observer) restarted on inputs no truck makes, since start
        (the filtered-difference peer's differentiator never restarts)."""
        return int(getattr(self.diff, "restarts", 0)), self.observer_restarts

    def _check_diagnostics(self) -> dict[str, float]:
        """The plausibility checks' figures for /diagnostics: the axle loads the bellows
        carry over the configured ones, how many inputs are found erratic."""
        chk = self.checks
        out = dict(zip(_LOAD_RATIO_NAMES, chk.load_ratio, strict=False))
        out["erratic_inputs"] = float(len(chk.erratic))
        # Restarts of the differentiator's signals and of the observer on inputs no truck
        # makes (counts since start): non-zero only after garbage.
        d, o = self.restarts()
        out["differentiator_restarts"] = float(d)
        out["observer_restarts"] = float(o)
        # How rough the road is under each axle (RMS of its bellow pressures' innovations,
        # kPa): above ROUGH_ROAD_KPA the wheel loads miss the axles' hop (docs/vertical.md),
        # and where most axles are, the checks use their rough-road limits (rough_road 1).
        for name, x in zip(ROUGHNESS_NAMES, self._roughness, strict=True):
            out[name] = x * 1e-3
        out["rough_road"] = float(chk.rough_road)
        # The trailer the forces are computed with (the config's, or the bellows' since
        # an adoption), and how many times it was adopted.
        out["trailer_mass"] = self.p.rigid.m2
        out["trailer_hitch_to_cog"] = self.p.rigid.lft
        out["trailer_adoptions"] = float(self.trailer_adoptions)
        out["trailer_weighing"] = float(self.trailer_weighing)
        return out

    def _derivatives(self, sig: Mapping[str, Signal], t: float, dt: float) -> tuple[list[float], list[float]]:
        """(X1 now, Ẋ1): a signal feeds the differentiator only when a new sample of it
        has arrived since the last cycle (NaN otherwise)."""
        x, fresh = [], []
        last = self._last_used
        nan = math.nan
        for i, name in enumerate(VELOCITIES):
            s = sig.get(name, _NO_SIGNAL)
            x.append(s.value)
            if s.time > last[i]:
                last[i] = s.time
                fresh.append(s.value)
            else:
                fresh.append(nan)
        if isinstance(self.diff, SuperTwistingDifferentiator):
            return x, self.diff.update_list(fresh, dt)
        return x, np.asarray(self._differentiate(np.array(fresh), t, dt), dtype=float).tolist()

    def _articulation(self, art: Signal, t: float, r1: float, r2: float, dt: float) -> float:
        """θ: the hitch-angle sensor while fresh; without it θ̇ = r2 − r1, integrated; when
        the checks find it wrong, their filter's θ (the yaw rates' integral since)."""
        if not self.checks.articulation_ok:
            self._theta = self.checks.theta
        elif t - art.time <= 0.05 and math.isfinite(art.value):
            self._theta = art.value
        elif math.isfinite(r1) and math.isfinite(r2):
            self._theta += (r2 - r1) * dt
        return self._theta

    def _trust(self) -> tuple[bool, bool, bool, bool]:
        """(learn tractor, learn trailer, tractor springs, trailer springs): whether each
        unit's yaw rate and wheels were fresh and not found erratic last cycle, so that
        biases may be learned from them (a yaw rate held through a gap, or frozen, in a
        curve would teach the roll estimator that the whole lateral acceleration is the
        accelerometer's bias), and whether its bellows were (else the roll is γ·a_y)."""
        d = self._doubt
        return (not d & _LEARN_BITS[0], not d & _LEARN_BITS[1], not d & _SPRING_BITS[0],
                not d & _SPRING_BITS[1])

    def _roll_moments(self, bellows: list[float]) -> tuple[float, float]:
        """M_s of each unit's air springs from the ten bellow pressures (kPa): the sum of
        ``suspension_roll_moment``, ℓs·A·(p_r − p_l) per axle."""
        out = []
        for terms in self._roll_terms:
            m = 0.0
            for ls_a, left, right in terms:
                m += ls_a * (bellows[right] - bellows[left]) * 1000.0
            out.append(m)
        return out[0], out[1]

    def _observe(self, delta: float, theta: float, b: list[float], dt: float) -> list[float]:
        """Step 2: the eight forces from the nine equations (b: their right-hand sides)."""
        method = self.p.method
        if method in ("super_twisting", "smo"):
            obs = self.observer
            forces = obs.update(self.square, dyn.square_rhs(b, self.square.w), dt)
            if self._observer_wound_up(obs):
                # Started again as at power-up (from zero: the cold start the validity
                # gates are made for), and not converged until it has caught up.
                obs.reset()
                self.observer_restarts += 1
                self._converged = False
            return forces
        A = dyn.system_matrix(delta, theta, self.p.rigid, self.p.tyre_trail)
        bv = np.array(b)
        if method == "least_squares":
            forces, self.condition = least_squares(A, bv, self.scale)
        else:
            forces = self.observer.update(A / self.scale[:, None], bv / self.scale, dt)
        return forces.tolist()

    def _observer_wound_up(self, obs: SquareSuperTwistingObserver | SquareVariableGainSMO) -> bool:
        # (No NaN reaches here: ``ready`` gates the observer on finite right-hand sides.)
        s_max, z_max = self._observer_limits
        s = obs.residual
        if max(s) > s_max or min(s) < -s_max:
            return True
        z = getattr(obs, "z", None)
        return z is not None and (max(z) > z_max or min(z) < -z_max)

    def _validity(self, t: float, dt: float, ready: bool, forces: list[float] | None, b: list[float],
                  out: list[float] | None) -> tuple[State, int, Mapping[str, bool]]:
        """Step 4: (state, stale bits, per-output validity) of this cycle; ``out``: the
        outputs in ``_LAYOUT`` order (None when not ready)."""
        st = self.inputs
        chk = self.checks
        # A required signal sent as n/a goes stale like its group (plausibility.py); the
        # groups with frames dropped for going back in time count as stale this cycle.
        stale = st.stale_groups(t, _ALL_REQUIRED) | chk.missing
        stale |= chk.take_rejected()
        # Groups with an erratic signal: their outputs are blanked and the state degraded
        # (fault after 1 s for a core group) as if stale, but the stale field (TFE_STATUS)
        # keeps to what is stale; DM1 names them (``erratic``).
        blank = stale | chk.suspect_bits
        # What the next cycle may not learn from; a group not seen yet is not lost (the
        # estimate learns as it always did until every group has come).
        seen = _ALL_GROUP_BITS if st.seen_all() else sum(1 << b for g, b in validity.BIT.items()
                                                         if g in st.group_time)
        self._doubt = (stale & seen) | chk.suspect_bits
        # Converged: the observer's residual, averaged over 0.2 s so that the inputs'
        # noise cancels, is small (a persistent residual means it has not caught up).
        small = False
        if ready:
            a = 1.0 - math.exp(-dt / 0.2)
            lim = self._residual_limit
            lp = self._residual_lp
            small = True
            for k, r in enumerate(self.observer.residual):
                lp[k] += a * (r - lp[k])
                small = small and abs(lp[k]) < lim
        # Latched: once converged, a later transient (a pothole through the wheel rows)
        # is the plausibility gates' business; an input gap or a fault clears it.
        if self.state in _UNCONVERGED_STATES or not ready:
            self._converged = False
        # The masses are judged against the bellows after LOAD_WARMUP: not valid before.
        # While the trailer is being weighed (``_weigh_trailer``), masses the bellows
        # contradict are not yet a fault, but nothing is valid with them, nor before every
        # group's loads are judged (on the rough road the trailer's can come 0.5 s after
        # the tractor's: a trailer configured 20 % heavy was valid for 0.8 s).
        if ready and small and self._differentiator_converged() and chk.loads_judged and (
                not self._weighing or (chk.loads_ok and chk.all_loads_judged)):
            self._converged = True
        elif self._weighing and not chk.loads_ok:
            self._converged = False
        # A gate must fail for 0.1 s to count: a pothole spikes the wheel rows for a
        # cycle or two without the estimate being wrong.
        if forces is not None and self._plausible(forces, b):
            self._implausible_since = None
        elif self._implausible_since is None:
            self._implausible_since = t
        plausible = ready and (self._implausible_since is None or t - self._implausible_since < 0.1)
        finite = out is not None and _fed_finite(blank, out)
        # Masses that the bellows contradict make every force wrong: fault, nothing valid.
        level = self.validity.update(t, st.seen_all(), blank, self._converged, plausible, finite,
                                     chk.loads_ok or self._weighing)
        self.state = _STATES[level]
        return self.state, stale, validity.outputs_valid(self.state, blank)

    def _plausible(self, forces: list[float], b: list[float]) -> bool:
        """Gates on what the observer did not use: the two units' x balances, which the
        square system holds only in their blend (the hitch's x row), must close together:
        their residuals' sum, the train's x balance in which Xh cancels (but for
        Xh·(1 − cosθ) + Yh·sinθ), within 10 % of the tractor's weight (20 % on a rough road,
        ``Plausibility.rough_road``); and no lateral force may exceed the weight it acts on.
        (With the trailer's x balance alone in the square system, as before 2026-12-25,
        this was the tractor's x residual: the same sum, its other term zero.)

        On the B/C road the bodies' pitch and bounce shake the longitudinal accelerometer:
        fault-free, the x row's residual held for 0.1 s reaches 45-94 % of the 10 % limit
        there (124 % in sine_sweep_rough on another seed's road: degraded twice for 50-70
        ms), against 22-40 % on the smooth roads."""
        if not all(map(math.isfinite, forces)):
            return False
        sq = self.square
        x_row = abs(sq.tractor_x(forces) - b[5] + sq.trailer_x(forces) - b[7])
        lateral = abs(forces[3]) + abs(forces[4]) + abs(forces[5])
        limit = 2.0 * self._x_row_limit if self.checks.rough_road else self._x_row_limit
        return x_row < limit and lateral < self._weight

    def _differentiator_converged(self) -> bool:
        if isinstance(self.diff, SuperTwistingDifferentiator):
            return self.diff.all_converged(_GATE_TOL)
        return True

    def _differentiate(self, x: np.ndarray, t: float, dt: float) -> np.ndarray:
        if isinstance(self.diff, FilteredDifference):
            return self.diff.update(x, t)
        _, d = self.diff.update(x, dt)
        return d

    def _static_group_loads(self) -> tuple[float, float, float]:
        """Static vertical loads of the front axle, drive axle and trailer axles, N."""
        rp = self.p.rigid
        # Moment balance of each unit with the king-pin load carried by the tractor.
        w2 = rp.m2 * dyn.G
        kingpin = w2 * rp.lrt / (rp.lft + rp.lrt)
        w1 = rp.m1 * dyn.G
        wb = rp.lf + rp.lr
        front = w1 * rp.lr / wb + kingpin * (rp.lr - rp.lh) / wb
        rear = w1 + kingpin - front
        return front, rear, w2 - kingpin


_NO_SIGNAL = Signal()  # what a never-seen input reads as: NaN, infinitely old (never mutated)
_isfinite = math.isfinite
_VACUUM_KPA = -P_ATM / 1000.0  # gauge pressure of vacuum: bellows cannot read below it


def _any_finite(values: Mapping[str, float]) -> bool:
    return any(map(_isfinite, values.values()))


def _arrived(st: InputState, group: str, t: float) -> None:
    """``InputMap.update``'s bookkeeping of a frame with a number in it: the group's time
    and the exponential average of its period."""
    times = st.group_time
    last = times.get(group)
    if last is not None:
        dt = t - last
        if 0.0 < dt < 5.0:
            periods = st.group_period
            prev = periods.get(group, dt)
            periods[group] = prev + 0.1 * (dt - prev)
    times[group] = t


def _signal(sigs: dict[str, Signal], name: str) -> Signal:
    """A new input's Signal in ``InputState.signals``: made on its first finite value, as
    ``InputState.set`` does (the handlers inline the rest of ``set``: it runs for every
    signal of every frame)."""
    s = sigs[name] = Signal()
    return s#: The inputs ``step`` reads besides the velocities and the articulation angle, in the
#: order it unpacks them; the ten bellows last.
_STEP_INPUTS = ("steer_wheel_angle", "ay_sensor", "ax_sensor", "trailer_ay_sensor", "trailer_ax_sensor",
                "brake_torque_front", "brake_torque_rear", "brake_torque_trailer", "gear_ratio",
                "engine_torque_pct", "omega_trailer", *(f"bellow_{i}" for i in range(10)))
_STATES = tuple(State)  # by value: State(v) through the enum machinery costs ~1 µs
_UNCONVERGED_STATES = frozenset((State.STARTING, State.DEGRADED, State.FAULT))
_NO_WHEELS = [math.nan] * 10
_MAPPED_GROUPS = frozenset((*GROUPS, "CCVS1"))  # what InputMap takes (CCVS1: its time only)
_NO_LTR = (math.nan, math.nan)
_GATE_TOL = GATE_TOL_X1.tolist()
_ALL_REQUIRED: Mapping[str, bool] = {}
#: EstimatorParams fields a config's [estimator] table may set (config.EstimatorConfig).
_TUNING_KEYS = ("method", "roll_gradient", "tyre_trail", "cornering_coefficient", "observer_k1",
                "observer_k3", "smo_k_min", "smo_k_rel", "smo_tau", "trailer_load", "hitch_x_weight")
#: What each unit's bias learning (roll, accelerometers) needs: its yaw rate and wheels;
#: then what each unit's roll from the springs needs: its bellows.
_ALL_GROUP_BITS = sum(1 << b for b in validity.BIT.values())
_LOAD_RATIO_NAMES = ("load_ratio_front", "load_ratio_rear", "load_ratio_trailer")
#: The diagnostics' ``trailer_weighing``: being weighed; as configured (the weighing found
#: the config's load, or weighing is off); the weighed load adopted; refused (the loads fit
#: no trailer with the configured tractor: ``Estimator.trailer_refused`` says why, and the
#: load check judges the config's masses as before).
TRAILER_WEIGHING, TRAILER_CONFIGURED, TRAILER_ADOPTED, TRAILER_REFUSED = 0, 1, 2, 3
#: The diagnostics' road roughness per axle (kPa), INTERFACE.md's axle order.
ROUGHNESS_NAMES = tuple(f"bellow_roughness_{a}" for a in AXLE_NAMES)
#: Bellow roughness (kPa) from which an axle's road counts as rough (the damper term's gate).
ROUGH_ROAD_KPA = ROUGH_ROAD_PA * 1e-3
_LEARN_BITS = (1 << validity.BIT["VDC2"] | 1 << validity.BIT["HRW"],
               1 << validity.BIT["TRLR_DYN"] | 1 << validity.BIT["TRLR_WS"])
_SPRING_BITS = (1 << validity.BIT["ASC4"], 1 << validity.BIT["TRLR_SUSP1"] | 1 << validity.BIT["TRLR_SUSP2"])


#: The names of ``_output_list``'s entries (OUTPUT_NAMES' order today; a dict's order
#: is not part of the interface, its keys are, and they are checked here).
_LAYOUT = ("fy_front", "fy_rear", "fy_trailer", "fy_hitch", "fx_front", "fx_rear", "fx_trailer", "fx_hitch",
           *(f"fz_{w}" for w in validity.WHEELS), "ltr_tractor", "ltr_trailer")
if sorted(_LAYOUT) != sorted(OUTPUT_NAMES):
    raise ImportError("core._LAYOUT does not name the outputs of tyrewatch.names.OUTPUT_NAMES")


def _output_list(forces: list[float], fz: list[float], ltr: tuple[float, float]) -> list[float]:
    """The outputs in ``_LAYOUT`` order: fy front, rear, trailer, hitch; fx likewise; the
    ten fz; both LTRs (uF = [Ffx, Frx, Ftx, Ffy, Fry, Fty, Xh, Yh])."""
    ffx, frx, ftx, ffy, fry, fty, xh, yh = forces
    return [ffy, fry, fty, yh, ffx, frx, ftx, xh, *fz, *ltr]


def _fed_finite(stale: int, out: list[float]) -> bool:
    """The outputs whose inputs are all fresh (``validity.mask``) are finite
    (``validity.finite``); with nothing stale, that is all of them."""
    if not stale:
        return all(map(math.isfinite, out))
    fed = validity.cached_mask(stale)
    return all(math.isfinite(v) for name, v in zip(_LAYOUT, out, strict=True) if fed[name])


class AccelBias:
    """Bias of a longitudinal accelerometer, learned against free-rolling wheels.

    A fixed offset of 0.03 m/s² is 900 N on a loaded trailer's x equation, and the body's
    slow pitch adds g·θ; both are slow. While no brake acts on the reference wheels
    (free rolling: r·ω̇ = u̇ within the tyres' small slip changes), the low-passed
    difference between the corrected accelerometer and r·ω̇ is that bias.

    A difference beyond ``gate`` is no bias: garbage inputs (a burst of wrong wheel speeds
    or accelerations) taught it tens of m/s², which took 20 s of clean driving to unlearn
    with the estimate degraded all along (found by bench/fuzz_frames.py). On the bundled
    drives the difference stays below 1.3 m/s² and the bias below 0.09 m/s²; ``limit``
    (15 % of grade in g·θ, plus the sensor's offset) bounds what a long bad stretch can
    teach it.
    """

    def __init__(self, tau: float = 4.0, brake_limit: float = 50.0, gate: float = 3.0, limit: float = 1.5):
        self.tau = tau
        self.brake_limit = brake_limit  # N m of brake torque on the reference wheels
        self.gate = gate  # m/s²
        self.limit = limit  # m/s²
        self.bias = 0.0

    def correct(self, a_sensor: float, a_wheels: float, brake_torque: float, dt: float) -> float:
        difference = a_sensor - a_wheels
        braking = math.isfinite(brake_torque) and brake_torque > self.brake_limit
        if abs(difference) < self.gate and not braking:
            bias = self.bias + (1.0 - math.exp(-dt / self.tau)) * (difference - self.bias)
            self.bias = -self.limit if bias < -self.limit else self.limit if bias > self.limit else bias
        return a_sensor - self.bias


        # Bellows in doubt: the roll is then the roll gradient's γ·a_y, lagged as the body
        # lags the lateral acceleration (without the lag, a lane change's fy_front is off
        # by 14 % of its peak for half a second).
def _zero_nan(x: float) -> float:
    return x if math.isfinite(x) else 0.0
