"""Vertical wheel loads, trailer split, LTR and rollover monitor (estimator/vertical.py).

Hand-computed cases for every equation, then the accuracy on the simulator: each bundled
scenario simulated once per module, the bellows sampled like the sensors (20 ms, 1.5 kPa,
0.1 kPa), the TRUE lateral forces (the observer is tested elsewhere), and the release
targets after t = 2 s: every wheel end within 5 % (max) and 2 % (RMS) of its static load.
The measuring code is bench/vertical_accuracy.py, the one that prints docs/vertical.md's
tables.
"""

from __future__ import annotations

import importlib.util
import math
import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tyrewatch.estimator import vertical as v
from tyrewatch.estimator.vertical import (
    P_ATM,
    AxleArrays,
    AxleGeometry,
    BellowPressureFilter,
    G,
    RolloverMonitor,
    axle_load_difference,
    axle_load_sum,
    damper_force_from_pressure_rate,
    front_axle_lateral_force,
    left_right,
    load_transfer_ratio,
    split_trailer_by_load,
    split_trailer_by_slip,
    split_trailer_equal,
    suspension_force,
    unit_load_transfer_ratios,
    wheel_vertical_forces,
)
from tyrewatch.resources import data_dir

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    path = ROOT / "bench" / "vertical_accuracy.py"
    spec = importlib.util.spec_from_file_location("vertical_accuracy", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _axle(name="front", unit="tractor", **kw) -> AxleGeometry:
    base = dict(position=1.0, mass=700.0, roll_inertia=300.0, track=2.0, spring_track=1.0,
                bellow_area=0.05, wheel_radius=0.5)
    base.update(kw)
    return AxleGeometry(name=name, unit=unit, **base)


def _five(**kw) -> AxleArrays:
    return AxleArrays([
        _axle("front", "tractor", position=1.2, **kw), _axle("rear", "tractor", position=-2.6, **kw),
        _axle("trailer1", "trailer", position=-1.0, **kw), _axle("trailer2", "trailer", position=-2.3, **kw),
        _axle("trailer3", "trailer", position=-3.6, **kw),
    ])


# ----------------------------------------------------------------------------- equations
def test_static_axle_carries_the_springs_and_half_its_weight_per_side():
    fs = 30_000.0
    total = axle_load_sum(fs, fs, 700.0)
    diff = axle_load_difference(fs, fs, 0.0, 1.025, 0.5, 0.5)
    fl, fr = left_right(total, diff)
    assert fl == pytest.approx(fs + 700.0 * G / 2)
    assert fr == pytest.approx(fs + 700.0 * G / 2)


def test_a_pure_roll_moment_moves_load_across_by_ls_over_l():
    """Bellows ±5 kN about 30 kN on a 1.0 m spring track, 2.0 m track: the tyres see
    ±5·(0.5/1.0) = ±2.5 kN, the axle's total is unchanged."""
    fl, fr = left_right(axle_load_sum(35e3, 25e3, 700.0),
                        axle_load_difference(35e3, 25e3, 0.0, 1.0, 0.5, 0.5))
    static = 30e3 + 700.0 * G / 2
    assert fl == pytest.approx(static + 2.5e3)
    assert fr == pytest.approx(static - 2.5e3)


def test_a_leftward_lateral_force_loads_the_right_wheel():
    """ISO: Fy = +10 kN (left turn) at r = 0.5 m below the roll centre, ℓ = 1 m: the right
    wheel gains r·Fy/(2ℓ) = 2.5 kN, the left loses it (the paper's eq. 17 sign would do
    the opposite)."""
    fl, fr = left_right(axle_load_sum(30e3, 30e3, 0.0), axle_load_difference(30e3, 30e3, 10e3, 1.0, 0.5, 0.5))
    assert fr - 30e3 == pytest.approx(2.5e3)
    assert fl - 30e3 == pytest.approx(-2.5e3)


def test_hop_and_roll_accelerations_enter_as_eqs_16_17_say():
    total = axle_load_sum(0.0, 0.0, 650.0, a_hop=2.0)
    assert total == pytest.approx(650.0 * (G + 2.0))
    diff = axle_load_difference(0.0, 0.0, 0.0, 1.02, 0.65, 0.5, roll_inertia=250.0, roll_acc=4.0)
    assert diff == pytest.approx(250.0 * 4.0 / 1.02)


def test_front_axle_lateral_force_in_tractor_axes():
    assert front_axle_lateral_force(1e3, 5e3, 0.0) == pytest.approx(5e3)
    assert front_axle_lateral_force(1e3, 5e3, math.pi / 2) == pytest.approx(1e3)
    d = 0.1  # a left steer tips a forward Fx to the left
    assert front_axle_lateral_force(1e3, 0.0, d) == pytest.approx(1e3 * math.sin(d))
    arr = front_axle_lateral_force(np.array([1e3]), np.array([5e3]), np.array([d]))
    assert arr[0] == pytest.approx(1e3 * math.sin(d) + 5e3 * math.cos(d))


def test_suspension_force_is_pressure_times_area():
    assert suspension_force(400e3, 0.09) == pytest.approx(36e3)


def test_the_matrix_form_equals_the_named_equations():
    axles = AxleArrays([
        _axle("front", "tractor", track=2.05, spring_track=1.0, bellow_area=0.05, mass=700.0),
        _axle("rear", "tractor", track=1.84, spring_track=1.2, bellow_area=0.09, mass=1100.0),
        *[_axle(f"trailer{i}", "trailer", track=2.04, spring_track=1.3, bellow_area=0.09, mass=650.0,
                roll_inertia=250.0) for i in (1, 2, 3)],
    ])
    rng = np.random.default_rng(3)
    fs = 3e4 + 5e3 * rng.standard_normal(10)
    fy = 2e4 * rng.standard_normal(5)
    hop = rng.standard_normal(5)
    roll = rng.standard_normal(5)
    fz = wheel_vertical_forces(axles, fs, fy, a_hop=hop, roll_acc=roll)
    for i, a in enumerate(axles.axles):
        total = axle_load_sum(fs[2 * i], fs[2 * i + 1], a.mass, hop[i])
        diff = axle_load_difference(fs[2 * i], fs[2 * i + 1], fy[i], a.track / 2, a.spring_track / 2,
                                    a.wheel_radius, a.roll_inertia, roll[i])
        assert fz[2 * i: 2 * i + 2] == pytest.approx(left_right(total, diff), rel=1e-12)
    # and it broadcasts over leading dimensions
    batch = wheel_vertical_forces(axles, np.stack([fs, fs]), np.stack([fy, -fy]))
    assert batch.shape == (2, 10)
    assert batch[0] == pytest.approx(wheel_vertical_forces(axles, fs, fy))


def test_ten_percent_more_lateral_force_moves_r_over_2l_of_it():
    axles = _five()
    fs = np.full(10, 3e4)
    fy = np.array([2e4, 1.5e4, 1e4, 1e4, 1e4])
    d = wheel_vertical_forces(axles, fs, 1.1 * fy) - wheel_vertical_forces(axles, fs, fy)
    expect = np.repeat(0.5 * 0.5 / 1.0 * 0.1 * fy, 2) * np.tile([-1.0, 1.0], 5)
    assert d == pytest.approx(expect)


# ----------------------------------------------------------------------------- damper
def test_damper_force_from_the_pressure_rate_of_a_polytropic_spring():
    """Compress a polytropic air spring at a known rate and check c·ċ is recovered from
    (p, ṗ) alone, at ride height and far from it (where the spring is much softer)."""
    area, k0, p0_gauge, n = 0.09, 9e5, 364e3, v.POLYTROPIC
    p0 = p0_gauge + P_ATM
    V0 = n * p0 * area**2 / k0
    c_bump, c_reb = 25e3, 50e3
    for c, cdot in ((0.0, 0.05), (0.0, -0.05), (-0.03, -0.08), (0.02, 0.1)):
        p = p0 * (V0 / (V0 - area * c)) ** n
        pdot = n * p * area * cdot / (V0 - area * c)
        f = damper_force_from_pressure_rate(pdot, p - P_ATM, p0_gauge, area, c_bump / k0, c_reb / k0)
        assert float(f) == pytest.approx((c_bump if cdot > 0 else c_reb) * cdot, rel=1e-9)


def test_damper_time_constants_from_an_axle_with_spring_and_damper_data():
    ax = SimpleNamespace(name="trailer1", unit="trailer", position=-2.0, mass=650.0, roll_inertia=250.0,
                         track=2.04, spring_track=1.3, bellow_area=0.09, brake_gain=20.0,
                         damper_bump=25e3, damper_rebound=50e3, spring_rate=9e5)
    g = AxleGeometry.from_axle(ax, wheel_radius=0.5)
    assert g.damper_time_constant == pytest.approx((25e3 / 9e5, 50e3 / 9e5))
    assert g.unit == "trailer"


def test_from_axle_takes_the_config_axle_tables():
    cfg = tomllib.loads((data_dir("config") / "dlc.toml").read_text())
    axles = [SimpleNamespace(**a) for a in cfg["axle"]]
    arr = AxleArrays.from_config(axles, cfg["tractor"]["wheel_radius"], cfg["trailer"]["wheel_radius"])
    assert [a.name for a in arr.axles] == list(v.AXLE_NAMES)
    assert arr.has_damper  # the bundled trucks give spring_rate and damper rates
    assert arr.axles[2].damper_time_constant == (2.5e4 / 9.0e5, 5.0e4 / 9.0e5)
    bare = [SimpleNamespace(**{k: x for k, x in a.items()
                               if k not in ("spring_rate", "damper_bump", "damper_rebound")})
            for a in cfg["axle"]]
    assert not AxleArrays.from_config(bare, 0.5, 0.5).has_damper  # without them: compensation off
    assert arr.area[0] == pytest.approx(cfg["axle"][0]["bellow_area"])
    with pytest.raises(ValueError):
        AxleArrays(arr.axles[:4])
    with pytest.raises(ValueError):
        AxleGeometry.from_axle(SimpleNamespace(**{**cfg["axle"][0], "unit": "dolly"}), 0.5)


# ----------------------------------------------------------------------------- split
def test_equal_and_load_splits():
    assert split_trailer_equal(3e4) == pytest.approx([1e4, 1e4, 1e4])
    assert split_trailer_by_load(3e4, [1.0, 1.0, 2.0]) == pytest.approx([7.5e3, 7.5e3, 1.5e4])
    assert split_trailer_by_load(3e4, [0.0, 0.0, 0.0]) == pytest.approx([1e4, 1e4, 1e4])


def test_slip_split_without_yaw_is_the_load_split():
    f = split_trailer_by_slip(3e4, [7e4, 7e4, 1.4e5], [-1.0, -2.3, -3.6], 0.0, 20.0)
    assert f == pytest.approx(split_trailer_by_load(3e4, [7e4, 7e4, 1.4e5]))


def test_slip_split_hand_computed():
    """Equal loads W at x = 0, −1.3, −2.6 m, r2/u = 0.01 1/m: x̄ = −1.3, the extra slip is
    ∓1.3·0.01 rad, so F = Fty/3 + 5.5·W·0.01·(x̄ − x) = Fty/3 + (−0.0715, 0, +0.0715)·W."""
    W = 7e4
    f = split_trailer_by_slip(3e4, [W, W, W], [0.0, -1.3, -2.6], 0.2, 20.0, cornering_coefficient=5.5)
    assert f == pytest.approx([1e4 - 0.0715 * W, 1e4, 1e4 + 0.0715 * W])
    assert f.sum() == pytest.approx(3e4)
    # turning left, the rear axle takes the most (it scrubs); turning right, the mirror
    g = split_trailer_by_slip(-3e4, [W, W, W], [0.0, -1.3, -2.6], -0.2, 20.0)
    assert g == pytest.approx(-f)


def test_slip_split_respects_friction_and_keeps_the_sum():
    W = 7e4
    f = split_trailer_by_slip(1e4, [W, W, W], [1.3, 0.0, -1.3], 0.5, 1.0)  # tight, slow turn
    assert np.all(np.abs(f) <= v.FRICTION_LIMIT * W + 1e-6)
    assert f.sum() == pytest.approx(1e4)
    assert f[2] > f[1] > f[0]
    # no speed, no yaw rate: just the load split; NaN loads: equal
    assert split_trailer_by_slip(3e4, [W, W, W], [1.3, 0.0, -1.3], 0.0, 0.0) == pytest.approx([1e4] * 3)
    assert split_trailer_by_slip(3e4, [math.nan] * 3, [1.3, 0.0, -1.3], 0.1, 10.0) == pytest.approx([1e4] * 3)


# ----------------------------------------------------------------------------- LTR
def test_load_transfer_ratio():
    assert load_transfer_ratio([10.0, 20.0], [30.0, 40.0]) == pytest.approx((70 - 30) / 100)
    assert load_transfer_ratio([0.0], [50.0]) == pytest.approx(1.0)
    assert math.isnan(load_transfer_ratio([0.0], [0.0]))
    axles = _five()
    fz = np.array([1.0, 3.0, 2.0, 2.0, 1.0, 1.0, 1.0, 1.0, 3.0, 5.0])
    ltr1, ltr2 = unit_load_transfer_ratios(axles, fz)
    assert ltr1 == pytest.approx((5 - 3) / 8)
    assert ltr2 == pytest.approx((7 - 5) / 12)


def test_trailer_ltr_does_not_depend_on_the_split():
    axles = _five()
    fs = np.full(10, 3e4) + np.tile([-2e3, 2e3], 5)
    a = wheel_vertical_forces(axles, fs, np.array([1e4, 1e4, 1e4, 1e4, 1e4]))
    b = wheel_vertical_forces(axles, fs, np.array([1e4, 1e4, 0.5e4, 1e4, 1.5e4]))
    assert unit_load_transfer_ratios(axles, a)[1] == pytest.approx(unit_load_transfer_ratios(axles, b)[1])


# ----------------------------------------------------------------------------- rollover
def test_monitor_levels_and_release():
    m = RolloverMonitor(caution=0.6, warning=0.8, release=0.05, hold=1.0)
    assert m.update(0.0, 0.1, 0.2) == 0
    assert m.update(0.1, 0.1, 0.62) == 1
    assert m.update(0.2, -0.85, 0.3) == 2  # |LTR| of either unit
    # back to 0.3: the warning and the caution both wait 1 s from the last time in their
    # band (t = 0.2 s), then both go
    assert m.update(0.3, 0.1, 0.3) == 2
    assert m.update(1.15, 0.1, 0.3) == 2
    assert m.update(1.21, 0.1, 0.3) == 0
    # missing LTRs change nothing
    assert m.update(1.4, None, math.nan) == 0


def test_monitor_does_not_toggle_on_a_signal_hovering_at_a_threshold():
    rng = np.random.default_rng(0)
    m = RolloverMonitor()
    t = np.arange(0.0, 10.0, 0.01)
    ltr = 0.6 + 0.02 * rng.standard_normal(t.size)  # straddles 0.6 hundreds of times
    ltr[t < 1.0] = 0.4
    levels = np.array([m.update(ti, li) for ti, li in zip(t, ltr, strict=True)])
    assert np.count_nonzero(np.diff(levels)) == 1  # switched on once, stayed on
    assert levels[-1] == 1
    # the same around the warning threshold
    m = RolloverMonitor()
    ltr = np.where(t < 1.0, 0.7, ltr + 0.2)  # caution first, then hovering at 0.8
    levels = np.array([m.update(ti, li) for ti, li in zip(t, ltr, strict=True)])
    assert levels[0] == 1 and levels[-1] == 2
    assert np.count_nonzero(np.diff(levels)) == 1


def test_monitor_warning_lasts_at_least_the_hold_time_then_steps_down():
    m = RolloverMonitor(hold=1.0)
    m.update(0.0, 0.82)  # a short spike
    levels = [m.update(t, 0.65) for t in np.arange(0.01, 3.0, 0.01)]
    assert levels[int(0.95 / 0.01)] == 2  # held
    assert levels[-1] == 1  # then caution, as 0.65 is still above 0.6 − 0.05
    with pytest.raises(ValueError):
        RolloverMonitor(caution=0.8, warning=0.6)


# ----------------------------------------------------------------------------- filter
def test_filter_constant_and_ramp():
    f = BellowPressureFilter()
    for k in range(100):
        f.update(0.02 * k, [0], [3e5, 2e5])
    p, dp, ride = f.evaluate(0.02 * 99 + 0.01)
    assert p[:2] == pytest.approx([3e5, 2e5])
    assert dp[:2] == pytest.approx([0.0, 0.0], abs=1e-6)
    assert ride[:2] == pytest.approx([2.5e5, 2.5e5])
    assert np.all(np.isnan(p[2:]))  # never heard of
    f = BellowPressureFilter()
    for k in range(200):
        t = 0.02 * k
        f.update(t, slice(2, 4), np.array([3e5 + 1e4 * t, 3e5 - 1e4 * t, 3e5, 3e5]))
    p, dp, _ = f.evaluate(t + 0.015)  # extrapolated to the estimator's cycle
    assert dp[4:6] == pytest.approx([1e4, -1e4], rel=1e-3)  # a pressure ramp is a curved stroke
    assert p[4] == pytest.approx(3e5 + 1e4 * (t + 0.015), rel=1e-6)
    assert math.isnan(f.evaluate(t + 0.5)[0][4])  # stale after max_gap


def test_filter_restarts_after_a_gap_and_ignores_nan():
    f = BellowPressureFilter()
    for k in range(20):
        f.update(0.02 * k, [1], [3e5, 3e5])
    f.update(1.0, [1], [2e5, 2e5])  # 0.62 s later: restart, no step into the rate
    p, dp, _ = f.evaluate(1.0)
    assert p[2:4] == pytest.approx([2e5, 2e5])
    assert dp[2:4] == pytest.approx([0.0, 0.0])
    f.update(1.02, [1], [math.nan, 2e5])
    assert f.evaluate(1.02)[0][2] == pytest.approx(2e5)


def test_roughness_separates_sensor_noise_from_wheel_hop():
    rng = np.random.default_rng(1)
    smooth, rough = BellowPressureFilter(), BellowPressureFilter()
    for k in range(200):
        t = 0.02 * k
        noise = 1.5e3 * rng.standard_normal(2)
        smooth.update(t, [2], 3.6e5 + noise)
        hop = 3e4 * math.sin(2 * math.pi * 11.0 * t + 0.3) * np.array([1.0, 0.8])
        rough.update(t, [2], 3.6e5 + hop + noise)
    assert smooth.roughness()[2] < 3e3
    assert rough.roughness()[2] > 10e3
    # and the estimator then drops the damper term on that axle and says so
    units = ("tractor", "tractor", "trailer", "trailer", "trailer")
    axles = AxleArrays([_axle(n, u, damper_time_constant=(0.03, 0.06))
                        for n, u in zip(v.AXLE_NAMES, units, strict=True)])
    est = v.VerticalForces(axles, filter_=rough)
    out = est.step(4.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert out.rough[2] and not out.rough[0]
    assert out.damper[4:6] == pytest.approx([0.0, 0.0])


# ----------------------------------------------------------------------------- the simulator
SCENARIOS = ("dlc", "brake_turn", "step_steer", "sine_sweep", "straight_rough")


@pytest.fixture(scope="module")
def bench():
    return _bench()


@pytest.fixture(scope="module")
def runs():
    """Each scenario simulated once per module, on first use."""
    from tyrewatch.sim.run import simulate
    from tyrewatch.sim.scenarios import SCENARIOS as ALL

    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = simulate(ALL[name])
        return cache[name]

    return get


@pytest.fixture(scope="module")
def results(bench, runs):
    """(inputs, estimator output) of each scenario with the slip split and damper term."""
    cache = {}

    def get(name, **kw):
        key = (name, tuple(sorted(kw.items())))
        if key not in cache:
            res = runs(name)
            inp = bench.true_inputs(res)
            cache[key] = (res, inp, bench.run_vertical(res, inputs=inp, **kw))
        return cache[key]

    return get


@pytest.mark.slow
@pytest.mark.parametrize("name", [
    *SCENARIOS[:-1],
    pytest.param("straight_rough", marks=pytest.mark.xfail(
        strict=True, reason="11-19 % RMS of static on every wheel: the axles' hop inertia at "
                            "10-12 Hz is not in the bellow pressure (docs/vertical.md)")),
])
def test_release_targets_on_the_simulator(name, bench, results):
    """Every wheel end after t = 2 s: max error ≤ 5 %, RMS ≤ 2 % of its static load.

    straight_rough does not meet it (docs/vertical.md: the wheel-hop inertia, Ma·z̈a at
    10-12 Hz, is not in the bellow pressure and cannot be recovered from 50 Hz samples).
    """
    res, inp, out = results(name)
    mx, rms = bench.errors(res, out["fz"], out["t"], inp["fz"])
    bad = [f"{w}: max {a:.2f} %, RMS {b:.2f} %" for w, a, b in zip(bench.WHEELS, mx, rms, strict=True)
           if a > 5.0 or b > 2.0]
    assert not bad, f"{name}: " + "; ".join(bad)


@pytest.mark.slow
@pytest.mark.parametrize("name", ("dlc", "brake_turn", "step_steer", "sine_sweep"))
def test_slip_split_beats_the_equal_split(name, bench, results):
    res, inp, slip = results(name)
    _, _, equal = results(name, split="equal")
    trailer = slice(4, 10)
    mx_s, rms_s = bench.errors(res, slip["fz"], slip["t"], inp["fz"])
    mx_e, rms_e = bench.errors(res, equal["fz"], equal["t"], inp["fz"])
    # the end axles are where the equal split errs (the middle axle gets ≈ its third)
    ends = [4, 5, 8, 9]
    assert rms_s[ends].max() < rms_e[ends].max()
    assert mx_s[trailer].max() <= mx_e[trailer].max() + 0.1


@pytest.mark.slow
def test_damper_compensation_helps_in_the_lane_change(bench, results):
    res, inp, with_damper = results("dlc")
    _, _, without = results("dlc", damper=False)
    mx_d, rms_d = bench.errors(res, with_damper["fz"], with_damper["t"], inp["fz"])
    mx_n, rms_n = bench.errors(res, without["fz"], without["t"], inp["fz"])
    assert mx_d.max() < 0.5 * mx_n.max()
    assert rms_d.max() < 0.5 * rms_n.max()


@pytest.mark.slow
def test_a_ten_percent_lateral_force_error_moves_fz_as_the_equation_says(bench, results, runs):
    """+10 % on every observer force changes each wheel load by exactly ∓(r/2ℓ)·ΔFy of its
    axle (ΔFy: the change in the axle's share, which for the trailer is 10 % of its load
    share of Fty; the yaw-rate part of the split does not scale)."""
    res, inp, base = results("dlc")
    _, _, more = results("dlc", fy_scale=1.1)
    axles = AxleArrays(bench.axle_geometry(res.truck))
    # re-derive the axle forces the estimator used to check the linear map exactly
    d_fz = more["fz"] - base["fz"]
    k = inp["t"] >= 2.0
    # ΔFz summed over an axle is zero (Fy only moves load across) ...
    assert np.max(np.abs(d_fz[k][:, 0::2] + d_fz[k][:, 1::2])) < 1e-6
    # ... and on the front/rear it is (r/2ℓ)·0.1·Fy exactly
    fy_front = front_axle_lateral_force(inp["fx_front"], inp["fy_front"], inp["delta"])
    for i, fy in ((0, fy_front), (1, inp["fy_rear"])):
        expect = 0.5 * axles.roll_centre[i] / axles.half_track[i] * 0.1 * fy
        assert d_fz[k][:, 2 * i + 1] == pytest.approx(expect[k], abs=1e-6)
    # trailer: the sum over its right wheels moves by (r/2ℓ)·0.1·Fty
    expect = 0.5 * axles.roll_centre[2] / axles.half_track[2] * 0.1 * inp["fy_trailer"]
    assert d_fz[k][:, 5::2].sum(1) == pytest.approx(expect[k], abs=1e-6)
    # how much that is: at most ≈ 0.1 · 0.5·0.5/1.02 · 0.3 g · load share ≈ 4 % of static
    static = res.truck.static_wheel_loads()
    assert np.max(np.abs(d_fz[k]) / static) < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("name", ("dlc", "brake_turn", "step_steer", "sine_sweep"))
def test_ltr_and_rollover_level_follow_the_truth(name, results):
    _, inp, out = results(name)
    k = inp["t"] >= 2.0
    true = np.column_stack((inp["ltr_tractor"], inp["ltr_trailer"]))
    assert np.max(np.abs(out["ltr"][k] - true[k])) < 0.05
    m = RolloverMonitor()
    levels = np.array([m.update(t, *row) for t, row in zip(inp["t"], true, strict=True)])
    assert np.mean(levels[k] != out["rollover"][k]) < 0.02
    if name == "dlc":  # trailer LTR peaks at 0.71: caution, never a warning
        assert out["rollover"].max() == 1
    if name == "sine_sweep":
        assert out["rollover"].max() == 0
