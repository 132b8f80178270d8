"""A stop and a drive-off (the simulator's stop_go, not bundled: sim/scenarios.py EXTRA).

50 km/h, braking at 2 m/s² to a standstill at 9.9 s, 25 s standing, then driving off at
0.8 m/s² to 20 km/h. Driving off with the full trailer moves 11 % of the front axle's
static load to the rear; the load check took that for a wrong mass in the config and put
the estimate in fault from 6 s into the acceleration to the end of the drive
(plausibility.LOAD_AX).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from tyrewatch.estimator import payload
from tyrewatch.estimator.core import TRAILER_ADOPTED, TRAILER_CONFIGURED, State
from tyrewatch.evaluate import replay
from tyrewatch.sim.splice import splice_drives

pytestmark = pytest.mark.slow

ROOT = Path(__file__).parents[2]
STOP = 9.9  # s, where the truck comes to rest
DRIVE_OFF = STOP + 25.0


def _seconds(r, states) -> np.ndarray:
    return np.flatnonzero(np.isin(r.state, states)) * 0.01


@pytest.mark.parametrize("trailer_load", ["adopt", "config"])
def test_driving_off_from_a_stop_is_not_a_load_fault(simulated, trailer_load):
    r = replay(simulated("stop_go"), trailer_load=trailer_load)
    assert not np.any(r.state == State.FAULT)
    first = int(np.argmax(r.state == State.VALID))
    assert first * 0.01 < 0.5
    # Valid from then on, the stop included: the brakes' torque in the wheel equations
    # fades as the wheels stop (dynamics.spin). With the full capacity there, the x
    # balance missed by up to 35 kN and the estimate was degraded for 0.47 s at the stop.
    assert np.all(r.state[first:] == State.VALID), _seconds(r, [State.DEGRADED, State.FAULT])


def test_the_forces_follow_the_truck_to_rest(simulated):
    """From 0.5 s before the truck stops to 1 s after: each longitudinal force's RMS
    error within the release target, 15 % of its peak in the braking (measured 2.0-3.6 %;
    with the brakes' full capacity held at a standstill the trailer's read −45 kN against
    the truth's −15 kN to 0, ≈ 40 %)."""
    r = replay(simulated("stop_go"))
    t = np.arange(len(r.state)) * 0.01
    stopping = (t > STOP - 0.5) & (t < STOP + 1.0)
    braking = (t > 3.0) & (t < STOP)
    for name in ("fx_front", "fx_rear", "fx_trailer", "fx_hitch"):
        err = r.estimate[name][stopping] - r.truth[name][stopping]
        peak = np.max(np.abs(r.truth[name][braking]))
        assert np.sqrt(np.mean(err * err)) <= 0.15 * peak, (name, np.sqrt(np.mean(err * err)), peak)


def test_at_a_standstill_the_forces_are_about_zero(simulated):
    """Standing, every longitudinal and lateral force is within 1 % of its unit's weight
    of the truth (≈ 0), the release target's floor for a small force, or no further off
    than driving straight at 50 km/h before the braking: fy_rear's floor is its noise,
    0.7-0.8 kN RMS in both (1 % of the tractor is 0.78 kN; straight_rough's xfail)."""
    r = replay(simulated("stop_go"))
    t = np.arange(len(r.state)) * 0.01
    standing = (t > STOP + 1.0) & (t < DRIVE_OFF - 0.5)
    straight = (t > 0.5) & (t < 3.0)
    assert np.all(r.state[standing] == State.VALID) and np.all(r.state[straight] == State.VALID)
    weight = {"tractor": r.config["tractor"]["mass"] * 9.81, "trailer": r.config["trailer"]["mass"] * 9.81}

    def rms(name, when):
        err = r.estimate[name][when] - r.truth[name][when]
        return float(np.sqrt(np.mean(err * err)))

    for name, unit in (("fx_front", "tractor"), ("fx_rear", "tractor"), ("fy_front", "tractor"),
                       ("fy_rear", "tractor"), ("fx_trailer", "trailer"), ("fx_hitch", "trailer"),
                       ("fy_trailer", "trailer"), ("fy_hitch", "trailer")):
        assert rms(name, standing) < max(0.01 * weight[unit], 1.2 * rms(name, straight)), (
            name, rms(name, standing), rms(name, straight), 0.01 * weight[unit])


def test_the_trailer_is_weighed_again_after_the_stop(simulated):
    """With the part-load config: adopted at ≈ 1 s; weighed again after the 25 s standstill,
    found the same and kept (no second adoption, nothing not valid after the drive-off)."""
    r = replay(simulated("stop_go"), config=ROOT / "config" / "step_steer.toml")
    est = r.estimator
    assert est.trailer_adoptions == 1
    assert est.p.rigid.m2 == pytest.approx(30000.0, rel=1e-3)
    assert est.trailer_weighing == TRAILER_ADOPTED  # kept after the second weighing
    # The load averages started again on driving off (they hold less data than the time
    # since), and hold the 1 s the second weighing needed.
    assert payload.ADOPT_AFTER <= max(est.checks.load_seconds) < 48.0 - DRIVE_OFF
    t = np.arange(len(r.state)) * 0.01
    assert np.all(r.state[t > DRIVE_OFF] == State.VALID)
    matched = replay(simulated("stop_go"))
    assert matched.estimator.trailer_weighing == TRAILER_CONFIGURED


UNLOADED = STOP + 5.0  # s: where the spliced drive's trailer loses 10.45 t of payload


def _unloaded_at_the_stop(simulated, folder: Path) -> Path:
    """stop_go until ``UNLOADED`` s, stop_go_part (the same drive with the part load) after:
    a trailer unloaded at once while the truck stands. The full load's config."""
    return splice_drives(simulated("stop_go"), simulated("stop_go_part"), folder, UNLOADED)


def test_a_trailer_unloaded_at_a_stop_is_weighed_again_standing(simulated, tmp_path):
    """Unloaded while standing (30 t → 19.55 t): no fault. The load check finds the bellows
    off the config's 1.1 s after the splice (their 3 s average crosses 10 %); the trailer is weighed
    again at once, standing, adopted within 0.1 % of its mass and valid again 1.3 s after
    the check, still standing (at most 2 s asserted: the 1 s the weighing's averages need,
    the 0.3 s of convergence, and room for the average's crossing); valid to the end, the
    drive-off's re-weighing keeping it. Before, the estimate was in fault from that finding
    to 6.6 s after the drive-off, weighed only once moving and no longer accelerating."""
    folder = _unloaded_at_the_stop(simulated, tmp_path / "unloaded")
    part = tomllib.loads((simulated("stop_go_part") / "vehicle.toml").read_text())["trailer"]["mass"]
    r = replay(folder)
    est = r.estimator
    t = np.arange(len(r.state)) * 0.01
    assert not np.any(r.state == State.FAULT)
    assert est.trailer_adoptions == 1 and est.trailer_weighing == TRAILER_ADOPTED
    assert est.p.rigid.m2 == pytest.approx(part, rel=1e-3)
    first = int(np.argmax(r.state == State.VALID))
    off = t[(r.state != State.VALID) & (t > first * 0.01)]
    assert off.size and off.min() > UNLOADED and off.max() - off.min() < 2.0 and off.max() < DRIVE_OFF, (
        off.min(), off.max())
    # The forces after the drive-off, against the unloaded truck's truth: the release
    # targets (longitudinal ≤ 15 % of the peak or 1 % of the unit's weight).
    driving = t > DRIVE_OFF + 1.0
    weight = {"tractor": r.config["tractor"]["mass"] * 9.81, "trailer": part * 9.81}
    for name, unit in (("fx_front", "tractor"), ("fx_rear", "tractor"), ("fx_trailer", "trailer"),
                       ("fx_hitch", "trailer")):
        err = r.estimate[name][driving] - r.truth[name][driving]
        peak = np.max(np.abs(r.truth[name][driving]))
        assert np.sqrt(np.mean(err * err)) <= max(0.15 * peak, 0.01 * weight[unit]), name


def test_an_unloaded_trailer_is_a_fault_when_the_config_is_to_stand(simulated, tmp_path):
    """``trailer_load = "config"`` (a truck weighed per trip): the same unloading is a fault
    from the load check's finding (1.1 s after the splice) to the end, as before."""
    r = replay(_unloaded_at_the_stop(simulated, tmp_path / "unloaded"), trailer_load="config")
    t = np.arange(len(r.state)) * 0.01
    faulted = t[r.state == State.FAULT]
    assert faulted.size and UNLOADED < faulted.min() < UNLOADED + 2.0
    assert np.all(r.state[t >= faulted.min()] == State.FAULT)
    assert r.estimator.trailer_adoptions == 0
