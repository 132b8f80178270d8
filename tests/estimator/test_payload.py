"""The trailer weighed by its bellows (estimator/payload.py, docs/model.md § 4).

The bundled configs describe two loadings of one trailer: dlc's 22 450 kg payload
(trailer 30 000 kg) and step_steer's 12 000 kg (19 550 kg). Replaying one drive with the
other's config is the user's everyday case — one config, a different load every trip —
and before the weighing it was a fault from 0.3 s to the end.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from tyrewatch.cli import main
from tyrewatch.estimator import payload
from tyrewatch.estimator.core import (
    TRAILER_ADOPTED,
    TRAILER_CONFIGURED,
    TRAILER_WEIGHING,
    Estimator,
    EstimatorParams,
    State,
)
from tyrewatch.evaluate import WHEELS, replay, summary

ROOT = Path(__file__).parents[2]
G = payload.G


def _params(name: str, **overrides) -> EstimatorParams:
    cfg = tomllib.loads((ROOT / "config" / f"{name}.toml").read_text())
    return EstimatorParams.from_config(cfg, **overrides)


FULL, PART = _params("dlc"), _params("step_steer")


def _static_loads(p: EstimatorParams) -> tuple[float, float, float]:
    return Estimator(p)._static_group_loads()


# ------------------------------------------------------------------ the equations

def test_equations_by_hand():
    """(4.1)-(4.4) on round numbers: a 10 t tractor (lf 1 m, lr 3 m, fifth wheel 2.5 m
    behind its CoG) under a 30 t trailer whose CoG is 6 of its 8 m king pin → axles."""
    m1, m2 = 10000.0, 30000.0
    kingpin = m2 * G * 2.0 / 8.0  # the trailer's moments about its axles' centre
    group = m2 * G - kingpin
    front = m1 * G * 3.0 / 4.0 + kingpin * 0.5 / 4.0  # moments about the drive axle
    rear = m1 * G + kingpin - front
    assert payload.kingpin_load(front, rear, m1) == pytest.approx(kingpin, rel=1e-12)
    assert payload.trailer_mass(kingpin, group) == pytest.approx(m2, rel=1e-12)
    assert payload.hitch_to_cog(group, m2, 8.0) == pytest.approx(6.0, rel=1e-12)
    assert payload.front_axle_load(m1, kingpin, 1.0, 3.0, 2.5) == pytest.approx(front, rel=1e-12)


def test_weighing_the_part_load_with_the_full_load_config_finds_the_part_load():
    load = payload.weigh(*_static_loads(PART), FULL.rigid)
    assert load.mass == pytest.approx(PART.rigid.m2, rel=1e-9)
    assert load.hitch_to_cog == pytest.approx(PART.rigid.lft, rel=1e-9)
    assert load.front_ratio == pytest.approx(1.0, rel=1e-9)  # the same tractor
    assert payload.implausible(load, FULL.rigid, 3 * 650.0) is None
    assert payload.differs(load, FULL.rigid)


def test_the_adapted_params_are_the_other_loadings_config():
    """Mass and CoG as weighed; the axles and the sensor where the chassis has them
    (config/step_steer.toml's positions, which the simulator wrote from its truck); the
    yaw inertia by its radius of gyration, which for the simulator's trailer (chassis +
    uniform payload box) is 2.1 % off the true part-load inertia: the assumption's cost,
    measured below in the replay."""
    p = payload.adapted_params(FULL, PART.rigid.m2, PART.rigid.lft)
    assert p.rigid.m2 == PART.rigid.m2
    assert p.rigid.lft == pytest.approx(PART.rigid.lft, abs=1e-9)
    assert p.rigid.lrt == pytest.approx(PART.rigid.lrt, abs=1e-4)
    for a, b in zip(p.axles, PART.axles, strict=True):
        assert a.position == pytest.approx(b.position, abs=1e-4), a.name
    assert p.sensor_trailer == pytest.approx(PART.sensor_trailer, abs=1e-4)
    assert p.rigid.iz2 == pytest.approx(FULL.rigid.iz2 * PART.rigid.m2 / FULL.rigid.m2)
    assert p.rigid.iz2 / PART.rigid.iz2 == pytest.approx(1.021, abs=0.001)
    # The tractor and the rest untouched; the static loads the adapted params imply are
    # the weighed ones (what the load check then compares with).
    assert dataclasses.replace(p.rigid, m2=FULL.rigid.m2, iz2=FULL.rigid.iz2, lft=FULL.rigid.lft,
                               lrt=FULL.rigid.lrt) == FULL.rigid
    assert _static_loads(p) == pytest.approx(_static_loads(PART), rel=1e-6)


def test_loads_that_fit_no_trailer_are_refused_with_the_reason():
    front, rear, group = _static_loads(FULL)
    rp = FULL.rigid
    # A tractor 20 % heavier than configured: the front axle carries 16 % more than the
    # configured tractor's share (the fault campaign's case: its −20 % reads −15 %).
    heavier = payload.weigh(front + 0.2 * rp.m1 * G * rp.lr / (rp.lf + rp.lr),
                            rear + 0.2 * rp.m1 * G * rp.lf / (rp.lf + rp.lr), group, rp)
    assert "front axle carries +16 %" in payload.implausible(heavier, rp, 1950.0)
    # The drive axle's bellows missing the king-pin load (reading 99 % of it low): the CoG
    # lands on the axles; the trailer's reading a twentieth: it lands on the king pin.
    lost = 0.99 * payload.kingpin_load(front, rear, rp.m1)
    wb = rp.lf + rp.lr
    missing = (front - lost * (rp.lr - rp.lh) / wb, rear - lost * (rp.lf + rp.lh) / wb, group)
    for loads in (missing, (front, rear, 0.05 * group)):
        assert "not between it and the axles" in payload.implausible(payload.weigh(*loads, rp), rp, 1950.0)
    assert "no more than the trailer's axles" in payload.implausible(payload.weigh(front, rear, group, rp),
                                                                     rp, 40000.0)
    assert payload.implausible(payload.weigh(math.nan, rear, group, rp), rp, 1950.0) == "loads not measured"


@pytest.mark.parametrize(("mass", "cog", "adopt"), [
    (1.04, 0.0, False), (0.96, 0.0, False), (1.06, 0.0, True), (0.94, 0.0, True),
    (1.0, 0.015, False), (1.0, -0.015, False), (1.0, 0.025, True), (1.0, -0.025, True)])
def test_what_differs_enough_to_be_adopted(mass, cog, adopt):
    """Thresholds 5 % of the mass (8 % on a rough road whose jacking the bellows' loads
    carry) and 2 % of the king pin → axles length: above the fault-free weighing's spread
    with the right config (≤ 0.02 % smooth, up to +5.5 % on the B/C road without the
    jacking taken off, ±1.3 % with it; the CoG within 0.6 % of that length)."""
    rp = FULL.rigid
    load = payload.TrailerLoad(rp.m2 * mass, rp.lft + cog * (rp.lft + rp.lrt), 0.0, 1.0)
    assert payload.differs(load, rp) is adopt
    assert payload.differs(load, rp, rough=True) is (adopt and cog != 0.0)
    heavier = payload.TrailerLoad(rp.m2 * 1.09, rp.lft, 0.0, 1.0)
    assert payload.differs(heavier, rp, rough=True)


# ------------------------------------------------------------------ the estimator's side

def _set_loads(est: Estimator, loads: tuple[float, float, float], seconds: float) -> None:
    """What the plausibility checks' load averages hold (white box: a standstill and a
    loading are not in any bundled drive)."""
    chk = est.checks
    chk.load_ratio = [x / s for x, s in zip(loads, est._loads, strict=True)]
    chk.load_seconds = [seconds] * 3
    chk._load_n = [int(seconds / 0.02)] * 3


def test_weighed_from_the_start_and_again_after_a_standstill_only():
    est = Estimator(FULL)
    assert est.trailer_weighing == TRAILER_WEIGHING
    est.checks._speed_now = 15.0
    _set_loads(est, _static_loads(PART), payload.ADOPT_AFTER - 0.02)
    est._weigh_trailer(0.98)
    assert est.trailer_adoptions == 0  # not enough bellow data yet
    _set_loads(est, _static_loads(PART), payload.ADOPT_AFTER)
    est._weigh_trailer(1.0)
    assert (est.trailer_adoptions, est.trailer_weighing) == (1, TRAILER_ADOPTED)
    assert est.p.rigid.m2 == pytest.approx(PART.rigid.m2)
    assert est.state == State.STARTING  # converges again, as from a cold start
    est.checks._speed_now = 15.0  # (the new checks' own, like every figure of theirs)
    # Moving: another load is a fault of the sensors, not a new payload (no re-weighing).
    _set_loads(est, _static_loads(FULL), 5.0)
    est._weigh_trailer(10.0)
    assert est.trailer_adoptions == 1
    # A stop shorter than STANDSTILL_S (a traffic light) is not a loading.
    est.checks._speed_now = 0.0
    est._weigh_trailer(20.0)
    est.checks._speed_now = 10.0
    est._weigh_trailer(20.0 + payload.STANDSTILL_S - 1.0)
    assert est.trailer_weighing == TRAILER_ADOPTED and est.checks.load_seconds == [5.0] * 3
    # A long one is: moving off, the averages start again and the trailer is weighed.
    est.checks._speed_now = 0.0
    est._weigh_trailer(100.0)
    est._weigh_trailer(100.0 + payload.STANDSTILL_S)
    est.checks._speed_now = 10.0
    est._weigh_trailer(100.0 + payload.STANDSTILL_S + 0.01)
    assert est.trailer_weighing == TRAILER_WEIGHING and est.checks.load_seconds == [0.0] * 3
    _set_loads(est, _static_loads(FULL), payload.ADOPT_AFTER)
    est._weigh_trailer(130.0)
    assert (est.trailer_adoptions, est.p.rigid.m2) == (2, pytest.approx(FULL.rigid.m2))


def test_a_weighing_without_the_trailers_bellows_gives_up():
    """Until the weighing decides, a mismatch is not yet a fault; without one group's
    bellows it would never decide, so once the others hold WEIGH_TIMEOUT_S of data more
    the config stands and the load check judges it (a fault, if the tractor's axles
    disagree with it)."""
    est = Estimator(FULL)
    est.checks._speed_now = 15.0
    est.checks.load_seconds = [0.5, 0.5, 0.5]
    est._weigh_trailer(60.0)  # a minute of accelerating gathers little: still weighing
    assert est.trailer_weighing == TRAILER_WEIGHING and est._weighing
    est.checks.load_seconds = [payload.WEIGH_TIMEOUT_S - 0.1, payload.WEIGH_TIMEOUT_S - 0.1, 0.0]
    est._weigh_trailer(61.0)
    assert est.trailer_weighing == TRAILER_WEIGHING and est._weighing
    est.checks.load_seconds = [payload.WEIGH_TIMEOUT_S, payload.WEIGH_TIMEOUT_S, 0.0]
    est._weigh_trailer(62.0)
    assert est.trailer_weighing == TRAILER_CONFIGURED and not est._weighing
    assert est.trailer_adoptions == 0


def test_the_config_mode_never_weighs():
    est = Estimator(dataclasses.replace(FULL, trailer_load="config"))
    assert est.trailer_weighing == TRAILER_CONFIGURED
    _set_loads(est, _static_loads(PART), 5.0)
    est.checks._speed_now = 15.0
    est.step(1.0)
    assert est.trailer_adoptions == 0 and est.p.rigid.m2 == FULL.rigid.m2


# ------------------------------------------------------------------ whole drives

@pytest.mark.slow
@pytest.mark.parametrize(("drive", "config"), [("step_steer", "dlc"), ("dlc", "step_steer")])
def test_a_drive_with_the_other_loadings_config_is_as_accurate_as_with_its_own(simulated, drive, config):
    folder = simulated(drive)
    own = replay(folder)
    other = replay(folder, config=ROOT / "config" / f"{config}.toml")
    est = other.estimator
    truth_mass = tomllib.loads((folder / "vehicle.toml").read_text())["trailer"]["mass"]
    assert est.trailer_adoptions == 1 and est.trailer_weighing == TRAILER_ADOPTED
    # Weighed at ADOPT_AFTER (1 s of bellow data), to 0.1 % on the smooth road.
    assert est.p.rigid.m2 == pytest.approx(truth_mass, rel=1e-3)
    # Converging from the start until 0.3 s after the adoption, valid from then to the end.
    first_valid = int(np.argmax(other.state == State.VALID))
    assert 1.0 < first_valid * 0.01 < 1.5
    assert np.all(other.state[first_valid:] == State.VALID)
    assert not np.any(other.state == State.FAULT)
    s_own, s_other = summary(own), summary(other)
    for force in ("fy_front", "fy_rear", "fy_trailer", "fy_hitch"):
        # Within 0.3 points of the matched config's RMS (% of the peak): what is left is
        # the inertia's 2 % (its radius of gyration kept) and the 0.3 s more of
        # convergence; the release target (≤ 10 %) as for every bundled scenario.
        assert s_other[force][0] <= s_own[force][0] + 0.3, (force, s_other[force], s_own[force])
        assert s_other[force][0] <= 10.0
    for w in WHEELS:
        rms, worst = s_other["fz_" + w]
        assert rms <= 2.0 and worst <= 5.0, (w, rms, worst)


@pytest.mark.slow
def test_on_the_rough_road_the_adoption_keeps_the_load_averages(simulated, tmp_path):
    """straight_rough (trailer 19 550 kg) with the trailer's mass and inertia configured
    20 % high: adopted, and never a fault. The load check used to start its averages
    again after the adoption, and the rough road's first 0.3 s put the front axle 12 %
    off: a fault for 0.1 s (the campaign's "trailer load" rows on straight_rough)."""
    folder = simulated("straight_rough")
    cfg = (folder / "vehicle.toml").read_text()
    trailer = cfg.index("[trailer]")
    head, tail = cfg[:trailer], cfg[trailer:]
    assert tail.count("mass = 19550.0") == 1
    tail = tail.replace("mass = 19550.0", "mass = 23460.0")
    config = tmp_path / "heavier.toml"
    config.write_text(head + tail)
    r = replay(folder, config=config)
    assert r.estimator.trailer_adoptions == 1
    # On the rough road the weighing is within ±1.5 % since the dampers' jacking is taken
    # off (test_on_the_rough_road_the_bellows_weigh_the_trailer_right below).
    assert r.estimator.p.rigid.m2 / 19550.0 == pytest.approx(1.0, abs=0.015)
    assert not np.any(r.state == State.FAULT)
    first = int(np.argmax(r.state == State.VALID))
    assert np.all(r.state[first:] == State.VALID)


@pytest.mark.parametrize("dampers", [True, False], ids=["damper keys", "no damper keys"])
def test_on_the_rough_road_a_trailer_6_percent_off_is_adopted_when_the_jacking_is_corrected(
        simulated, tmp_path, dampers):
    """straight_rough with the trailer's mass and inertia configured 6.5 % high. With the
    bundled config's [[axle]] damper keys the dampers' jacking is taken off every group's
    bellows, the weighing is within 1.5 % there as on a smooth road, and the smooth road's
    5 % threshold applies: adopted. Without them the bellows read up to 5.5 % heavy on
    that road, the rough road's 8 % applies and the config's trailer stands."""
    folder = simulated("straight_rough")
    cfg = (folder / "vehicle.toml").read_text()
    trailer = cfg.index("[trailer]")
    head, tail = cfg[:trailer], cfg[trailer:]
    tail = tail.replace("mass = 19550.0", "mass = 20821.0")  # +6.5 %
    text = head + tail
    if not dampers:
        text = "".join(line for line in text.splitlines(keepends=True) if not line.startswith("damper_"))
    config = tmp_path / "heavier.toml"
    config.write_text(text)
    r = replay(folder, config=config)
    assert r.estimator.checks.jacking_corrected is dampers
    assert r.estimator.trailer_adoptions == int(dampers)
    expected = 19550.0 if dampers else 20821.0
    assert r.estimator.p.rigid.m2 / expected == pytest.approx(1.0, abs=0.015)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["straight_rough", "sine_sweep_rough"])
def test_on_the_rough_road_the_bellows_weigh_the_trailer_right(simulated, monkeypatch, name):
    """With the right config on the B/C road: the weighing after 1 s within 1.5 % of the
    trailer's mass (measured −1.24 % and +0.18 %), and the load averages at the drive's
    end within 1 % (+0.74 %, +0.26 %); `python bench/hitch_and_loads.py` prints them. The
    asymmetric dampers' mean pull (−0.9 to −1.8 kN an axle in the simulator's truth) is
    taken off the bellows' loads
    (plausibility, the jacking); before, the same weighings read +2.6 % and +3.2 % heavy,
    and on the five rough drives +2.6 to +5.0 %."""
    weighed = []
    weigh = payload.weigh

    def recorded(*args):
        weighed.append(weigh(*args))
        return weighed[-1]

    monkeypatch.setattr(payload, "weigh", recorded)
    r = replay(simulated(name))
    truth = r.config["trailer"]["mass"]
    assert len(weighed) == 1 and weighed[0].mass / truth == pytest.approx(1.0, abs=0.015), weighed
    assert r.estimator.trailer_adoptions == 0
    end = weigh(*r.estimator.checks.measured_loads(), r.estimator.p.rigid)
    assert end.mass / truth == pytest.approx(1.0, abs=0.01), end


@pytest.mark.slow
def test_the_config_mode_keeps_the_mismatch_a_fault(simulated):
    r = replay(simulated("step_steer"), config=ROOT / "config" / "dlc.toml", trailer_load="config")
    assert r.estimator.trailer_adoptions == 0
    assert not np.any(r.state == State.VALID) and r.state[-1] == State.FAULT


@pytest.mark.slow
def test_replay_says_what_it_weighed(simulated, capsys):
    folder = simulated("step_steer")
    assert main(["replay", str(folder / "drive.log"), "--config", str(ROOT / "config" / "dlc.toml")]) == 0
    out = capsys.readouterr().out
    assert ("  trailer      weighed by its bellows at 1.01 s: 19550 kg, CoG 5.77 m behind the king pin,"
            " adopted\n") in out
    assert ("               the config's: 30000 kg, CoG 5.64 m behind the king pin"
            " (docs/model.md § 4)\n") in out
