"""The estimator's equations and observers against hand-computed cases."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest

from tyrewatch.estimator import dynamics as dyn
from tyrewatch.estimator.observer import (
    SuperTwistingObserver,
    VariableGainSMO,
    least_squares,
    row_scale,
    square_system,
)
from tyrewatch.estimator.roll import RollEstimator, suspension_roll_moment
from tyrewatch.resources import data_dir


@pytest.fixture(scope="module")
def params() -> dyn.RigidParams:
    cfg = tomllib.loads((data_dir("config") / "dlc.toml").read_text())
    return dyn.RigidParams.from_config(cfg["tractor"], cfg["trailer"])


def _b(p, **kw):
    base = dict(r1_dot=0.0, r2_dot=0.0, wf_dot=0.0, wr_dot=0.0, wt_dot=0.0, torque_front=0.0,
                torque_rear=0.0, torque_trailer=0.0, ax1=0.0, ay1=0.0, axt=0.0, ayt=0.0,
                fz_tractor_front=0.0, fz_tractor_rear=0.0, fz_trailer=0.0, gear_ratio=1.0)
    base.update(kw)
    return dyn.right_hand_side(dyn.KnownTerms(**base), p)


def test_a_front_lateral_force_alone(params):
    """10 kN to the left on the front wheels, straight (δ = 0): the tractor turns left
    (eq. 1: +lf·Fy) and accelerates left (eq. 7: +Fy/M1); nothing else moves."""
    p = params
    uF = np.zeros(8)
    uF[3] = 10_000.0
    lhs = dyn.system_matrix(0.0, 0.0, p) @ uF
    b = _b(p, r1_dot=p.lf * 1e4 / p.iz1, ay1=1e4 / p.m1)
    np.testing.assert_allclose(lhs, b, atol=1e-6)


def test_aerodynamic_drag_by_hand(params):
    """D = ½ρ·CdA·u|u|: the bundled tractor's 4.0 m² at 20 m/s is ½ × 1.2 × 4.0 × 400 =
    960 N, against the motion when reversing."""
    assert params.drag1 == 4.0 and params.drag2 == 1.5
    assert dyn.aero_drag(4.0, 20.0) == pytest.approx(960.0)
    assert dyn.aero_drag(4.0, -20.0) == pytest.approx(-960.0)


def test_a_coasting_train_with_only_its_drag(params):
    """No tyre force and no hitch force at 20 m/s: each unit decelerates by its own drag
    (a = −D/M), and equations 6 and 8 close with every force zero; the list form of the
    right-hand side is the same numbers."""
    p = params
    d1, d2 = dyn.aero_drag(p.drag1, 20.0), dyn.aero_drag(p.drag2, 20.0)
    kw = dict(ax1=-d1 / p.m1, axt=-d2 / p.m2, speed_tractor=20.0, speed_trailer=20.0)
    b = _b(p, **kw)
    np.testing.assert_allclose(b, np.zeros(9), atol=1e-9)
    k = dyn.KnownTerms(**{**dict(r1_dot=0.0, r2_dot=0.0, wf_dot=0.0, wr_dot=0.0, wt_dot=0.0, torque_front=0.0,
                                 torque_rear=0.0, torque_trailer=0.0, ay1=0.0, ayt=0.0, fz_tractor_front=0.0,
                                 fz_tractor_rear=0.0, fz_trailer=0.0, gear_ratio=1.0), **kw})
    floats = dyn.right_hand_side_floats(p, k.r1_dot, k.r2_dot, k.wf_dot, k.wr_dot, k.wt_dot, k.torque_front,
                                        k.torque_rear, k.torque_trailer, k.ax1, k.ay1, k.axt, k.ayt,
                                        k.fz_tractor_front, k.fz_tractor_rear, k.fz_trailer, k.gear_ratio,
                                        0.0, 20.0, 20.0)
    assert floats == dyn.right_hand_side(k, p).tolist()
    # Without the drag in the model the same coasting train reads as a hitch force:
    # the trailer's x balance alone would give Xh = M2·axt − Ftx = −D2, the tractor's +D1.
    assert d1 == pytest.approx(960.0) and d2 == pytest.approx(360.0)


def test_a_stopped_wheel_feels_no_brake_torque_and_no_rolling_resistance(params):
    """A brake's torque is its capacity only while the wheel spins: tanh(ω/ω_h), 0 for a
    held wheel (its tyre force then ≈ 0 on level ground, not capacity / r), ± full
    capacity from ω ≈ 2 rad/s (1 m/s) in either direction, NaN (speed unknown): full."""
    assert dyn.spin(0.0) == 0.0
    assert dyn.spin(2.0) == pytest.approx(1.0, abs=1e-3) and dyn.spin(-2.0) == pytest.approx(-1.0, abs=1e-3)
    assert dyn.spin(dyn.HOLD_OMEGA) == pytest.approx(math.tanh(1.0))
    assert dyn.spin(math.nan) == 1.0
    p = params
    brake = (6000.0, 9000.0, 22000.0)  # N m, gain × pressure per group, the stop of stop_go
    held = dyn.wheel_torques(0.0, 1.0, *brake, p, (0.0, 0.0, 0.0))
    assert held == (0.0, 0.0, 0.0)
    b = _b(p, torque_front=held[0], torque_rear=held[1], torque_trailer=held[2], fz_tractor_front=6e4,
           fz_tractor_rear=1e5, fz_trailer=1.9e5, spin_front=0.0, spin_rear=0.0, spin_trailer=0.0)
    assert b[1] == b[2] == b[4] == 0.0  # the wheel rows: no longitudinal tyre force
    rolling = dyn.wheel_torques(0.0, 1.0, *brake, p)
    assert rolling == (-6000.0, -9000.0, -22000.0)


def test_hitch_x_weight_by_the_masses(params):
    """w = M1²/(M1² + M2²): 8 t before 30 t gives 64 / 964 = 0.0664, the tractor's x
    balance 93 % of the hitch's x row; equal masses would share it half and half."""
    assert dyn.hitch_x_weight(params) == pytest.approx(64.0 / 964.0)
    assert dyn.hitch_x_weight(dataclasses.replace(params, m2=params.m1)) == pytest.approx(0.5)


def test_iso_steering_sign(params):
    """ISO: δ > 0 steers left, so a braking force on steered wheels (Ffx < 0) pulls the
    tractor to the right: Ffx·sin δ < 0 in eq. 7. The paper's eqs. 1-3 have δ positive
    to the right (MODEL.md §1)."""
    a = dyn.system_matrix(0.1, 0.0, params)
    assert a[6, 0] == pytest.approx(math.sin(0.1))  # y_tractor row, Ffx column
    assert a[5, 3] == pytest.approx(-math.sin(0.1))  # x_tractor row, Ffy column
    assert a[0, 0] == pytest.approx(params.lf * math.sin(0.1))  # yaw row


def test_hitch_force_in_trailer_axes(params):
    """A pure pull of the tractor (Xh > 0) seen from a trailer articulated by θ:
    along its axis Xh·cos θ, across it −Xh·sin θ (eqs. 8-9), and a yaw moment
    −lft·Xh·sin θ (eq. 4)."""
    th = 0.2
    a = dyn.system_matrix(0.0, th, params)
    assert a[7, 6] == pytest.approx(math.cos(th))
    assert a[8, 6] == pytest.approx(-math.sin(th))
    assert a[3, 6] == pytest.approx(-params.lft * math.sin(th))


def test_exact_yaw_equals_the_papers_only_without_hitch_acceleration(params):
    """The paper's hitch-moment form equals the CoG form plus lh × (the y equation); so
    the two agree exactly when the hitch point does not accelerate sideways."""
    p = params
    rng = np.random.default_rng(3)
    uF = rng.normal(0.0, 1e4, 8)
    delta = 0.05
    a = dyn.system_matrix(delta, 0.0, p)
    row, inertia = dyn.paper_hitch_yaw_row(delta, p)
    ay1 = (a[6] @ uF) / p.m1
    r1_dot = (a[0] @ uF) / p.iz1
    # Exact hitch form: I1cog·ṙ1 = (lf+lh)(...) − (lr−lh)Fry − M1·lh·ay1 (MODEL.md §1).
    assert row @ uF == pytest.approx(p.iz1 * r1_dot + p.m1 * p.lh * ay1, rel=1e-9)
    # The paper's form reads ṙ1 off (I1cog + M1·lh²)·ṙ1: right only if ay1 = lh·ṙ1,
    # i.e. zero lateral acceleration at the hitch (a_hitch = ay1 − lh·ṙ1).
    paper_r1_dot = (row @ uF) / inertia
    assert (paper_r1_dot - r1_dot) * inertia == pytest.approx(p.m1 * p.lh * (ay1 - p.lh * r1_dot), rel=1e-6)


def test_wheel_rows_include_rolling_resistance_and_driveline(params):
    p = params
    # Drive axle: Ir = Iw + Ie·(ig·i0)²; the rolling-resistance moment f·Fz·r.
    b = _b(p, torque_rear=1000.0, wr_dot=2.0, fz_tractor_rear=1e5, gear_ratio=2.0)
    i_rear = p.i_rear + p.i_driveline * (2.0 * p.final_drive) ** 2
    assert b[2] == pytest.approx(1000.0 - i_rear * 2.0 - p.rr1 * 1e5 * p.rw)
    tf, tr, tt = dyn.wheel_torques(50.0, 2.0, 300.0, 400.0, 500.0, p)
    assert tr == pytest.approx(0.5 * p.engine_reference_torque * 2.0 * p.final_drive * p.efficiency - 400.0)
    assert (tf, tt) == (-300.0, -500.0)


def test_tridem_scrub_moment_opposes_the_yaw():
    x = np.array([1.31, 0.0, -1.31])
    m = dyn.tridem_scrub_moment(0.1, 16.7, x, 2.1e5, 6.0)
    # −C·Σx²·r/u with C = 6·70 kN per axle.
    assert m == pytest.approx(-6.0 * 7e4 * 2 * 1.31**2 * 0.1 / 16.7)
    assert dyn.tridem_scrub_moment(-0.1, 16.7, x, 2.1e5, 6.0) == pytest.approx(-m)
    assert dyn.tridem_scrub_moment(0.1, 0.5, x, 2.1e5, 6.0) == 0.0  # standing still


def test_accelerometer_correction_recovers_the_cog_acceleration():
    """Steady left turn, body rolled 3°, sensor 0.4 m ahead of the CoG: it reads
    a_y + g·sin φ (and −r²·x along x); the correction undoes both."""
    r, ay, phi = 0.15, 2.5, math.radians(3.0)
    sensor = (0.4, 0.0, 0.85)
    f_x = -(r * r) * 0.4
    f_y = ay + dyn.G * math.sin(phi)
    ax, ay_est = dyn.cog_acceleration(f_x, f_y, r, 0.0, phi, 0.0, sensor, 1.0)
    assert ax == pytest.approx(0.0, abs=1e-12)
    assert ay_est == pytest.approx(ay)


def _random_system(params, seed=0):
    rng = np.random.default_rng(seed)
    A = dyn.system_matrix(0.04, -0.05, params)
    truth = rng.normal(0.0, 2e4, 8)
    return A, A @ truth, truth


@pytest.mark.parametrize("observer", [VariableGainSMO(), SuperTwistingObserver()], ids=["vgsmo", "sta"])
def test_observer_converges_from_a_wrong_start_and_stops_chattering(params, observer):
    A, b, truth = _random_system(params)
    W, y = square_system(A, b, row_scale(params), dyn.hitch_x_weight(params))
    observer.reset(truth + 1e5)  # every force 100 kN off
    est = []
    for _ in range(150):
        est.append(observer.update(W, y, 0.01).copy())
    est = np.array(est)
    err = np.abs(est - truth).max(axis=1)
    # Within 1 % of the 100 kN start error after 1 s, and quiet after that.
    assert err[100] < 1000.0, err[100]
    assert np.ptp(est[120:], axis=0).max() < 50.0


def test_least_squares_solves_the_consistent_system(params):
    A, b, truth = _random_system(params, seed=1)
    x, cond = least_squares(A, b, row_scale(params))
    np.testing.assert_allclose(x, truth, atol=1e-6)
    assert 1.0 < cond < 100.0


def test_roll_moment_and_learned_gradient():
    # Right bellows 100 kPa above the left, 0.09 m², 0.65 m half spring track, 3 axles.
    m = suspension_roll_moment([400, 500] * 3, [0.65] * 3, [0.09] * 3)
    assert m == pytest.approx(3 * 0.65 * 0.09 * 100e3)
    # A steady turn where the body truly rolls by γ = 0.25 rad/g: the estimator starts
    # from its 0.16 prior and learns the true gradient from the kinematics (u·r).
    est = RollEstimator(0.16)
    gamma, u, r = 0.25, 15.0, 0.15
    ay = u * r
    fy = ay * (1 + gamma)
    for _ in range(3000):
        est.update(2.0e5 * fy, fy, u, r, 0.0, 0.01)
    assert est.gradient == pytest.approx(gamma, rel=0.02)
    assert est.update(2.0e5 * fy, fy, u, r, 0.0, 0.01) == pytest.approx(fy - ay, rel=0.02)


def test_estimator_params_from_the_config_loader_equal_those_from_plain_toml():
    """The daemon passes tyrewatch.config.Config; tests and benches pass tomllib dicts."""
    from tyrewatch.config import load_config
    from tyrewatch.estimator.core import EstimatorParams

    path = data_dir("config") / "step_steer.toml"
    via_loader = EstimatorParams.from_config(load_config(path))
    via_dict = EstimatorParams.from_config(tomllib.loads(path.read_text()))
    assert via_loader == via_dict
    assert [a.name for a in via_loader.axles] == ["front", "rear", "trailer1", "trailer2", "trailer3"]
