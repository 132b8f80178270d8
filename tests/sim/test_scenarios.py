"""Every bundled scenario, simulated whole: it does what its name says, and nothing
unphysical happens on the way (no wheel lifts off, the driver keeps to the path)."""

from __future__ import annotations

import numpy as np
import pytest

from tyrewatch.sim.output import AXLE_NAMES, read_truth_csv
from tyrewatch.sim.road import estimate_gd_n0, gd_n0
from tyrewatch.sim.scenarios import SCENARIOS
from tyrewatch.sim.vehicle import G, default_truck

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module", params=sorted(SCENARIOS))
def run(request, simulated):
    name = request.param
    return name, read_truth_csv(simulated(name) / "truth.csv")


def _wheel_loads(truth: dict[str, np.ndarray]) -> np.ndarray:
    return np.column_stack([truth[f"fz_{a}_{s}"] for a in AXLE_NAMES for s in ("left", "right")])


def test_no_wheel_lifts_off(run):
    name, truth = run
    static = default_truck(SCENARIOS[name].payload).static_wheel_loads()
    rel = _wheel_loads(truth) / static
    if SCENARIOS[name].road_class is not None:
        # On the B/C road the axles' 10-12 Hz hop swings a tyre's load by up to ±80 %
        # (step_steer_rough's inner rear wheel touches 2 % of static for a sample): no
        # lift-off, and the margin below on the load averaged over two hop periods.
        assert rel.min() > 0.0, (name, rel.min())
        rel = np.column_stack([np.convolve(rel[:, j], np.ones(20) / 20, mode="valid") for j in range(10)])
    # A margin of 10 % of the static load: the manoeuvres are demanding, not rollovers.
    assert rel.min() > 0.10, (name, rel.min())
    assert np.abs(truth["ltr_trailer"]).max() < 0.9


def test_starts_from_steady_straight_driving(run):
    name, truth = run
    first = slice(0, 100)  # the first second
    v0 = SCENARIOS[name].speed_kmh / 3.6
    assert np.allclose(truth["speed"][first], v0, atol=0.05)
    # On the rough road the uneven tracks rock the truck a little in roll and yaw, and
    # axle roll scrubs the tyres sideways (r·dφ/dt at the contact patch).
    rough = SCENARIOS[name].road_class is not None
    assert np.abs(truth["yaw_rate_tractor"][first]).max() < (0.01 if rough else 2e-3)
    assert np.abs(truth["fy_front"][first]).max() < (3000.0 if rough else 300.0)


@pytest.mark.parametrize("name", [n for n, s in SCENARIOS.items() if s.path is not None])
def test_driver_keeps_to_the_path(simulated, name):
    truth = read_truth_csv(simulated(name) / "truth.csv")
    assert np.abs(truth["path_error"]).max() < 1.5


def test_scenario_does_what_it_says(run):
    name, truth = run
    ay = truth["ay_tractor"]
    # A manoeuvre on the rough road must still be that manoeuvre: the same figures.
    name = name.removesuffix("_rough") if name != "straight_rough" else name
    if name == "dlc":
        assert 0.25 * G < np.abs(ay).max() < 0.36 * G
        # Left, then back: the lateral offset returns to the start lane.
        assert abs(truth["y"][-1]) < 0.5 and truth["y"].max() > 3.0
    elif name == "brake_turn":
        t = np.arange(len(ay)) * 0.01
        curve = (t > 8) & (t < 11.5)
        assert 0.12 * G < ay[curve].mean() < 0.25 * G  # a steady left curve before braking
        braking = (t > 12.5) & (t < 14.5)
        assert 2.0 < -truth["ax_tractor"][braking].mean() < 3.0
        assert abs(truth["speed"][-1] * 3.6 - 30.0) < 1.5
        assert truth["wheel_torque_trailer"][braking].mean() < -1000.0
    elif name == "step_steer":
        steady = slice(-500, None)
        assert 0.2 * G < ay[steady].mean() < 0.35 * G
        assert ay[steady].std() < 0.02 * G
        assert abs(truth["speed"][-1] * 3.6 - 70.0) < 1.0
    elif name == "sine_sweep":
        sw = truth["steer_wheel_angle"]
        crossings = np.flatnonzero(np.diff(np.sign(sw[200:])) != 0)
        periods = np.diff(crossings) * 0.02  # two crossings a cycle
        # Starts near 0.1 Hz (the first cycle is stretched to > 4 s), ends near 1.5 Hz.
        assert periods[0] > 4.0 and periods[-4:].mean() < 0.8
        # A heavy truck's yaw response falls off with frequency: less lateral
        # acceleration in the last seconds (1.3-1.5 Hz) than around 0.3 Hz.
        t = np.arange(len(ay)) * 0.01
        assert np.abs(ay[(t > 23) & (t < 26)]).max() < np.abs(ay[(t > 6) & (t < 12)]).max()
    elif name == "straight_rough":
        fz = _wheel_loads(truth)
        dlc = fz.std(0) / fz.mean(0)  # dynamic load coefficient of each wheel end
        assert np.all(dlc > 0.02) and np.all(dlc < 0.25), dlc
        assert np.abs(ay).max() < 0.05 * G


@pytest.mark.parametrize("name", [n for n, s in SCENARIOS.items() if s.road_class is None])
def test_smooth_road_manoeuvres_have_little_vertical_noise(simulated, name):
    truth = read_truth_csv(simulated(name) / "truth.csv")
    first = slice(0, 100)
    fz = _wheel_loads(truth)[first]
    assert np.all(fz.std(0) / fz.mean(0) < 0.002)


def test_rough_road_is_of_the_requested_class():
    from tyrewatch.sim.road import iso8608_profile

    road = iso8608_profile(2000.0, "B/C", seed=1, track=2.05)
    gd = estimate_gd_n0(road.left, road.dx)
    assert gd_n0("B") < gd < gd_n0("C")
