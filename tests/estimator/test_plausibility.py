"""The plausibility checks (estimator/plausibility.py), each on synthetic inputs: a
straight or turning truck at 60 km/h whose sensors agree, then one of them wrong.

The fault campaign (tests/test_faults.py, bench/fault_campaign.py) runs the same checks
on the simulator's recordings; here each is driven alone, so that a check that stops
working is named by its own test.
"""

from __future__ import annotations

import math
import random
import tomllib
from pathlib import Path

import pytest

from tyrewatch.estimator.core import Estimator, EstimatorParams
from tyrewatch.estimator.inputs import KMH, InputState, Signal
from tyrewatch.estimator.plausibility import (
    BELLOW_NOISE_LIMIT,
    BELLOW_NOISE_LIMIT_ROUGH,
    LOAD_TOLERANCE,
    ROUGH_HOLD_S,
    SIBLING_LIMIT,
    SIBLING_LIMIT_ROUGH,
    WHEEL_NOISE_LIMIT,
    WHEEL_NOISE_LIMIT_ROUGH,
    Plausibility,
)
from tyrewatch.estimator.validity import BIT

ROOT = Path(__file__).resolve().parents[2]
DT = 0.01
SPEED = 60.0  # km/h
HRW_NAMES = ("FrontAxleLeftWheelSpeed", "FrontAxleRightWheelSpeed", "RearAxleLeftWheelSpeed",
             "RearAxleRightWheelSpeed")
TRLR_WS_NAMES = ("Axle1LeftWheelSpeed", "Axle1RightWheelSpeed", "Axle2LeftWheelSpeed", "Axle2RightWheelSpeed")
VDC2_BIT = 1 << BIT["VDC2"]


class Truck:
    """Feeds a Plausibility like the estimator does: frames through ``accept`` (into an
    InputState-like dict of Signals), one ``update`` per 10 ms cycle."""

    def __init__(self, r: float = 0.0, noise: bool = True) -> None:
        cfg = tomllib.loads((ROOT / "config" / "dlc.toml").read_text())
        est = Estimator(EstimatorParams.from_config(cfg))
        self.p = est.p
        self.loads = est._loads
        self.checks = Plausibility(est.p.axles, est.p.rigid.rw, est.p.rigid.rwt, est.p.rigid.steering_ratio,
                                   est._loads)
        self.inputs = InputState()
        self.signals: dict[str, Signal] = self.inputs.signals
        self.t = 100.0
        self.k = 0
        self.r = r  # yaw rate of both units, rad/s
        self.r2: float | None = None  # the trailer's, when it differs
        self.noise = noise
        self.faults: dict[str, float | None] = {}  # signal → value it is forced to (None: as now)
        self.speed = SPEED  # km/h
        self.wheels_lost = False  # the 20 ms groups' frames do not arrive
        self.roughness: list[float] = [1.5e3] * 5  # the bellow filter's per axle, Pa: a smooth road
        self.ay_trailer = 0.0  # m/s², the trailer's lateral accelerometer (beside the yaw rate's)
        self.asc4_every = 2  # cycles between ASC4 frames: 20 ms as in the bundled drives
        tracks = {a.name: a.track for a in self.p.axles}
        self.tracks = tracks
        # Static bellow pressures that carry the configured loads exactly (kPa).
        self.bellow = []
        loads = (self.loads[0], self.loads[1], *([self.loads[2] / 3] * 3))
        for a, load in zip(self.p.axles, loads, strict=True):
            p = (load - a.mass * 9.81) / 2 / a.bellow_area / 1000.0
            self.bellow += [p, p]

    def _put(self, name: str, value: float) -> None:
        s = self.signals.setdefault(name, Signal())
        s.value, s.time, s.count = value, self.t, s.count + 1

    def _dither(self, k: int) -> float:
        # A deterministic few-LSB wobble: the sensors' noise, so that no value repeats.
        return ((self.k * 7 + k * 13) % 5 - 2) * 1e-3 if self.noise else 0.0

    def _wheels(self, track_names: tuple[str, str], r: float) -> list[float]:
        v = self.speed * KMH
        out = []
        for name in track_names:
            half = self.tracks[name] / 2
            out += [(v - r * half) / KMH, (v + r * half) / KMH]
        return out

    def cycle(self, n: int = 1) -> None:
        for _ in range(n):
            self.t += DT
            self.k += 1
            f = self.faults
            rt = self.r if self.r2 is None else self.r2
            r1 = f.get("yaw_rate", self.r + self._dither(1))
            r2 = f.get("trailer_yaw_rate", rt + self._dither(2))
            for name, v in (("yaw_rate", r1), ("trailer_yaw_rate", r2),
                            ("steer_wheel_angle", self._dither(3)),
                            ("ay_sensor", self.r * self.speed * KMH + self._dither(4)), ("ax_sensor", 0.0),
                            ("trailer_ay_sensor", self.ay_trailer + self._dither(5)),
                            ("trailer_ax_sensor", self._dither(6)),
                            ("articulation", f.get("articulation", self._theta() + self._dither(7)))):
                if v is not None:
                    self._put(name, v)
            if self.k % 2 == 0 and not self.wheels_lost:  # the 20 ms groups
                hrw = self._wheels(("front", "rear"), self.r)
                trl = self._wheels(("trailer1", "trailer2"), rt)
                for i, name in enumerate(("FL", "FR", "RL", "RR")):
                    hrw[i] = f.get(name, hrw[i] + self._dither(10 + i))
                for i, name in enumerate(("T1L", "T1R", "T2L", "T2R")):
                    trl[i] = f.get(name, trl[i] + self._dither(20 + i))
                self.checks.accept(self.t, "HRW", dict(zip(HRW_NAMES, hrw, strict=True)))
                self.checks.accept(self.t, "TRLR_WS", dict(zip(TRLR_WS_NAMES, trl, strict=True)))
                rw = self.p.rigid.rw
                self._put("omega_front", (hrw[0] + hrw[1]) / 2 * KMH / rw)
                self._put("omega_rear", (hrw[2] + hrw[3]) / 2 * KMH / rw)
                self._put("speed_front", (hrw[0] + hrw[1]) / 2 * KMH)
                self._put("omega_trailer", sum(trl) / 4 * KMH / self.p.rigid.rwt)
                for i, p in enumerate(self.bellow):
                    if i < 4 and self.k % self.asc4_every:
                        continue
                    self._put(f"bellow_{i}", f.get(f"bellow_{i}", p + 10 * self._dither(30 + i)))
                for g in ("TRLR_SUSP1", "TRLR_SUSP2", *(("ASC4",) if self.k % self.asc4_every == 0 else ())):
                    self.inputs.group_time[g] = self.t  # as InputMap keeps it
            self.checks.update(self.t, DT, self.inputs, self.roughness)

    def _theta(self) -> float:
        return 0.0  # both units yaw alike: the articulation angle holds

    @property
    def erratic(self) -> frozenset[tuple[str, str]]:
        return self.checks.erratic


def test_a_consistent_truck_passes_every_check():
    for r in (0.0, 0.15):
        truck = Truck(r=r)
        truck.cycle(500)
        assert truck.erratic == frozenset(), r
        assert truck.checks.suspect_bits == 0 and truck.checks.articulation_ok and truck.checks.loads_ok
        assert truck.checks.loads_judged
        assert all(abs(x - 1.0) < 0.01 for x in truck.checks.load_ratio)


def test_frames_going_back_in_time_are_refused_and_reported_once():
    c = Truck().checks
    assert c.accept(10.0, "VDC2", {}) and c.accept(10.0, "VDC2", {})  # equal times: fine
    assert not c.accept(9.99, "VDC2", {})
    assert c.accept(9.99, "HRW", {})  # each group on its own
    assert c.rejected_frames == 1
    assert c.take_rejected() == 1 << BIT["VDC2"] and c.take_rejected() == 0


def test_a_required_signal_sent_as_not_available_makes_its_group_stale():
    truck = Truck()
    truck.cycle(50)
    st = truck.signals
    # (This truck sends no engine, gear or brake groups: only VDC2's and TRLR_DYN's bits count.)
    mine = VDC2_BIT | 1 << BIT["TRLR_DYN"]
    assert truck.checks.missing_bits(truck.t, st, {}) & mine == 0
    truck.faults["yaw_rate"] = None  # n/a: the last value stays, its time does not move
    truck.faults["articulation"] = None  # optional: never makes TRLR_DYN stale
    truck.cycle(2)
    assert truck.checks.missing_bits(truck.t, st, {}) & mine == 0  # within three 10 ms cycles
    truck.cycle(2)
    assert truck.checks.missing_bits(truck.t, st, {}) & mine == VDC2_BIT


def test_a_stuck_gyro_is_found_after_half_a_second_while_moving():
    truck = Truck()
    truck.cycle(100)
    truck.faults["trailer_yaw_rate"] = 0.0012345
    truck.cycle(45)
    assert ("TRLR_DYN", "TrailerYawRate") not in truck.erratic
    truck.cycle(10)
    assert ("TRLR_DYN", "TrailerYawRate") in truck.erratic
    assert truck.checks.suspect_bits & 1 << BIT["TRLR_DYN"]


@pytest.mark.parametrize(("signal", "name"), [("yaw_rate", ("VDC2", "YawRate")),
                                              ("trailer_yaw_rate", ("TRLR_DYN", "TrailerYawRate"))])
def test_a_yaw_rate_the_wheels_contradict_is_found_within_0_3_s(signal, name):
    truck = Truck(r=0.15)
    truck.cycle(100)
    truck.faults.pop(signal, None)
    # Biased by 0.08 rad/s: the wheels say 0.15, the gyro 0.23 (still noisy: not stuck).
    truck.cycle(1)
    base = truck.signals[signal].value
    for _ in range(30):
        truck.faults[signal] = base + 0.08 + truck._dither(9)
        truck.cycle(1)
    assert name in truck.erratic
    # It clears by itself once the gyro agrees again (hold 1 s).
    truck.faults.pop(signal)
    truck.cycle(150)
    assert name not in truck.erratic


def test_a_wrong_wheel_is_left_out_of_its_axle_speed_not_blanked():
    truck = Truck()
    truck.cycle(100)
    fl = truck.signals["omega_front"].value
    truck.faults["FL"] = SPEED + 4.0  # km/h
    truck.cycle(100)
    assert ("HRW", "FrontAxleLeftWheelSpeed") in truck.erratic
    assert not truck.checks.suspect_bits & 1 << BIT["HRW"]  # its axle partner carries it
    assert truck.checks.excluded == {0}
    assert truck.signals["omega_front"].value == pytest.approx(fl, abs=0.01)
    # Both wheels of the axle wrong: nothing to fall back on, HRW is blanked.
    truck.faults["FR"] = SPEED - 4.0
    truck.cycle(100)
    assert truck.checks.suspect_bits & 1 << BIT["HRW"]


def test_a_frozen_wheel_speed_is_found():
    truck = Truck()
    truck.cycle(100)
    truck.faults["T1L"] = SPEED + 0.1
    truck.cycle(110)
    assert ("TRLR_WS", "Axle1LeftWheelSpeed") in truck.erratic


def test_a_stuck_hitch_angle_sensor_falls_back_to_the_yaw_rates():
    truck = Truck()
    truck.cycle(100)
    # The trailer starts yawing 0.1 rad/s faster than the tractor: θ grows at 0.1 rad/s,
    # but the sensor sends what it read before (with its noise: not a repeated value).
    stuck_at = truck.signals["articulation"].value
    for k in range(60):
        truck.r2 = min(0.1, 0.01 * k)  # gyro and wheels agree; a 1 rad/s² ramp, as a truck can
        truck.faults["articulation"] = stuck_at + truck._dither(7)
        truck.cycle(1)
    assert ("TRLR_DYN", "ArticulationAngle") in truck.erratic
    assert not truck.checks.articulation_ok and truck.checks.suspect_bits == 0
    # θ from the yaw rates: ∫ r2 dt over the 0.6 s (0.055 rad), less what the sensor
    # pulled before it was found out (a few mrad).
    assert truck.checks.theta == pytest.approx(0.055, abs=0.01)


def test_a_trailer_bellow_that_leaves_its_siblings_is_found():
    truck = Truck()
    truck.cycle(100)
    truck.faults["bellow_6"] = truck.bellow[6] + 100.0  # trailer axle 2 left, +1 bar
    truck.cycle(300)
    assert truck.erratic == {("TRLR_SUSP1", "Axle2LeftBellowPressure")}
    assert truck.checks.suspect_bits == 1 << BIT["TRLR_SUSP1"]


def _noisy_bellows(truck: Truck, sd: dict[int, float], seconds: float, seed: int = 1) -> float | None:
    """Bellow k with white noise of ``sd[k]`` kPa on its pressure, for ``seconds``; the
    seconds until the first bellow finding (None: none)."""
    rng = random.Random(seed)
    start, first = truck.t, None
    for _ in range(round(seconds / DT)):
        for k, x in sd.items():
            truck.faults[f"bellow_{k}"] = truck.bellow[k] + rng.gauss(0.0, x)
        truck.cycle()
        if first is None and any(f[0] in BELLOW_GROUPS for f in truck.erratic):
            first = truck.t - start
    for k in sd:
        del truck.faults[f"bellow_{k}"]
    return first


BELLOW_GROUPS = ("ASC4", "TRLR_SUSP1", "TRLR_SUSP2")
SENSOR_KPA = 1.5  # the simulated transducers' noise σ
TEN_TIMES = SENSOR_KPA * 10.0


@pytest.mark.parametrize(("k", "ident", "bit"), [
    (4, ("TRLR_SUSP1", "Axle1LeftBellowPressure"), "TRLR_SUSP1"),
    (2, ("ASC4", "BellowPressRearAxleLeft"), "ASC4"),
    (9, ("TRLR_SUSP2", "Axle3RightBellowPressure"), "TRLR_SUSP1"),  # TRLR_SUSP2 shares its bit
])
def test_a_bellow_at_ten_times_its_noise_is_found(k, ident, bit):
    """The fault campaign's "trailer bellow noise ×10" was valid while wrong for 1.5 s on
    the lane change: the sibling and load checks low-pass the noise away, the wheel loads
    do not. Its 2nd difference's RMS (√6 × 15 kPa, clipped at 2× the limit) passes
    BELLOW_NOISE_LIMIT in ≈ 14 samples."""
    truck = Truck()
    truck.cycle(100)
    others = {j: SENSOR_KPA for j in range(10) if j != k}
    first = _noisy_bellows(truck, {**others, k: TEN_TIMES}, 1.0)
    assert first is not None and first <= 0.4, first
    assert truck.erratic == {ident}
    assert truck.checks.suspect_bits == 1 << BIT[bit]
    # Held for HOLD_S once the sensor is back to its noise, then cleared.
    _noisy_bellows(truck, {j: SENSOR_KPA for j in range(10)}, 2.5, seed=2)
    assert truck.erratic == frozenset()


def test_a_bellow_at_its_own_noise_or_three_times_it_is_no_finding():
    truck = Truck()
    truck.cycle(100)
    assert _noisy_bellows(truck, {j: SENSOR_KPA for j in range(10)}, 3.0) is None
    # 3× (11 kPa of 2nd difference against the 15 kPa limit) costs the wheel loads less
    # than the campaign's ×10 and is left alone.
    assert _noisy_bellows(truck, {**{j: SENSOR_KPA for j in range(10)}, 4: 3 * SENSOR_KPA}, 3.0) is None


def test_a_road_turning_rough_is_not_ten_noisy_bellows():
    """Entering a rough road every bellow's 2nd difference rises together, before the
    bellow filter's roughness calls the road rough: each bellow is then above
    BELLOW_NOISE_LIMIT, but none above BELLOW_NOISE_RATIO × the median bellow's."""
    truck = Truck()
    truck.cycle(100)
    road = 3 * BELLOW_NOISE_LIMIT / math.sqrt(6)  # white noise whose 2nd difference is 3× the limit
    assert _noisy_bellows(truck, {j: road for j in range(10)}, 2.0) is None
    assert not truck.checks.rough_road  # judged by the (unchanged) roughness alone
    # Back to a smooth road, one bellow among quiet ones is found again.
    truck.cycle(100)
    assert _noisy_bellows(truck, {**{j: SENSOR_KPA for j in range(10)}, 6: TEN_TIMES}, 1.0) is not None
    assert truck.erratic == {("TRLR_SUSP1", "Axle2LeftBellowPressure")}


def test_on_a_rough_road_a_bellow_is_judged_against_the_rough_limit():
    """On the B/C road the axles' hop puts up to 42 kPa into the 2nd difference fault-free:
    a bellow as noisy as the hop (one axle can be twice as rough as the median) is no
    finding there, one far noisier is."""
    hop = 40.0 / math.sqrt(6)  # 40 kPa of 2nd difference
    rough = Truck()
    rough.roughness = ROUGH
    rough.cycle(100)
    assert _noisy_bellows(rough, {**{j: hop / 2 for j in range(10)}, 4: hop}, 2.0) is None
    assert rough.checks.rough_road
    assert BELLOW_NOISE_LIMIT < 40.0 < BELLOW_NOISE_LIMIT_ROUGH
    loud = 2 * BELLOW_NOISE_LIMIT_ROUGH / math.sqrt(6)
    assert _noisy_bellows(rough, {**{j: hop / 2 for j in range(10)}, 4: loud}, 1.0) is not None


def test_a_load_set_down_on_the_fifth_wheel_is_no_bellow_noise():
    """The drive axle's two bellows step by 1 bar between two samples (a load set down
    standing): two samples of |2nd difference| = 100 kPa each, clipped at 2× the limit,
    add 0.31 limit² to the average, not the limit²."""
    truck = Truck()
    truck.speed = 0.0
    truck.cycle(100)
    truck.faults["bellow_2"] = truck.bellow[2] + 100.0
    truck.faults["bellow_3"] = truck.bellow[3] + 100.0
    truck.cycle(200)
    assert not any(f[0] in BELLOW_GROUPS for f in truck.erratic), truck.erratic


def test_bellows_sent_at_asc4s_standard_100_ms_are_not_judged_for_noise():
    """At 100 ms the body's roll and bounce are in the 2nd difference (a 1.5 Hz swing's is
    0.9× its amplitude): no ASC4 sample is consecutive, and the check leaves them alone
    (the trailer's 20 ms bellows are still judged)."""
    truck = Truck()
    truck.asc4_every = 10
    truck.cycle(100)
    quiet = {j: SENSOR_KPA for j in range(10)}  # (the helper's dither would repeat at 100 ms)
    assert _noisy_bellows(truck, {**quiet, 2: TEN_TIMES}, 2.0) is None
    assert _noisy_bellows(truck, {**quiet, 4: TEN_TIMES}, 1.0) is not None


ROUGH = [15e3, 20e3, 14e3, 13e3, 12e3]  # Pa: the B/C road's bellow roughness (≥ 12 kPa)
REAR = ("RL", "RR")
REAR_IDS = {("HRW", "RearAxleLeftWheelSpeed"), ("HRW", "RearAxleRightWheelSpeed")}


def _swinging_wheels(truck: Truck, rms_d2: float, seconds: float,
                          wheels: tuple[str, str] = REAR) -> None:
    """The drive axle's wheel speeds (or ``wheels``) swinging at the 11 Hz axle hop (the
    slip following the tyre load), sized so that their 2nd difference at 20 ms has RMS
    ``rms_d2`` km/h (the check's measure: 2 − 2 cos(2π·11·0.02) = 1.63 times the swing,
    over √2)."""
    amplitude = rms_d2 * math.sqrt(2) / (2 - 2 * math.cos(2 * math.pi * 11 * 0.02))
    for _ in range(round(seconds / DT)):
        for k, name in enumerate(wheels):
            truck.faults[name] = SPEED + amplitude * math.sin(2 * math.pi * 11 * truck.t + k)
        truck.cycle()


def test_a_driven_wheels_slip_swinging_on_a_rough_road_is_not_sensor_noise():
    """On the rough road the drive axle's wheel speeds swing with the tyre loads (0.42-0.52
    km/h of 2nd difference fault-free in the rough manoeuvres), above the sensor-noise
    limit: with the bellows saying the road is rough the looser limit applies; on a
    smooth road, or with one axle's bellows alone noisy (a transducer, not the road), the
    same swing is a fault; and a wheel far noisier than the road is one there too."""
    swing = 0.5
    assert WHEEL_NOISE_LIMIT < swing < WHEEL_NOISE_LIMIT_ROUGH
    rough = Truck()
    rough.roughness = ROUGH
    rough.cycle(100)
    _swinging_wheels(rough, swing, 3.0)
    assert rough.checks.rough_road and rough.erratic == frozenset()

    smooth = Truck()
    smooth.cycle(100)
    _swinging_wheels(smooth, swing, 3.0)
    assert not smooth.checks.rough_road and smooth.erratic == REAR_IDS

    one = Truck()
    one.roughness = [1.5e3, 40e3, 1.5e3, 1.5e3, 1.5e3]  # the rear axle's bellows alone
    one.cycle(100)
    _swinging_wheels(one, swing, 3.0)
    assert not one.checks.rough_road and one.erratic == REAR_IDS

    noisy = Truck()
    noisy.roughness = ROUGH
    noisy.cycle(100)
    _swinging_wheels(noisy, 2.0 * WHEEL_NOISE_LIMIT_ROUGH, 3.0)
    assert noisy.erratic == REAR_IDS

    # The front axle has no drive torque and its brake slip stays small there: it keeps
    # the sensor's limit, so that a noisy front wheel is found (and left out) before the
    # yaw-rate check blames the tractor's gyro for it.
    front = Truck()
    front.roughness = ROUGH
    front.cycle(100)
    _swinging_wheels(front, swing, 3.0, ("FL", "FR"))
    assert front.checks.rough_road
    assert front.erratic == {("HRW", "FrontAxleLeftWheelSpeed"), ("HRW", "FrontAxleRightWheelSpeed")}


def test_the_road_stays_rough_for_a_moment_after_the_bellows_calm():
    truck = Truck()
    truck.roughness = ROUGH
    truck.cycle(10)
    truck.roughness = [1.5e3] * 5
    truck.cycle(round(ROUGH_HOLD_S / DT) - 2)
    assert truck.checks.rough_road
    truck.cycle(3)
    assert not truck.checks.rough_road


@pytest.mark.parametrize("rough", [True, False], ids=["rough", "smooth"])
def test_the_dampers_jacking_is_taken_off_the_bellows_loads_on_a_rough_road(rough):
    """Every bellow swinging ±30 kPa about its static pressure in a 5 Hz triangle (a
    stroke speed the same all the way, |ṗ| = 4·30/0.2 = 600 kPa/s), sampled on its corners:
    the pressures' mean is the static one, yet asymmetric dampers pull the body down by
    ½(c_bump − c_rebound)·|v| a side, v = A·ṗ/k, which the air springs carry on top. On a
    rough road each group's load is corrected by that mean force, to the newton here
    (0.05 % of the load allowed: the bellows' few-LSB dither); on a smooth road, where the
    mean |ṗ| is the sensor's noise (0.3 % of the trailer's weight in the simulator), not."""
    truck = Truck()
    truck.roughness = ROUGH if rough else [1.5e3] * 5
    amplitude, period = 30.0, 0.2  # kPa, s
    for _ in range(800):
        phase = ((truck.t + DT - 100.0) / period) % 1.0
        tri = 4.0 * phase - 1.0 if phase < 0.5 else 3.0 - 4.0 * phase  # −1 … 1
        for i, p in enumerate(truck.bellow):
            truck.faults[f"bellow_{i}"] = p + amplitude * tri
        truck.cycle()
    rate = 4.0 * amplitude / period  # kPa/s
    groups = ([a for a in truck.p.axles if a.name == "front"], [a for a in truck.p.axles if a.name == "rear"],
              [a for a in truck.p.axles if a.unit == 1])
    for ratio, axles, static in zip(truck.checks.load_ratio, groups, truck.loads, strict=True):
        # Both sides: ½(c_bump − c_rebound)·v, v = A·ṗ/k.
        jacking = sum((a.damper_bump - a.damper_rebound) * a.bellow_area * 1000.0 * rate / a.spring_rate
                      for a in axles)
        expected = 1.0 + (jacking / static if rough else 0.0)
        assert ratio == pytest.approx(expected, abs=5e-4), (ratio, expected, jacking)
        assert jacking < -0.004 * static  # the swing is large enough to tell the two apart


BETWEEN = 0.5 * (SIBLING_LIMIT + SIBLING_LIMIT_ROUGH)


@pytest.mark.parametrize(("rough", "motion", "kpa", "found"), [
    (False, "swing", BETWEEN, True),
    (True, "swing", BETWEEN, False),  # a lane change on the rough road: its limit
    (True, "steady", BETWEEN, True),  # a steady turn on it: the smooth limit
    (True, "calm", BETWEEN, True),  # driving straight on it: the smooth limit
    (True, "swing", 100.0, True),  # 1 bar is found in a manoeuvre on the rough road as well
])
def test_the_bellow_siblings_limit_on_a_rough_road(rough, motion, kpa, found):
    """A lane change or braking on the rough road takes a trailer bellow up to 53-59 kPa
    from its siblings (low-passed) fault-free: there, while the trailer's acceleration
    moves more than MANOEUVRE_A off its average over MANOEUVRE_TAU, the limit is
    SIBLING_LIMIT_ROUGH. A steady turn does not drive the siblings apart (≤ 38.5 kPa in
    the bundled drives' steady phases on that road), nor does calm driving (≤ 40)."""
    truck = Truck()
    if rough:
        truck.roughness = ROUGH
    truck.ay_trailer = 2.0 if motion == "steady" else 0.0
    truck.cycle(300)  # the steady turn's 2 m/s² long enough for its average to follow

    def drive(n: int) -> None:
        for _ in range(n):
            if motion == "swing":  # ±2.5 m/s² at 0.4 Hz: a lane change's
                truck.ay_trailer = 2.5 * math.sin(2 * math.pi * 0.4 * truck.t)
            truck.cycle()

    drive(100)
    assert (motion == "swing") is (truck.t < truck.checks._manoeuvre_until)
    truck.bellow[6] += kpa  # trailer axle 2 left, its noise kept (a constant would be stuck)
    drive(300)
    assert (truck.erratic == {("TRLR_SUSP1", "Axle2LeftBellowPressure")}) is found, truck.erratic


def test_a_stuck_bellow_of_the_trailer_axle_3_blanks_the_trailer_loads_not_the_forces():
    truck = Truck()
    truck.cycle(100)
    truck.faults["bellow_8"] = truck.bellow[8]
    truck.cycle(110)
    assert ("TRLR_SUSP2", "Axle3LeftBellowPressure") in truck.erratic
    assert truck.checks.suspect_bits == 1 << BIT["TRLR_SUSP1"]  # not TRLR_SUSP2's: fx needs its brake


@pytest.mark.parametrize("factor", [0.8, 1.2])
def test_bellows_that_contradict_the_configured_masses(factor):
    truck = Truck()
    truck.bellow = [p * factor for p in truck.bellow]  # the trailer and tractor carry more / less
    truck.cycle(100)
    assert truck.checks.loads_judged and not truck.checks.loads_ok
    assert any(abs(x - 1.0) > LOAD_TOLERANCE for x in truck.checks.load_ratio)


def test_no_check_judges_a_truck_at_rest():
    truck = Truck()
    truck.cycle(100)
    truck.speed = 0.0
    truck.noise = False  # at rest every sensor may read one value
    truck.cycle(300)
    assert truck.erratic == frozenset()
    assert math.isfinite(truck.checks.theta)


def test_a_gap_in_the_wheel_frames_while_braking_is_no_noise():
    """0.2 s without HRW and TRLR_WS while the truck brakes at 5 m/s²: the first frames
    after the gap are 3.6 km/h slower than the last before it. That is no wheel noise
    (the second difference spans the gap); it flagged all eight wheels once the checks
    ran on frames only (brake_turn, bursts of loss, in the fault campaign)."""
    truck = Truck(r=0.1)
    truck.cycle(200)
    truck.wheels_lost = True
    for _ in range(20):
        truck.speed -= 5.0 * DT / KMH
        truck.cycle()
    truck.wheels_lost = False
    for _ in range(100):
        truck.speed -= 5.0 * DT / KMH
        truck.cycle()
        assert not {f for f in truck.erratic if f[0] in ("HRW", "TRLR_WS")}, (truck.t, truck.erratic)


def test_a_storm_of_garbage_wheel_speeds_is_forgotten_within_3_s():
    """A second of garbage on all eight wheel speeds (the fuzzer's storm: anything the
    field holds, 0-250 km/h) flags them, and 3 s of clean frames clear them again:
    1.4 s for the noise averages to forget (``NOISE_CLIP``) and the 1 s hold. Without
    the clip one 100 km/h jump held the average over its limit for 6-8 s."""
    truck = Truck(r=0.05)
    truck.cycle(200)
    wheels = ("FL", "FR", "RL", "RR", "T1L", "T1R", "T2L", "T2R")
    for k in range(100):
        for j, name in enumerate(wheels):
            truck.faults[name] = (k * 37 + j * 101) % 250 + 0.5
        truck.cycle()
    assert {f for f in truck.erratic if f[0] in ("HRW", "TRLR_WS")}
    for name in wheels:
        truck.faults.pop(name)
    truck.cycle(300)
    assert truck.erratic == frozenset()


def test_a_storm_on_the_gyros_is_forgotten_within_3_s():
    truck = Truck(r=0.05)
    truck.cycle(200)
    for k in range(100):
        truck.faults["yaw_rate"] = ((k * 37) % 200 - 100) * 0.03
        truck.faults["trailer_yaw_rate"] = ((k * 53) % 200 - 100) * 0.03
        truck.cycle()
    assert {("VDC2", "YawRate"), ("TRLR_DYN", "TrailerYawRate")} <= truck.erratic
    truck.faults.clear()
    truck.cycle(300)
    assert truck.erratic == frozenset()


@pytest.mark.parametrize("wheel", ["T1L", "T2R"])
def test_a_trailer_wheel_drifting_off_is_not_blamed_on_the_trailer_gyro(wheel):
    """A trailer wheel drifting to +3 km/h in 1 s: its axle's yaw rate leaves the gyro's
    (3 km/h is ≈ 0.4 rad/s across the track) long before the wheels' median check finds
    the wheel. The other axle still agrees with the gyro, so it is the wheel: only the
    wheel is named. (A step is also seen as noise at once, so a ramp: no step to see.)"""
    truck = Truck(r=0.1)
    truck.cycle(200)
    i = 4 if wheel == "T1L" else 7
    base = truck.checks.wheels[i]
    for k in range(300):
        truck.faults[wheel] = base + 3.0 * min(k / 100, 1.0) + truck._dither(40)
        truck.cycle()
        assert ("TRLR_DYN", "TrailerYawRate") not in truck.erratic, (k, truck.erratic)
    index = {"T1L": "Axle1LeftWheelSpeed", "T2R": "Axle2RightWheelSpeed"}[wheel]
    assert truck.erratic == {("TRLR_WS", index)}
