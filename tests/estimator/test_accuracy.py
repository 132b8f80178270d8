"""Release targets of the estimator on every bundled scenario (simulate → replay → truth).

Targets (issue "estimator core"), after 2 s, with the simulator's noise, quantisation
and jitter; they are asserted as written, not loosened:
- lateral forces fy_front, fy_rear, fy_trailer, fy_hitch: RMS error ≤ 10 % of the peak
  (on the straight rough road, where the lateral forces are a few hundred newtons of
  noise around zero and the peak is no scale: ≤ 1 % of the unit's weight);
- longitudinal forces: RMS ≤ 15 % of the peak, or ≤ 1 % of the unit's weight when the
  peak is small (the unit: tractor for fx_front/fx_rear, trailer for fx_trailer and for
  fx_hitch, the force that moves the trailer: Xh ≈ M2·a_x);
- vertical force of every wheel end: max ≤ 5 %, RMS ≤ 2 % of its static load.
Where a target is not met yet, the case is an expected failure (strict: it turns red
the day it passes, so the mark cannot outlive the problem) with the measured figure.
"""

from __future__ import annotations

import numpy as np
import pytest

from tyrewatch.evaluate import WHEELS, Run, replay, rms, summary
from tyrewatch.sim.scenarios import SCENARIOS

pytestmark = pytest.mark.slow

G = 9.81
LATERAL = ("fy_front", "fy_rear", "fy_trailer", "fy_hitch")
UNIT = {"fx_front": "tractor", "fx_rear": "tractor", "fx_trailer": "trailer", "fx_hitch": "trailer",
        "fy_front": "tractor", "fy_rear": "tractor", "fy_trailer": "trailer", "fy_hitch": "trailer"}

# Known misses, measured (see docs/accuracy.md): on the rough road the axles' 10 Hz roll
# scrubs the tyres sideways (r·φ̇ at the contact patch, ±1.5 kN at the front), faster
# than an estimate built on 10-20 ms samples follows, and the bodies' bounce and pitch
# shake the accelerometers.
# (The hitch's longitudinal force missed on three of the rough road's drives, 2.0-3.6 kN
# RMS, while it came from the trailer's x balance alone, whose accelerometer the bodies'
# pitch and bounce shake, times 20-30 t; from the blend of both units' x balances with
# the drag in them it is 1.0-1.4 kN there: ``test_hitch_x_row_beats_the_trailer_x_balance``.)
KNOWN = {
    ("straight_rough", "fy_rear"): "RMS 925 N vs 785 N (1 % of the tractor's weight)",
    ("sine_sweep_rough", "fy_hitch"): "RMS 10.8 % of the peak vs 10 %",
}

_runs: dict[str, Run] = {}


@pytest.fixture
def runs(simulated):
    def get(name: str) -> Run:
        if name not in _runs:
            _runs[name] = replay(simulated(name))
        return _runs[name]
    return get


def _cases(forces):
    for name in sorted(SCENARIOS):
        for force in forces:
            known = KNOWN.get((name, force))
            marks = [pytest.mark.xfail(strict=True, reason=known)] if known else []
            yield pytest.param(name, force, marks=marks, id=f"{name}-{force}")


@pytest.mark.parametrize(("name", "force"), list(_cases(LATERAL)))
def test_lateral_force_target(runs, name, force):
    r = runs(name)
    if name == "straight_rough":
        assert rms(r.errors(force)) < 0.01 * r.config[UNIT[force]]["mass"] * G
    else:
        assert summary(r)[force][0] <= 10.0, summary(r)[force]


@pytest.mark.parametrize(("name", "force"), list(_cases(("fx_front", "fx_rear", "fx_trailer", "fx_hitch"))))
def test_longitudinal_force_target(runs, name, force):
    r = runs(name)
    weight = r.config[UNIT[force]]["mass"] * G
    assert summary(r)[force][0] <= 15.0 or rms(r.errors(force)) <= 0.01 * weight, (
        summary(r)[force], rms(r.errors(force)), 0.01 * weight)


@pytest.mark.parametrize("name", [
    pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=(
        "on the B/C road 6-18 % RMS of static (straight_rough 11-18 %, the manoeuvres' worst "
        "wheel 5.9-11.6 %): the axles' wheel-hop inertia at 10-12 Hz is not in the bellow "
        "pressure (docs/vertical.md)"))) if SCENARIOS[n].road_class else n
    for n in sorted(SCENARIOS)])
def test_vertical_force_target(runs, name):
    """The whole estimator, as replay runs it (observer lateral forces, sampled bellows,
    the damper term from the config's [[axle]] damper keys): every wheel end's vertical
    force after 2 s within 5 % (max) and 2 % (RMS) of its static load."""
    r = runs(name)
    assert r.config["axle"][0].get("spring_rate"), "the bundled trucks give their dampers"
    s = summary(r)
    bad = [f"{w}: RMS {s['fz_' + w][0]:.2f} %, max {s['fz_' + w][1]:.2f} %" for w in WHEELS
           if s["fz_" + w][0] > 2.0 or s["fz_" + w][1] > 5.0]
    assert not bad, "; ".join(bad)


@pytest.mark.parametrize("name", ["dlc", "step_steer_rough", "sine_sweep_rough"])
def test_hitch_x_row_beats_the_trailer_x_balance(runs, simulated, tmp_path, name):
    """Xh from the two x balances blended by the masses, with each unit's drag
    (dynamics.SQUARE_ROWS), against the trailer's x balance alone without the drag (the
    estimator before 2026-12-25): at most 70 % of its RMS error, measured 30-62 % (dlc
    1.34 → 0.40 kN, step_steer_rough 2.02 → 1.25, sine_sweep_rough 3.65 → 1.26); 70 %
    leaves the worst of them a margin for another seed's noise, and a blend or a drag
    that did nothing would be 100 %."""
    folder = simulated(name)
    text = (folder / "vehicle.toml").read_text()
    assert text.count("drag_area = ") == 2
    bare = tmp_path / "no_drag.toml"
    bare.write_text("".join(line for line in text.splitlines(keepends=True)
                            if not line.startswith("drag_area")))
    new, old = runs(name), replay(folder, config=bare, hitch_x_weight=1.0)
    assert rms(new.errors("fx_hitch")) <= 0.7 * rms(old.errors("fx_hitch"))
    # The lateral forces do not pay for it (Xh enters their rows only through sin θ).
    for force in LATERAL:
        assert summary(new)[force][0] <= summary(old)[force][0] + 0.3, force


def test_valid_after_convergence_on_another_rough_road(simulated):
    """The sweep on another seed's B/C road (the accelerometers shaken harder): the
    x balance gate (the tractor's then, the train's since 2026-12-25) held its 10 % limit
    for 0.1 s twice, fault-free, before it took the rough road into account
    (core.Estimator._plausible)."""
    r = replay(simulated("sine_sweep_rough", "--seed", "1"))
    first_valid = int(np.argmax(r.state == 2))
    assert first_valid * 0.01 < 0.5
    assert np.all(r.state[first_valid:] == 2)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_valid_after_convergence(runs, name):
    r = runs(name)
    # Valid within the first half second and from then on: no input is missing in the
    # bundled recordings, and none is wrong (on the rough road the wheel-speed and bellow
    # checks found the hop's slip and pressure swings erratic, and the estimate went to
    # fault, until they took the road into account).
    first_valid = int(np.argmax(r.state == 2))
    assert first_valid * 0.01 < 0.5
    assert np.all(r.state[first_valid:] == 2)
    assert r.state[0] in (0, 1)
