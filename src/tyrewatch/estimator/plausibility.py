"""Plausibility: inputs that arrive on time, in range, with no error code, and are wrong.

A frozen gyro keeps sending its last reading, a transducer drifts, a second ECU sends a
group with other numbers, a receiver's clock steps back: no input goes stale, so the
gates of ``core`` (staleness, the observer's residual, the tractor's x balance) pass and
the estimate is computed from it and called valid. The fault campaign
(``bench/fault_campaign.py``, docs/reliability.md) measured exactly that. These checks
compare the inputs with each other where the physics ties them, and name the signal
that disagrees (``erratic``: for DM1, FMI 2 *data erratic*). Each check, and why it holds
(fault-free figures: the bundled scenarios, smooth and rough):

- **time**: a group's frames must not go back in time (a clock stepped back, a log
  spliced). Such a frame is dropped: its sample would be filed at a time that has
  passed, and the differentiator would see the vehicle's state jump. The group's frames
  are used again once newer than the last one accepted; the checks restart and judge
  nothing for ``RESTART_QUIET`` (the groups resume one by one), the estimate converges
  again (``core``: the groups count as stale for that cycle).
- **missing**: a signal the estimator needs, sent as n/a (or in error) in a group that
  still arrives, goes stale exactly like a group that stops (``inputs.py`` keeps its
  last value, so without this its group looked fresh and the held value was used).
- **stuck**: a noisy analog signal (gyros, lateral accelerations, articulation, bellow
  pressures, wheel speeds) that repeats one raw value for ``STUCK_S`` while the truck
  moves. The simulator's sensors never repeat one for more than 3 samples; a real
  sensor's noise is above these fields' resolution too (1/8192 rad/s, 1/2048 m/s²,
  0.1 kPa, 1/256 km/h). Steering, brakes, torque and gear may legitimately hold still.
- **noise**: the RMS of a gyro's or wheel speed's second difference is √6 × its white
  noise (the motion's own share is 100× smaller at these rates); ``NOISE_LIMIT`` and
  ``WHEEL_NOISE_LIMIT`` are 3× the simulated sensors'. Not on a rough road: there a
  driven or braked wheel's slip swings with its tyre load at the axle's hop, and the
  limit of the drive axle's and the trailer's wheels is ``WHEEL_NOISE_LIMIT_ROUGH`` (as an
  ABS's rough-road detection does, the road is told from the bellow pressures:
  ``rough_road``). The bellow pressures likewise, where they come every 20 ms:
  ``BELLOW_NOISE_LIMIT`` (4× the simulated sensors'; with the body's roll and bounce
  they reach 1.6× it), ``BELLOW_NOISE_LIMIT_ROUGH`` on a rough road (the hop is in it), and
  ``BELLOW_NOISE_RATIO`` × the median bellow's, so that a road turning rough, which
  raises them all, is no sensor's fault.
- **yaw rates against the wheels**: a non-driven axle's wheels roll at u ∓ r·track/2
  whatever its lateral slip, so (v_right − v_left)/track is the unit's yaw rate (over
  cos δ on the steered front axle). The tractor is checked against its front axle (the
  drive axle's differential lets its wheels' difference read ≈ 0.8 r in the simulator),
  the trailer against its first two axles; the residual, low-passed over ``YAW_TAU``, is
  ≤ 0.007 rad/s fault-free, the limit ``YAW_LIMIT`` + ``YAW_SHARE``·|r|. Not while
  braking or accelerating hard (|a_x| > ``SLIP_AX``: the left and right wheels' brake
  slip differ in a curve, 0.04-0.1 rad/s at 2.5 m/s² in brake_turn). Real tyres' radii
  differ left to right: 0.3 % is 0.025 rad/s at 60 km/h, so a truck with worse needs
  the per-axle offset learning an ESC does (not done here).
- **wheel speeds against each other**: each of the eight, corrected by its unit's yaw
  rate for its side, against their median: ≤ 0.9 km/h fault-free (braking in a curve).
  A wheel found wrong is left out of its axle's speed (the other wheel of the axle
  carries it) rather than blanking the estimate.
- **articulation against the yaw rates**: θ̇ = r2 − r1. A complementary filter
  integrates the yaw rates and is pulled towards the sensor with ``THETA_TAU``; its
  distance from the sensor is the check (≤ 0.01 rad fault-free). A constant offset is
  not observable that way, and costs little (the campaign measures it). A failed sensor
  is not a failed estimate: θ is then integrated from the yaw rates, as without one.
- **trailer bellows against each other**: a trailer's axles on one side share their air
  (one levelling valve per side), so each pressure follows its siblings'; low-passed over
  ``SIBLING_TAU`` the fault-free deviation is ≤ 33 kPa (a lane change, the rough road), so
  1 bar is found in 0.2 s and 0.5 bar not reliably; a lane change or braking on the rough
  road reaches 53 kPa (59 on another seed's road), and there the limit is
  ``SIBLING_LIMIT_ROUGH`` while the trailer manoeuvres (1 bar in ≈ 0.5 s): while its
  acceleration changes, not while it holds a turn or a braking, which do not drive the
  siblings apart; driving calmly or in a steady turn on it the deviation stays within
  40 kPa, and the smooth limit holds (1 bar in 0.2 s).
  The tractor has one bellow per side and axle, nothing to compare with: a tractor
  bellow's offset is found only when it moves its axle's load past the load check's
  tolerance.
- **configured masses against the bellows**: each tractor axle's and the trailer
  group's load, Σ p·A + the axles' own weight, averaged over ``LOAD_TAU`` while neither
  braking nor accelerating (|a_x| ≤ ``LOAD_AX``: a_x moves load from one axle to another,
  the front's by ≈ 14 % of its static load per m/s² with the full trailer), must be
  within ``LOAD_TOLERANCE`` of the static load the config implies
  (fault-free within 2.2 % on the smooth roads, 6.4 % on the rough one, after 0.5 s).
  Wrong masses make every force wrong: a mismatch is a fault (validity.py), and the
  ratios are in the estimate's diagnostics.

A finding is held for ``HOLD_S`` after its condition clears, so that an intermittent
fault does not make the state flicker, and it stands while its check cannot judge
(standing, crawling, braking hard): only a passing check clears it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from tyrewatch.estimator.inputs import GROUPS, KMH, STALE_PERIODS, InputState, Signal
from tyrewatch.estimator.validity import BIT
from tyrewatch.estimator.vertical import ROUGH_ROAD_PA

STUCK_S = 0.5  # s of one repeated raw value (and ≥ STUCK_SAMPLES samples)
STUCK_SAMPLES = 10
MOVING = 5.0 / 3.6  # m/s: below this a sensor may rest (and the wheel speeds read ~0)
CHECK_SPEED = 15.0 / 3.6  # m/s: the yaw-rate check needs wheel speeds well above their floor
YAW_TAU = 0.2  # s, low-pass of the yaw-rate residuals (fault-free ≤ 0.005 rad/s after it)
YAW_LIMIT = 0.015  # rad/s, + YAW_SHARE of |r|: 2× the worst fault-free residual (0.007)
YAW_SHARE = 0.05
#: Two trailer axles' yaw rates further apart than this many yaw limits (raw samples: one
#: axle's noise is ≈ 0.006 rad/s at the simulated 0.03 km/h) put the blame on a wheel.
AXLES_DISAGREE = 2.0
NOISE_LIMIT = 0.015  # rad/s, RMS of a gyro's 2nd difference: 3× the simulated √6 × 0.002
NOISE_A = 1.0 / 50  # per sample: a 0.5 s average of a 10 ms gyro
NOISE_GAP = 0.025  # s: samples further apart than this (two lost) are not consecutive
SLIP_AX = 1.0  # m/s²: harder braking or traction suspends the yaw-rate check
SLIP_HOLD = 0.5  # s it stays suspended after (the slip differences settle)
WHEEL_NOISE_LIMIT = 0.25  # km/h, RMS of a wheel speed's 2nd difference: 3.4× the simulated √6 × 0.03
#: km/h, the same on a rough road (``rough_road``) for the drive axle's and the trailer's
#: wheels: there the tyre loads swing at the axles' hop and a driven or braked wheel's slip
#: with them, 0.42-0.52 km/h fault-free in a lane change, step steer and braking in a curve
#: on the B/C road (1.4× that). Not the front wheels: no drive torque, and their brake slip
#: stayed at 0.16 km/h there, so a noisy front wheel is still found before the yaw-rate
#: check, which judges the tractor's gyro against that axle, blames the gyro for it.
WHEEL_NOISE_LIMIT_ROUGH = 0.75
WHEEL_NOISE_A = 1.0 / 25  # per sample: a 0.5 s average of a 20 ms wheel speed
WHEEL_TAU = 0.2  # s
#: kPa, RMS of a bellow pressure's 2nd difference at 20 ms: 4× the simulated √6 × 1.5 kPa
#: (fault-free ≤ 5.9 on the smooth roads, the body's roll and bounce included; up to 9.6
#: on a rough one before it is judged rough). On a rough road (``rough_road``) the axles'
#: hop is in it, up to 42 kPa fault-free on the B/C road (44 with the trailer unloaded at
#: once), and the limit is ``BELLOW_NOISE_LIMIT_ROUGH`` (2.3× that): a sensor
#: at 10× its noise (37 kPa) is then lost in the road, as its wheel loads are already
#: (docs/vertical.md).
BELLOW_NOISE_LIMIT = 15.0
BELLOW_NOISE_LIMIT_ROUGH = 100.0
BELLOW_NOISE_A = 1.0 / 25  # per sample: a 0.5 s average of a 20 ms bellow pressure
#: ... and above this multiple of the median bellow's RMS. Fault-free ≤ 1.8 driving on a
#: road judged smooth (3.2 while a trailer is unloaded at once at a stop, at 0.39 of the
#: limit). Entering a rough road took one bellow to 0.64 of the limit before the road was
#: judged rough (the bundled drives spliced to their rough-road twins): every bellow's
#: rises. Figures: ``python bench/plausibility_margins.py``.
BELLOW_NOISE_RATIO = 3.0
#: s: bellow samples further apart are not consecutive. Judged only on groups sent at
#: 20 ms: at ASC4's standard 100 ms (INTERFACE.md) the body's own roll and bounce are in
#: the second difference (≈ 0.9 × their amplitude at 1.5 Hz), and no sample is consecutive.
BELLOW_NOISE_GAP = 0.03
#: As ``NOISE_CLIP``, but 4: a pressure may step (a load dropped on the trailer, a kerb),
#: and a step is two samples of |2nd difference| = its height. Clipped at 2× the limit,
#: a step adds ≤ 0.31 limit² however high it is; a sensor at 10× its noise is found
#: within 15 samples (0.28-0.33 s in the fault campaign).
BELLOW_NOISE_CLIP = 4.0
#: The most one sample's squared second difference adds to a noise average, as a multiple
#: of the limit²: enough that a sensor at 10× its noise is found within 5 samples, little
#: enough that a storm of garbage (a 100 km/h jump is 10⁵ limit²) is forgotten in ≈ 1.4 s
#: of clean samples (ln 16 / the average's weight) rather than 6-8 s.
NOISE_CLIP = 16.0
WHEEL_LIMIT = 1.5  # km/h, + WHEEL_SHARE of the speed
WHEEL_SHARE = 0.02
THETA_TAU = 2.0  # s: the complementary filter's pull towards the hitch-angle sensor
THETA_LIMIT = 0.03  # rad (fault-free ≤ 0.01)
SIBLING_TAU = 0.3  # s
SIBLING_LIMIT = 50.0  # kPa (fault-free ≤ 33 after SIBLING_TAU, on every smooth-road scenario)
#: kPa on a rough road while the trailer manoeuvres (its a_y or a_x more than
#: ``MANOEUVRE_A`` off their average over ``MANOEUVRE_TAU``, within ``MANOEUVRE_HOLD_S``):
#: fault-free 53 (seed 0) and 59 (seed 1) in the lane change and the braking's onset.
#: Driving calmly on that road, or holding the step steer's 0.25 g turn or the braking,
#: they stay within 40 (38.5 braking in the turn, 40.0 straight on seed 1's road;
#: ``python bench/plausibility_margins.py``) and the smooth limit holds. (Until 2026-12-25
#: the size of a_y or a_x, not its change, said manoeuvre: a steady turn kept the rough
#: limit, and a 0.5 bar offset in the braking on that road was valid while wrong 9.1 s,
#: now 0.6 s.)
SIBLING_LIMIT_ROUGH = 80.0
MANOEUVRE_A = 1.0  # m/s², the trailer's lateral or longitudinal acceleration off its average
MANOEUVRE_HOLD_S = 1.0  # s
MANOEUVRE_TAU = 1.0  # s
#: s the road stays rough after the median axle's bellow roughness fell back below the
#: vertical forces' gate (``ROUGH_ROAD_PA``; the median, as one faulty transducer's noise
#: is not a road): the checks' averages forget the road's share that slowly.
ROUGH_HOLD_S = 1.0
LOAD_TAU = 3.0  # s
#: m/s², the tractor's |a_x| above which the bellows' loads are not averaged. Driving off
#: from a stop at 0.8 m/s² with the full trailer took the front axle to −11 % of its
#: static load, and with the earlier gate (``SLIP_AX``, 1 m/s²) the estimate into fault
#: 6 s into the acceleration. 0.4 keeps that shift within 6 %; the accelerometer's noise
#: and the rough road's pitch pass it in 16 % of the samples (0.5 % pass 0.5).
LOAD_AX = 0.4
LOAD_WARMUP = 0.3  # s of bellow data before the loads are judged: no later than the estimate converges
LOAD_TOLERANCE = 0.10  # share of the static load
LOAD_HYSTERESIS = 0.8  # once out, back in only within this share of the tolerance
HOLD_S = 1.0  # s a finding is held after its condition clears
CHECK_EVERY = 0.035  # s: the wheel, yaw-rate and sibling checks every other 20 ms frame
#: s: the longest step those checks' low-passes take. Their usual one is 40 ms; after a
#: gap in the frames (0.2 s bursts of loss) a longer step would let the first samples
#: after it — groups resuming one by one, a yaw rate not yet fresh in a braked turn —
#: weigh as much as a tenth of a second of agreement, and flag every wheel.
CHECK_DT_MAX = 0.045
#: s: the loads' check runs on each tractor bellow frame (20 ms): sampled any slower, a
#: rough road's 10-12 Hz axle hop aliases into the loads' mean (every 0.1 s, straight_rough's
#: rear loads read 10 % off and blanked the estimate for 0.2 s after its warm-up).
LOAD_EVERY = 0.015
LOAD_DT_MAX = 0.1  # s: the longest step the loads' low-pass takes (after a gap)
RESTART_QUIET = 0.2  # s without judging after frames went back in time (10 of the slowest 20 ms groups)
FRESH_S = 0.06  # s: a sample older than this (three 20 ms cycles) is not compared
G = 9.81
_NOISE_CLIP = NOISE_CLIP * NOISE_LIMIT * NOISE_LIMIT
_WHEEL_NOISE_CLIP = NOISE_CLIP * WHEEL_NOISE_LIMIT * WHEEL_NOISE_LIMIT

#: The signals each group must carry for the estimate (InputState names); the bellows are
#: added per configured axle. The articulation angle is optional (INTERFACE.md §1).
REQUIRED: dict[str, tuple[str, ...]] = {
    "VDC2": ("steer_wheel_angle", "yaw_rate", "ay_sensor", "ax_sensor"),
    "HRW": ("omega_front", "omega_rear"),
    "EEC1": ("engine_torque_pct",),
    "ETC2": ("gear_ratio",),
    "EBC3": ("brake_torque_front", "brake_torque_rear"),
    "ASC4": (),
    "TRLR_DYN": ("trailer_yaw_rate", "trailer_ay_sensor", "trailer_ax_sensor"),
    "TRLR_WS": ("omega_trailer",),
    "TRLR_SUSP1": (),
    "TRLR_SUSP2": ("brake_torque_trailer",),
}
#: Bellow k (InputState ``bellow_k``) → (its group, its DBC signal).
BELLOWS = (
    ("ASC4", "BellowPressFrontAxleLeft"), ("ASC4", "BellowPressFrontAxleRight"),
    ("ASC4", "BellowPressRearAxleLeft"), ("ASC4", "BellowPressRearAxleRight"),
    ("TRLR_SUSP1", "Axle1LeftBellowPressure"), ("TRLR_SUSP1", "Axle1RightBellowPressure"),
    ("TRLR_SUSP1", "Axle2LeftBellowPressure"), ("TRLR_SUSP1", "Axle2RightBellowPressure"),
    ("TRLR_SUSP2", "Axle3LeftBellowPressure"), ("TRLR_SUSP2", "Axle3RightBellowPressure"),
)
#: Signals judged by the stuck check: InputState name → (group, DBC signal).
STUCK_SIGNALS: dict[str, tuple[str, str]] = {
    "yaw_rate": ("VDC2", "YawRate"), "ay_sensor": ("VDC2", "LateralAcceleration"),
    "trailer_yaw_rate": ("TRLR_DYN", "TrailerYawRate"),
    "trailer_ay_sensor": ("TRLR_DYN", "TrailerLateralAcceleration"),
    "trailer_ax_sensor": ("TRLR_DYN", "TrailerLongitudinalAcceleration"),
    "articulation": ("TRLR_DYN", "ArticulationAngle"),
}
#: The eight wheel speeds in ``accept``'s order: HRW's four, then TRLR_WS's four.
WHEELS = (("HRW", "FrontAxleLeftWheelSpeed"), ("HRW", "FrontAxleRightWheelSpeed"),
          ("HRW", "RearAxleLeftWheelSpeed"), ("HRW", "RearAxleRightWheelSpeed"),
          ("TRLR_WS", "Axle1LeftWheelSpeed"), ("TRLR_WS", "Axle1RightWheelSpeed"),
          ("TRLR_WS", "Axle2LeftWheelSpeed"), ("TRLR_WS", "Axle2RightWheelSpeed"))
ARTICULATION = ("TRLR_DYN", "ArticulationAngle")
TRACTOR_YAW = ("VDC2", "YawRate")
TRAILER_YAW = ("TRLR_DYN", "TrailerYawRate")
#: The bit that masks the outputs a finding in a group's signal makes wrong. A trailer
#: bellow, also axle 3's of TRLR_SUSP2, takes TRLR_SUSP1's: only the trailer's wheel
#: loads, not the longitudinal forces TRLR_SUSP2's brake pressure feeds.
MASK_BIT = {**BIT, "TRLR_SUSP2": BIT["TRLR_SUSP1"]}

_NO_SIGNAL = Signal()
_NAN = math.nan


def _noise_sample(tr: list[float], s: Signal, gap: float, weight: float, clip: float) -> bool:
    """A new sample ``s`` into a noise tracker ``tr`` ([mean square of the 2nd difference,
    last value, the one before, its count, samples in a row, its time]); whether its mean
    square took it (the third consecutive sample on). Consecutive samples only: across a
    gap longer than ``gap`` (s) the motion itself has moved on. Each squared 2nd
    difference counts at most ``clip``, with ``weight`` per sample."""
    consecutive = s.count == tr[3] + 1 and s.time - tr[5] <= gap
    judged = consecutive and tr[4] >= 2
    if judged:
        d2 = s.value - 2.0 * tr[1] + tr[2]
        d2 *= d2
        tr[0] += weight * ((clip if d2 > clip else d2) - tr[0])
        tr[4] += 1
    else:
        tr[4] = tr[4] + 1 if consecutive else 1
    tr[1], tr[2], tr[3], tr[5] = s.value, tr[1], s.count, s.time
    return judged


class Plausibility:
    """The checks of one estimator: ``accept`` every frame, ``update`` every cycle.

    ``axles``: the configured axles front to rear (``core.AxleParams``: name, unit,
    track, mass, bellow_area); ``static_loads``: the static tyre loads (N) of the front
    axle, the drive axle and the trailer's axles together, as the config implies them.

    What ``core`` reads after ``update``: ``missing`` and ``take_rejected()`` (stale-field
    bits), ``suspect_bits`` (groups whose outputs an erratic signal blanks),
    ``articulation_ok`` and ``theta``, ``loads_ok`` and ``loads_judged``; ``erratic``
    names the signals (group, DBC name) for DM1, ``load_ratio`` and ``rejected_frames``
    are diagnostics. Cost: ≈ 55 µs a cycle on the shared 2-vCPU machine (dlc, against
    ≈ 235 µs for the rest of the cycle), most of it the 20 ms groups' checks, which
    therefore run on every other frame of theirs.
    """

    def __init__(self, axles: Sequence[Any], wheel_radius: float, trailer_wheel_radius: float,
                 steering_ratio: float, static_loads: tuple[float, float, float]) -> None:
        self.rw, self.rwt = wheel_radius, trailer_wheel_radius
        self.steering_ratio = steering_ratio
        by_name = {a.name: a for a in axles}
        self._half_track = [by_name[n].track / 2 if n in by_name else 1.0
                            for n in ("front", "front", "rear", "rear",
                                      "trailer1", "trailer1", "trailer2", "trailer2")]
        self._track_front = by_name["front"].track if "front" in by_name else math.nan
        self._tracks_trailer = tuple(by_name[n].track if n in by_name else math.nan
                                     for n in ("trailer1", "trailer2"))
        n_bellows = 2 * len(axles)
        self.required = {g: (*names, *(f"bellow_{k}" for k in range(n_bellows) if BELLOWS[k][0] == g))
                         for g, names in REQUIRED.items()}
        self._required_list = tuple((g, bit, GROUPS[g][1], self.required[g]) for g, bit in BIT.items())
        self._stuck_names = (*STUCK_SIGNALS, *(f"bellow_{k}" for k in range(n_bellows)))
        self._stuck_ids = {**STUCK_SIGNALS, **{f"bellow_{k}": BELLOWS[k] for k in range(n_bellows)}}
        self._stuck: dict[str, list[float]] = {n: [_NAN, -1.0, -math.inf, 0.0] for n in self._stuck_names}
        # Trailer bellows per side: indices into the ten, for the sibling check.
        trailer = [i for i, a in enumerate(axles) if a.unit == 1 or a.unit == "trailer"]
        self._siblings = tuple(tuple(2 * i + side for i in trailer) for side in (0, 1))
        self._sibling_lp = {k: 0.0 for side in self._siblings for k in side}
        self._sibling_sides = tuple((side, tuple(f"bellow_{k}" for k in side)) for side in self._siblings
                                    if len(side) >= 2)
        # Loads: (bellows, area, axles' own weight, static load) of front, rear, trailer group.
        groups = ([i for i, a in enumerate(axles) if a.name == "front"],
                  [i for i, a in enumerate(axles) if a.name == "rear"], trailer)
        self._load_terms = tuple(
            (tuple((f"bellow_{2 * i}", f"bellow_{2 * i + 1}", axles[i].bellow_area * 1000.0) for i in idx),
             sum(axles[i].mass for i in idx) * G, static)
            for idx, static in zip(groups, static_loads, strict=True) if idx and static > 0)
        # The dampers' jacking (docs/model.md § 4): asymmetric dampers (rebound stiffer than
        # bump) pull the body down on average, E[F_d] = ½(c_bump − c_rebound)·E|v| a side,
        # which the air springs then carry on top of the load: on the B/C road the bellows
        # weighed the trailer 2.6-5.0 % heavy. The stroke speed is the spring force's rate
        # over the spring rate, v = Ḟs/k, so each bellow's mean |Ḟs| gives it. Per group:
        # (left, right, ½(c_bump − c_rebound)/k) of each axle that has the damper keys.
        gains = [_jacking_gain(a) for a in axles]
        self._jack_terms = tuple(
            tuple((2 * i, 2 * i + 1, gains[i]) for i in idx if gains[i] != 0.0)
            for idx, static in zip(groups, static_loads, strict=True) if idx and static > 0)
        self._jacks = any(self._jack_terms)
        #: Every group's load has its jacking taken off (each has an axle with the damper
        #: keys): on a rough road the bellows then weigh as on a smooth one (payload.py).
        self.jacking_corrected = bool(self._jack_terms) and all(self._jack_terms)
        self._bellow_names = tuple(f"bellow_{k}" for k in range(2 * len(axles)))
        self._bellow_area = tuple(a.bellow_area * 1000.0 for a in axles for _ in (0, 1))
        # Per bellow: [last value (kPa), its time, mean |Ḟs| (N/s), samples in the mean].
        self._force_rate = [[_NAN, -math.inf, 0.0, 0] for _ in range(2 * len(axles))]
        self.load_ratio = [_NAN] * len(self._load_terms)
        self._load_n = [0] * len(self._load_terms)
        self.load_seconds = [0.0] * len(self._load_terms)  # of bellow data in each average
        self._static_loads = static_loads
        self.loads_judged = False
        # The frames' side.
        self._last_time: dict[str, float] = {}
        self._rejected_bits = 0
        self.rejected_frames = 0  # frames dropped for going back in time
        self.wheels = [_NAN] * 8  # km/h, the latest of each
        self._wheel_time = [-math.inf, -math.inf]  # of HRW's and TRLR_WS's latest
        self._wheel_lp = [0.0] * 8
        self._wheel_runs = [[-math.inf, 0] for _ in range(8)]
        self._wheel_noise = [0.0] * 8  # mean square of each wheel speed's 2nd difference, (km/h)²
        self._wheel_prev = [_NAN] * 8  # the sample before the latest
        self._bad_wheels: set[int] = set()
        # The cycles' side.
        self._res = [0.0, 0.0]  # yaw residuals (tractor, trailer), rad/s
        # Per gyro: [mean square of the 2nd difference, last value, the one before, its
        # count, samples in a row, its time]
        self._noise: list[list[float]] = [[0.0, _NAN, _NAN, -1, 0, -math.inf] for _ in range(2)]
        # The same per bellow, and per bellow group its bellows' indices and the group's
        # time when they were last taken in.
        self._bellow_noise: list[list[float]] = [[0.0, _NAN, _NAN, -1, 0, -math.inf]
                                                 for _ in self._bellow_names]
        self._bellow_groups = tuple((g, tuple(k for k in range(n_bellows) if BELLOWS[k][0] == g))
                                    for g in dict.fromkeys(BELLOWS[k][0] for k in range(n_bellows)))
        self._bellow_seen = dict.fromkeys((g for g, _ in self._bellow_groups), -math.inf)
        self._res_live = [False, False]
        self._yaw_run = [-math.inf, -math.inf]
        self._slip_until = -math.inf
        self._quiet_until = -math.inf
        self.theta = _NAN  # θ while the hitch-angle sensor is found wrong (the yaw rates' integral)
        self._theta_free = False  # self.theta integrates the yaw rates alone
        self._theta_check = _NAN  # the check's complementary filter
        self._until: dict[tuple[str, str], float] = {}  # finding → held until
        self._held_now: frozenset[tuple[str, str]] = frozenset()
        self._dirty = False  # _until's keys changed since _held_now
        self._bad_wheels_changed = False
        self._wheels_judged = (-math.inf, -math.inf)  # the wheel frames' times last seen
        self._bellows_judged = [-math.inf, -math.inf]  # trailer's, tractor's bellow frame last judged
        self._runs = [-math.inf] * 3  # when the wheel, sibling and load checks last ran
        self._speed_now = _NAN
        self.missing = 0  # stale-field bits of groups with a required signal missing
        self._cycles = 0
        self.erratic: frozenset[tuple[str, str]] = frozenset()
        self.suspect_bits = 0
        self.rough_road = False  # the bellows say the road is rough (the looser limits apply)
        self._rough_until = -math.inf
        self._manoeuvre_until = -math.inf  # the trailer's a_y or a_x MANOEUVRE_A off its average until
        self._a_slow = [_NAN, _NAN]  # the trailer's a_y, a_x low-passed over MANOEUVRE_TAU
        self.articulation_ok = True
        self.loads_ok = True
        self.excluded: frozenset[int] = frozenset()  # wheel indices left out of their axle's speed

    # ------------------------------------------------------------------ frames
    def accept(self, t: float, group: str, values: Mapping[str, float]) -> bool:
        """Whether the estimator may use this frame (False: it goes back in time)."""
        last = self._last_time.get(group)
        if last is not None and t < last:
            self.rejected_frames += 1
            self._rejected_bits |= 1 << BIT[group] if group in BIT else 0
            return False
        self._last_time[group] = t
        if group == "HRW":
            g = values.get
            self._wheel_frame(0, t, (g("FrontAxleLeftWheelSpeed", _NAN), g("FrontAxleRightWheelSpeed", _NAN),
                                     g("RearAxleLeftWheelSpeed", _NAN), g("RearAxleRightWheelSpeed", _NAN)))
        elif group == "TRLR_WS":
            g = values.get
            self._wheel_frame(1, t, (g("Axle1LeftWheelSpeed", _NAN), g("Axle1RightWheelSpeed", _NAN),
                                     g("Axle2LeftWheelSpeed", _NAN), g("Axle2RightWheelSpeed", _NAN)))
        return True

    def _wheel_frame(self, k: int, t: float, speeds: tuple[float, float, float, float]) -> None:
        """Four wheel speeds of one frame (k 0: HRW, 1: TRLR_WS), and their stuck runs: a
        wheel speed at 1/256 km/h resolution does not repeat while the truck moves."""
        w, runs, noise, prev = self.wheels, self._wheel_runs, self._wheel_noise, self._wheel_prev
        if t - self._wheel_time[k] > FRESH_S:
            # After a gap the last samples are no neighbours of this one: a difference
            # across 0.2 s of braking is km/h, not noise (the cycles no longer blank the
            # wheels of a group in a gap: they run the checks on frames only).
            w[4 * k:4 * k + 4] = _NAN4
            prev[4 * k:4 * k + 4] = _NAN4
        for j, x in enumerate(speeds):
            i = 4 * k + j
            run = runs[i]  # [since (s), samples]
            if x == w[i] and x > MOVING / KMH:
                run[1] += 1
            else:
                run[0], run[1] = t, 0
            # Noise: as the gyros' (second difference); a 20 ms wheel speed's own motion
            # there is ≤ 0.01 km/h even braking at 5 m/s².
            d2 = x - 2.0 * w[i] + prev[i]
            if math.isfinite(d2):
                noise[i] += WHEEL_NOISE_A * (min(d2 * d2, _WHEEL_NOISE_CLIP) - noise[i])
            prev[i] = w[i]
            w[i] = x
        self._wheel_time[k] = t

    def take_rejected(self) -> int:
        """Stale-field bits of the groups with frames dropped since the last call."""
        bits, self._rejected_bits = self._rejected_bits, 0
        return bits

    # ------------------------------------------------------------------ cycles
    def missing_bits(self, t: float, signals: Mapping[str, Signal], group_period: Mapping[str, float]) -> int:
        """Stale-field bits of the groups a required signal of which has had no valid
        value for three of the group's cycles (n/a or in error while the group arrives)."""
        bits = 0
        get = signals.get
        for g, bit, nominal, names in self._required_list:
            limit = STALE_PERIODS * group_period.get(g, nominal)
            for n in names:
                if t - get(n, _NO_SIGNAL).time > limit:
                    bits |= 1 << bit
                    break
        return bits

    def update(self, t: float, dt: float, inputs: InputState, roughness: Sequence[float] = ()) -> None:
        """Run the checks on this cycle's inputs (before the estimator reads them: a wheel
        found erratic is taken out of its axle's speed here). The checks of the 20 ms
        groups (wheels, bellows) run when one of their frames has come. ``roughness``: the
        bellow filter's innovation RMS per axle (Pa), which tells a rough road."""
        self._road(t, roughness)
        signals = inputs.signals
        self.missing = self.missing_bits(t, signals, inputs.group_period)
        self._cycles += 1
        found: list[tuple[str, str]] = []
        if self._rejected_bits:
            self._restart(t)
        if t < self._quiet_until:
            # Right after frames went back in time, each group resumes with its first frame
            # newer than its last: for a few cycles some groups' latest samples are from
            # before the jump and some from after, and comparing them finds nonsense.
            for f in self._held(t):
                self._until[f] = max(self._until[f], t + HOLD_S)
            return
        get = signals.get
        s = get("yaw_rate")
        r1 = s.value if s is not None and t - s.time <= FRESH_S else _NAN
        s = get("trailer_yaw_rate")
        r2 = s.value if s is not None and t - s.time <= FRESH_S else _NAN
        s = get("ax_sensor")
        ax = s.value if s is not None and t - s.time <= FRESH_S else _NAN
        if ax > SLIP_AX or ax < -SLIP_AX:
            self._slip_until = t + SLIP_HOLD
        slow = self._a_slow
        a = dt / (MANOEUVRE_TAU + dt)
        for k, name in enumerate(("trailer_ay_sensor", "trailer_ax_sensor")):
            s = get(name)
            if s is not None and t - s.time <= FRESH_S:
                x = s.value
                slow[k] = x if slow[k] != slow[k] else slow[k] + a * (x - slow[k])
                if abs(x - slow[k]) > MANOEUVRE_A:
                    self._manoeuvre_until = t + MANOEUVRE_HOLD_S
        wheel_times = (self._wheel_time[0], self._wheel_time[1])
        judged = self._wheels_judged
        new_hrw, new_trl = wheel_times[0] != judged[0], wheel_times[1] != judged[1]
        new_wheels = new_hrw or new_trl
        if new_wheels:
            # Only fresh samples are compared: a group in a gap keeps its last values,
            # and its staleness is the stale gate's business, not an erratic sensor.
            for k, wt in enumerate(wheel_times):
                if t - wt > FRESH_S:
                    self.wheels[4 * k:4 * k + 4] = _NAN4
            self._speed_now = self._speed()
            self._wheels_judged = wheel_times
        speed = self._speed_now
        before = self._held(t)
        # A finding is cleared only by its check passing: while a check cannot judge
        # (standing, crawling, braking hard) its last verdict stands.
        if not speed > CHECK_SPEED:
            found.extend(before)
        if self._cycles & 1:  # a run of one value is as long seen every other cycle
            self._check_stuck(t, signals, speed > MOVING, found)
        self._check_noise(signals, found)
        self._check_bellow_noise(signals, inputs.group_time, found)
        # The 20 ms groups' checks run on their own frames, at most every ``CHECK_EVERY``
        # (``LOAD_EVERY`` for the loads' slow average): the low-passes they feed are
        # 0.2-3 s long, and the checks are half of what plausibility costs a cycle.
        runs = self._runs
        checked = new_wheels and t - runs[0] >= CHECK_EVERY
        if checked:
            self._check_wheels(min(t - runs[0], CHECK_DT_MAX), speed, r1, r2, found)
            runs[0] = t
        if new_wheels:
            self._exclude_wheels(signals, found)
        if speed > CHECK_SPEED and t >= self._slip_until:
            # The gyros are judged against wheels just checked: a wheel that went wrong in
            # a frame no wheel check has seen yet would be blamed on the gyro (a trailer
            # wheel's +3 km/h is 0.4 rad/s of yaw rate across the track).
            if checked:
                self._check_yaw(0, t, signals, r1, found)
                self._check_yaw(1, t, signals, r2, found)
        else:
            self._res_live = [False, False]
            found.extend(f for f in (TRACTOR_YAW, TRAILER_YAW) if f in before)
        gyros_ok = TRACTOR_YAW not in before and TRAILER_YAW not in before and \
            TRACTOR_YAW not in found and TRAILER_YAW not in found
        if not self._check_articulation(t, dt, get("articulation", _NO_SIGNAL), r1, r2, gyros_ok,
                                        found) and ARTICULATION in before:
            found.append(ARTICULATION)
        b_trailer, b_tractor = get("bellow_4", _NO_SIGNAL).time, get("bellow_0", _NO_SIGNAL).time
        bjudged = self._bellows_judged
        if b_trailer != bjudged[0] and t - runs[1] >= CHECK_EVERY:
            self._check_siblings(t, min(t - runs[1], 0.1), signals, found)
            runs[1], bjudged[0] = t, b_trailer
        if b_tractor != bjudged[1] and t - runs[2] >= LOAD_EVERY:
            # The first: one bellow period (ASC4's), not the time since -inf.
            dtb = min(t - runs[2], LOAD_DT_MAX) if runs[2] > -math.inf else GROUPS["ASC4"][1]
            doubtful = frozenset(_BELLOW_NAMES[f] for f in (*found, *before) if f in _BELLOW_NAMES) \
                if found or before else _NO_NAMES
            self._check_loads(t, dtb, signals, ax, doubtful)
            self.loads_ok = self._loads_consistent()
            runs[2], bjudged[1] = t, b_tractor
        until = self._until
        for f in found:
            if f not in until:
                self._dirty = True
            until[f] = t + HOLD_S
        held = self._held(t)
        if held is not self.erratic:
            self.erratic = held
            self.articulation_ok = ARTICULATION not in held
            self._bad_wheels_changed = True
        if self._bad_wheels_changed:
            bits = 0
            for g, sg in held:
                if (g, sg) == ARTICULATION or ((g, sg) in _WHEEL_SET and self._wheel_covered(g, sg)):
                    continue  # degraded gracefully, not blanked
                bits |= 1 << MASK_BIT[g]
            self.suspect_bits = bits
            self._bad_wheels_changed = False

    def _road(self, t: float, roughness: Sequence[float]) -> None:
        """``rough_road``: the median axle's roughness above ``ROUGH_ROAD_PA``, or was
        within ``ROUGH_HOLD_S``."""
        if roughness:
            v = sorted(roughness)
            n = len(v)
            median = v[n // 2] if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2
            if median > ROUGH_ROAD_PA:  # False for NaN: no road is judged rough on it
                self._rough_until = t + ROUGH_HOLD_S
        self.rough_road = t < self._rough_until

    def _restart(self, t: float) -> None:
        """After frames went back in time the signals' histories are not one motion: the
        filters start again (the findings stand until their checks pass)."""
        self._quiet_until = t + RESTART_QUIET
        self._res_live = [False, False]
        for tr in self._noise:
            tr[4] = 0
        for tr in self._bellow_noise:
            tr[4] = 0
        self._wheel_prev = [_NAN] * 8
        self._wheel_lp = [0.0] * 8
        self._theta_check = _NAN

    def _held(self, t: float) -> frozenset[tuple[str, str]]:
        """The findings held now (the same object while they do not change)."""
        until = self._until
        if until:
            expired = [k for k, u in until.items() if u <= t]
            for k in expired:
                del until[k]
            if expired:
                self._dirty = True
        if self._dirty:
            self._held_now = frozenset(until)
            self._dirty = False
        return self._held_now

    def _speed(self) -> float:
        """Median of the wheel speeds not left out, m/s (NaN without any)."""
        v = sorted(x for i, x in enumerate(self.wheels) if math.isfinite(x) and i not in self.excluded)
        if not v:
            return _NAN
        n = len(v)
        return (v[n // 2] if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2) * KMH

    def _check_stuck(self, t: float, signals: Mapping[str, Signal], moving: bool,
                     found: list[tuple[str, str]]) -> None:
        get = signals.get
        for name in self._stuck_names:
            s = get(name)
            if s is None:
                continue
            st = self._stuck[name]  # [value, count, since (s), count at since]
            if s.count == st[1]:
                continue
            if s.value != st[0] or not moving:
                # A new value, or at rest (where a sensor may settle): a new run.
                st[0], st[2], st[3] = s.value, s.time, s.count
            st[1] = s.count
            if s.time - st[2] >= STUCK_S and s.count - st[3] >= STUCK_SAMPLES:
                found.append(self._stuck_ids[name])

    def _check_noise(self, signals: Mapping[str, Signal], found: list[tuple[str, str]]) -> None:
        """The gyros' noise: the RMS of a signal's second difference is √6 σ of its white
        noise (the motion's own second difference at 10 ms is ~1e-4 rad/s, far below)."""
        for name, ident, tr in (("yaw_rate", TRACTOR_YAW, self._noise[0]),
                                ("trailer_yaw_rate", TRAILER_YAW, self._noise[1])):
            s = signals.get(name)
            if s is None or s.count == tr[3]:
                continue
            if _noise_sample(tr, s, NOISE_GAP, NOISE_A, _NOISE_CLIP) and tr[0] > NOISE_LIMIT * NOISE_LIMIT:
                found.append(ident)

    def _check_bellow_noise(self, signals: Mapping[str, Signal], group_time: Mapping[str, float],
                            found: list[tuple[str, str]]) -> None:
        """Each bellow pressure's noise, as the gyros' (``_check_noise``), on the samples
        of the groups that came since the last cycle. The bellows' checks against each
        other (siblings, loads) low-pass the noise away, and the wheel loads do not:
        a trailer bellow at 10× its noise put its axle's loads 2.7 % of static off RMS
        with the estimate valid (docs/reliability.md, item 4)."""
        seen = self._bellow_seen
        limit = BELLOW_NOISE_LIMIT_ROUGH if self.rough_road else BELLOW_NOISE_LIMIT
        clip = BELLOW_NOISE_CLIP * limit * limit
        get, names, noise = signals.get, self._bellow_names, self._bellow_noise
        loud: list[int] = []
        for g, indices in self._bellow_groups:
            tg = group_time.get(g, -math.inf)
            if tg == seen[g]:
                continue
            seen[g] = tg
            for k in indices:
                s = get(names[k])
                tr = noise[k]
                if s is None or s.count == tr[3]:
                    continue
                if _noise_sample(tr, s, BELLOW_NOISE_GAP, BELLOW_NOISE_A, clip) and tr[0] > limit * limit:
                    loud.append(k)
        if loud:
            # A road that turns rough raises every bellow's figure before the road is
            # judged rough; a failing sensor raises its own.
            ms = sorted(tr[0] for tr in noise)
            n = len(ms)
            median = ms[n // 2] if n % 2 else 0.5 * (ms[n // 2 - 1] + ms[n // 2])
            above = BELLOW_NOISE_RATIO * BELLOW_NOISE_RATIO * median
            found.extend(BELLOWS[k] for k in loud if noise[k][0] > above)

    def _check_wheels(self, dt: float, speed: float, r1: float, r2: float,
                      found: list[tuple[str, str]]) -> None:
        """Each wheel stuck, or yaw-corrected to its axle's centre against the median of all."""
        w = self.wheels
        if not speed > MOVING:
            return
        rough = WHEEL_NOISE_LIMIT_ROUGH if self.rough_road else WHEEL_NOISE_LIMIT
        for i, (since, n) in enumerate(self._wheel_runs):
            if n >= STUCK_SAMPLES and self._wheel_time[i // 4] - since >= STUCK_S:
                found.append(WHEELS[i])
            limit = WHEEL_NOISE_LIMIT if i < 2 else rough  # the front axle's: see WHEEL_NOISE_LIMIT_ROUGH
            if self._wheel_noise[i] > limit * limit:
                found.append(WHEELS[i])
        corr = []
        for i in range(8):
            r = r1 if i < 4 else r2
            # Left wheels (even) run slower in a left turn by r·track/2, right ones faster.
            c = (r if math.isfinite(r) else 0.0) * self._half_track[i] / KMH
            corr.append(w[i] + c if i % 2 == 0 else w[i] - c)
        ok = sorted(x for x in corr if math.isfinite(x))
        if len(ok) < 3:
            return
        m = len(ok)
        med = ok[m // 2] if m % 2 else (ok[m // 2 - 1] + ok[m // 2]) / 2
        a = dt / (WHEEL_TAU + dt)
        limit = WHEEL_LIMIT + WHEEL_SHARE * med
        lp = self._wheel_lp
        for i, x in enumerate(corr):
            if not math.isfinite(x):
                continue
            lp[i] += a * ((x - med) - lp[i])
            if abs(lp[i]) > limit:
                found.append(WHEELS[i])

    def _wheel_covered(self, group: str, signal: str) -> bool:
        """A wheel found erratic whose axle partner is fine: left out, nothing blanked."""
        return (_WHEEL_INDEX[(group, signal)] ^ 1) not in self._bad_wheels

    def _exclude_wheels(self, signals: Mapping[str, Signal], found: list[tuple[str, str]]) -> None:
        """Axle speeds without the erratic wheels (the handlers averaged all of them)."""
        bad = {_WHEEL_INDEX[f] for f in found if f in _WHEEL_INDEX}
        if self._until:
            bad.update(_WHEEL_INDEX[f] for f in self._until if f in _WHEEL_INDEX)
        if bad != self._bad_wheels:
            self._bad_wheels = bad
            self.excluded = frozenset(i for i in bad if (i ^ 1) not in bad)
            self._bad_wheels_changed = True
        if not self.excluded:
            return
        w = self.wheels
        for axle, name, radius, group in ((0, "omega_front", self.rw, 0), (2, "omega_rear", self.rw, 0)):
            s = signals.get(name)
            if s is None or s.time != self._wheel_time[group]:
                continue
            if axle in self.excluded and math.isfinite(w[axle + 1]):
                s.value = w[axle + 1] * KMH / radius
            elif axle + 1 in self.excluded and math.isfinite(w[axle]):
                s.value = w[axle] * KMH / radius
            if axle == 0:
                front = signals.get("speed_front")
                if front is not None and front.time == s.time:
                    front.value = s.value * radius
        s = signals.get("omega_trailer")
        if s is not None and s.time == self._wheel_time[1] and self.excluded & {4, 5, 6, 7}:
            v = [w[i] for i in range(4, 8) if i not in self.excluded and math.isfinite(w[i])]
            if v:
                s.value = sum(v) / len(v) * KMH / self.rwt

    def _check_yaw(self, k: int, t: float, signals: Mapping[str, Signal], r: float,
                   found: list[tuple[str, str]]) -> None:
        """Unit k's gyro (0 tractor, 1 trailer) against its wheels' yaw rate."""
        w, bad = self.wheels, self._bad_wheels
        dt = min(t - self._yaw_run[k], CHECK_DT_MAX)  # ≈ 40 ms (CHECK_EVERY on 20 ms frames)
        self._yaw_run[k] = t
        a = dt / (YAW_TAU + dt)
        if k == 0:
            refs = []
            if not bad & {0, 1}:
                s = signals.get("steer_wheel_angle")
                steer = s.value if s is not None and t - s.time <= FRESH_S else _NAN
                cos_d = math.cos(steer / self.steering_ratio) if math.isfinite(steer) else 1.0
                refs.append((w[1] - w[0]) * KMH / (self._track_front * cos_d))
            self._judge(0, r, refs, a, TRACTOR_YAW, found)
        else:
            refs = [(w[j + 1] - w[j]) * KMH / track for j, track in ((4, self._tracks_trailer[0]),
                                                                     (6, self._tracks_trailer[1]))
                    if not bad & {j, j + 1}]
            if len(refs) == 2 and abs(refs[0] - refs[1]) > AXLES_DISAGREE * (YAW_LIMIT + YAW_SHARE * abs(r)):
                # One rigid unit has one yaw rate: two of its axles that disagree say a
                # wheel is wrong, whatever the gyro reads. Its check is left to the wheel
                # check (slower: a median over 0.2 s) and the gyro is not judged meanwhile;
                # a finding it had stands.
                if TRAILER_YAW in self._until:
                    found.append(TRAILER_YAW)
                return
            self._judge(1, r, refs, a, TRAILER_YAW, found)

    def _judge(self, k: int, r: float, refs: list[float], a: float, name: tuple[str, str],
               found: list[tuple[str, str]]) -> None:
        refs = [x for x in refs if math.isfinite(x)]
        if not refs or not math.isfinite(r):
            self._res_live[k] = False
            return
        ref = sum(refs) / len(refs)
        if not self._res_live[k]:
            self._res[k] = r - ref  # a fresh start: no memory of before the pause
            self._res_live[k] = True
        else:
            self._res[k] += a * ((r - ref) - self._res[k])
        limit = YAW_LIMIT + YAW_SHARE * abs(ref)
        # Hysteresis: a residual at the limit must not make the state flicker.
        if abs(self._res[k]) > (limit / 2 if name in self._until else limit):
            found.append(name)

    def _check_articulation(self, t: float, dt: float, art: Signal, r1: float, r2: float, gyros_ok: bool,
                            found: list[tuple[str, str]]) -> bool:
        """θ's check and filters; whether the sensor could be judged this cycle."""
        fresh = t - art.time <= 0.05 and math.isfinite(art.value)
        rates = math.isfinite(r1) and math.isfinite(r2)
        rate = r2 - r1 if rates else 0.0
        chk = self._theta_check
        judged = fresh and rates and gyros_ok and math.isfinite(chk)
        if judged:
            chk += rate * dt
            e = art.value - chk
            self._theta_check = chk + e * dt / THETA_TAU
            if abs(e) > THETA_LIMIT:
                found.append(ARTICULATION)
        else:
            # Nothing to compare with (no sensor, a gap, the yaw rates in doubt): start
            # again from the sensor when it comes back.
            self._theta_check = art.value if fresh else _NAN
        if ARTICULATION in found or ARTICULATION in self._until:
            if not self._theta_free:
                # From the check's filter, which the wrong sensor has hardly pulled yet.
                self.theta = chk if math.isfinite(chk) else self.theta
                self._theta_free = True
            elif rates:
                self.theta += rate * dt
        else:
            self._theta_free = False
            if fresh:
                self.theta = art.value
            elif rates and math.isfinite(self.theta):
                self.theta += rate * dt
        return judged

    def _check_siblings(self, t: float, dt: float, signals: Mapping[str, Signal],
                        found: list[tuple[str, str]]) -> None:
        a = dt / (SIBLING_TAU + dt)
        limit = SIBLING_LIMIT_ROUGH if self.rough_road and t < self._manoeuvre_until else SIBLING_LIMIT
        get, lp = signals.get, self._sibling_lp
        for side, names in self._sibling_sides:
            p = []
            for name in names:
                s = get(name)
                if s is None or t - s.time > FRESH_S:
                    break
                p.append(s.value)
            else:
                total, n1 = sum(p), len(p) - 1
                worst, worst_k = 0.0, side[0]
                for k, x in zip(side, p, strict=True):
                    v = lp[k] + a * (x - (total - x) / n1 - lp[k])
                    lp[k] = v
                    if abs(v) > worst:
                        worst, worst_k = abs(v), k
                if worst > limit:
                    # With two axles a side the odd one cannot be told: both are named.
                    found.extend(BELLOWS[k] for k in (side if n1 == 1 else (worst_k,)))

    def _check_loads(self, t: float, dt: float, signals: Mapping[str, Signal], ax: float,
                     doubtful: frozenset[str]) -> None:
        """The axle loads against the configured ones; ``doubtful``: bellows (InputState
        names) found erratic, whose axles are not judged until they are trusted again."""
        if math.isfinite(ax) and abs(ax) > LOAD_AX:
            return  # braking or accelerating moves load between the axles
        if self._jacks:
            self._track_force_rates(signals)
        rates = self._force_rate
        # Only a truck driving over a rough road jacks: standing, the bellows' rate is their
        # noise, and a road that looks rough because the bellows jumped (loading) is none.
        jacking = self.rough_road and self._speed_now >= MOVING
        ratio, counts = self.load_ratio, self._load_n
        for i, (terms, own, static) in enumerate(self._load_terms):
            f = own
            for left, right, area in terms:
                if left in doubtful or right in doubtful:
                    f = _NAN
                    break
                f += (_fresh(signals, left, t) + _fresh(signals, right, t)) * area
            if jacking:
                for kl, kr, gain in self._jack_terms[i]:
                    f += gain * (rates[kl][2] + rates[kr][2])
            if not math.isfinite(f):
                # Not judged (its bellows in doubt or missing): start again when back.
                if left in doubtful or right in doubtful:
                    ratio[i], counts[i], self.load_seconds[i] = _NAN, 0, 0.0
                continue
            counts[i] += 1
            self.load_seconds[i] += dt
            # A plain mean at first (the first samples of a rough road are not the load),
            # then an exponential one with LOAD_TAU.
            a = max(1.0 / counts[i], dt / (LOAD_TAU + dt))
            x = f / static
            ratio[i] = x if not math.isfinite(ratio[i]) else ratio[i] + a * (x - ratio[i])
            if self.load_seconds[i] >= LOAD_WARMUP:
                self.loads_judged = True

    def _track_force_rates(self, signals: Mapping[str, Signal]) -> None:
        """Each bellow's mean |Ḟs| (N/s) over the samples the load averages use: the
        difference of consecutive samples (at most 0.1 s apart) over their spacing,
        averaged as the loads are (a plain mean at first, then over ``LOAD_TAU``)."""
        for name, rec, area in zip(self._bellow_names, self._force_rate, self._bellow_area, strict=True):
            s = signals.get(name)
            if s is None or s.time <= rec[1]:
                continue
            gap = s.time - rec[1]
            if gap <= 0.1 and math.isfinite(s.value) and math.isfinite(rec[0]):
                rate = abs(s.value - rec[0]) * area / gap
                rec[3] += 1
                rec[2] += max(1.0 / rec[3], gap / (LOAD_TAU + gap)) * (rate - rec[2])
            rec[0], rec[1] = s.value, s.time

    @property
    def speed(self) -> float:
        """The wheels' median speed at the last ``update``, m/s (NaN without wheels)."""
        return self._speed_now

    @property
    def all_loads_judged(self) -> bool:
        """Every group's load average holds ``LOAD_WARMUP`` of data (``loads_judged``:
        one does)."""
        return bool(self.load_seconds) and min(self.load_seconds) >= LOAD_WARMUP

    def measured_loads(self) -> tuple[float, float, float] | None:
        """The static loads (N) of the front axle, the drive axle and the trailer's axles
        as the bellows carry them (the load averages), or None without all three."""
        if len(self.load_ratio) != 3:
            return None
        front, rear, group = (r * s for r, s in zip(self.load_ratio, self._static_loads, strict=True))
        return front, rear, group

    def carry_loads(self, other: Plausibility) -> None:
        """Take ``other``'s load averages, against this one's static loads: the bellows
        weighed the same train, and a fresh start would judge a rough road's first 0.3 s
        (12 % off once, a fault for 0.1 s right after the trailer was adopted)."""
        if len(other.load_ratio) != len(self.load_ratio):
            return
        self.load_ratio = [r * s_old / s_new for r, s_old, s_new
                           in zip(other.load_ratio, other._static_loads, self._static_loads, strict=True)]
        self._load_n, self.load_seconds = list(other._load_n), list(other.load_seconds)
        if len(other._force_rate) == len(self._force_rate):
            self._force_rate = [list(r) for r in other._force_rate]
        self.loads_judged = other.loads_judged
        self.loads_ok = self._loads_consistent()

    def restart_loads(self) -> None:
        """Forget the load averages: the next ones weigh the train afresh (after a
        standstill, where it may have been loaded)."""
        n = len(self._load_terms)
        self.load_ratio, self._load_n, self.load_seconds = [_NAN] * n, [0] * n, [0.0] * n
        for rec in self._force_rate:
            rec[2], rec[3] = 0.0, 0
        self.loads_ok = True

    def _loads_consistent(self) -> bool:
        # Hysteresis: a load near the tolerance on a rough road must not flicker the state.
        tol = LOAD_TOLERANCE * (LOAD_HYSTERESIS if not self.loads_ok else 1.0)
        # Judged by the data each average holds: counts × this frame's dt flickered with
        # the bellow frames' spacing, and once let a 17 % wrong trailer pass as consistent.
        return all(abs(x - 1.0) <= tol for x, held in zip(self.load_ratio, self.load_seconds, strict=True)
                   if held >= LOAD_WARMUP)


_WHEEL_SET = frozenset(WHEELS)
_WHEEL_INDEX = {w: i for i, w in enumerate(WHEELS)}
_BELLOW_NAMES = {ident: f"bellow_{k}" for k, ident in enumerate(BELLOWS)}
_NAN4 = [_NAN] * 4
_NO_NAMES: frozenset[str] = frozenset()


def _jacking_gain(axle: Any) -> float:
    """½(c_bump − c_rebound)/k (s) of an axle whose config gives its spring rate and
    dampers (the optional [[axle]] keys): its mean damper force a side per N/s of mean
    |Ḟs|; 0 without them."""
    rate = getattr(axle, "spring_rate", None)
    bump = getattr(axle, "damper_bump", None)
    rebound = getattr(axle, "damper_rebound", None)
    if not rate or bump is None or rebound is None:
        return 0.0
    return 0.5 * (float(bump) - float(rebound)) / float(rate)


def _fresh(signals: Mapping[str, Signal], name: str, t: float) -> float:
    """The signal's value if it arrived within ``FRESH_S``, else NaN."""
    s = signals.get(name)
    return s.value if s is not None and t - s.time <= FRESH_S else _NAN
