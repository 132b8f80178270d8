"""The bundled manoeuvres. Each starts from steady straight driving.

Times are recording times: the simulator first drives ``PREROLL`` seconds straight at
the scenario's speed so that every transient of the start has died out before t = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from tyrewatch.sim.driver import Path

PREROLL = 3.0  # s of straight driving before the recording starts


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration: float  # s, recorded
    speed_kmh: float  # initial and reference speed
    payload: float  # kg on the trailer
    # Path for the pure-pursuit driver, built for the actual start speed (m/s);
    # None means open-loop steering from ``steer``.
    path: Callable[[float], Path] | None = None
    steer: Callable[[float], float] | None = None  # steering-wheel angle (rad) at time t
    # Speed reference (m/s, m/s²) at time t given the initial speed.
    speed_ref: Callable[[float, float], tuple[float, float]] | None = None
    road_class: str | None = None  # ISO 8608 class of a rough road, None for smooth

    def reference(self, t: float, v0: float) -> tuple[float, float]:
        if self.speed_ref is None:
            return v0, 0.0
        return self.speed_ref(t, v0)


def _dlc_path(v0: float) -> Path:
    """Double lane change: 3.5 m to the left over 32 m, hold 25 m, back over 32 m.

    Cosine transitions; with the driver's preview the peak lateral acceleration is ≈ 0.3 g.
    """
    ds = 0.25
    x = np.arange(0.0, v0 * (PREROLL + 40.0) + 200.0, ds)
    x0 = v0 * (PREROLL + 4.0)
    a, length, hold = 3.5, 32.0, 25.0
    y = np.zeros_like(x)
    s = x - x0
    up = (s > 0) & (s <= length)
    y[up] = a / 2 * (1 - np.cos(math.pi * s[up] / length))
    y[(s > length) & (s <= length + hold)] = a
    s2 = s - length - hold
    down = (s2 > 0) & (s2 <= length)
    y[down] = a / 2 * (1 + np.cos(math.pi * s2[down] / length))
    return Path.lateral_offset(x, y)


def _curve_path(v0: float) -> Path:
    """Straight, a 40 m clothoid, then a 110 m radius left-hand curve."""
    ds = 0.25
    n = int((v0 * (PREROLL + 40.0) + 200.0) / ds)
    s = np.arange(n) * ds
    s1 = v0 * (PREROLL + 1.5)
    kappa = np.clip((s - s1) / 40.0, 0.0, 1.0) / 110.0
    return Path.from_curvature(kappa, ds)


def _straight_path(v0: float) -> Path:
    ds = 0.5
    x = np.arange(0.0, v0 * (PREROLL + 40.0) + 200.0, ds)
    return Path.lateral_offset(x, np.zeros_like(x))


def _brake_in_curve(t: float, v0: float) -> tuple[float, float]:
    """Hold speed in the curve, then brake at 2.5 m/s² from t = 12 s down to 30 km/h."""
    t0, decel, v_end = 12.0, 2.5, 30.0 / 3.6
    if t < t0:
        return v0, 0.0
    v = v0 - decel * (t - t0)
    if v > v_end:
        return v, -decel
    return v_end, 0.0


def _step_steer(t: float) -> float:
    """0.6 rad at the steering wheel, ramped in 0.25 s from t = 2 s."""
    return 0.6 * float(np.clip((t - 2.0) / 0.25, 0.0, 1.0))


def _sine_sweep(t: float) -> float:
    """Linear chirp 0.1 → 1.5 Hz over 24 s from t = 2 s, 0.3 rad at the steering wheel."""
    tau = t - 2.0
    if tau <= 0.0 or tau >= 24.0:
        return 0.0
    f0, f1, length = 0.1, 1.5, 24.0
    return 0.3 * math.sin(2 * math.pi * (f0 * tau + (f1 - f0) * tau * tau / (2 * length)))


_SMOOTH = (
    Scenario("dlc", "double lane change, 60 km/h, 3.5 m offset (≈ 0.3 g)", 25.0, 60.0,
             22450.0, path=_dlc_path),
    Scenario("brake_turn", "steady 110 m curve at 50 km/h, then braking at 2.5 m/s² in it",
             25.0, 50.0, 22450.0, path=_curve_path, speed_ref=_brake_in_curve),
    Scenario("step_steer", "0.6 rad steering-wheel step at 70 km/h, part load", 20.0, 70.0,
             12000.0, steer=_step_steer),
    Scenario("sine_sweep", "steering sweep 0.1-1.5 Hz at 70 km/h", 27.0, 70.0, 22450.0,
             steer=_sine_sweep),
)


def _on_rough_road(s: Scenario) -> Scenario:
    """The same manoeuvre on straight_rough's road: where the smooth set's wheel-speed
    and bellow checks met their first false alarms (docs/reliability.md)."""
    return replace(s, name=f"{s.name}_rough", description=f"{s.description}, on an ISO 8608 class B/C road",
                   road_class="B/C")


def _stop_and_go(t: float, v0: float) -> tuple[float, float]:
    """Brake at 2 m/s² from t = 3 s to a standstill, stand 25 s, drive off at 0.8 m/s²
    to 20 km/h."""
    t1, decel, hold, accel, v_end = 3.0, 2.0, 25.0, 0.8, 20.0 / 3.6
    t_stop = t1 + v0 / decel
    if t < t1:
        return v0, 0.0
    if t < t_stop:
        return v0 - decel * (t - t1), -decel
    if t < t_stop + hold:
        return 0.0, 0.0
    v = accel * (t - t_stop - hold)
    return (v, accel) if v < v_end else (v_end, 0.0)


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        *_SMOOTH,
        Scenario("straight_rough", "straight at 70 km/h on an ISO 8608 class B/C road", 25.0,
                 70.0, 12000.0, path=_straight_path, road_class="B/C"),
        *map(_on_rough_road, _SMOOTH),
    )
}

#: Simulated on request (``tyrewatch simulate``) and by the tests, not bundled: the release
#: targets are stated for a moving truck, and at a standstill the lateral forces have no
#: peak to be a share of. stop_go is where the load check met its first false alarm
#: (driving off moved load off the front axle: plausibility.LOAD_AX).
EXTRA: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("stop_go", "50 km/h, braking at 2 m/s² to a standstill, 25 s standing, driving off to "
                 "20 km/h", 48.0, 50.0, 22450.0, path=_straight_path, speed_ref=_stop_and_go),
        # The same drive with step_steer's part load: a recording spliced from the two
        # while the truck stands is a trailer unloaded at a stop (tests/estimator/
        # test_stop_and_go.py), which the simulator, whose masses are fixed, cannot drive.
        Scenario("stop_go_part", "stop_go with the part load (12 t of payload)", 48.0, 50.0, 12000.0,
                 path=_straight_path, speed_ref=_stop_and_go),
    )
}
SIMULATED: dict[str, Scenario] = {**SCENARIOS, **EXTRA}
