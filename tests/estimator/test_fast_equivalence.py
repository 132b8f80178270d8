"""The scalar fast path against the straightforward numpy implementation of the same equations.

``Estimator`` runs each cycle in plain floats: the observer's square system solved by
closed-form elimination (``dynamics.SquareSystem``), the observers on it
(``observer.Square*``), the differentiator one signal at a time (``*_scalar`` steps),
the wheel loads without arrays. ``tyrewatch.estimator.reference`` keeps the same cycle
on numpy arrays (the dense 9 × 8 matrix, ``numpy.linalg.solve``, the vectorised
differentiator): the baseline these tests hold the fast path to.

Tolerances, and why:
- bit for bit where the fast path does the same floating-point operations in the same
  order: the differentiator's scalar steps and class, the scalar pieces of the wheel
  loads;
- relative 1e-12 (of the vector's largest entry) for one solve or product with the square
  system: elimination and LU with pivoting round differently, by a few ulps times the
  condition number (< 20 for the row-scaled system, docs/accuracy.md);
- relative 1e-9 of each output's peak over a replayed drive. The observers integrate
  those few-ulp differences every cycle, and sliding-mode switching amplifies them: the
  implicit schemes pick a branch (on the sliding set or not) by a comparison, and a
  difference of one ulp in the residual moves a row across that boundary in one
  implementation and not the other, after which the two states differ by up to the
  step's own rounding times its gain ratio. Measured on the bundled drives: at most
  2e-15 of the peak, so 1e-9 leaves six orders of magnitude for other platforms, BLAS and
  libm builds while staying 1e-4 N on a 100 kN force, far below any physical meaning. The
  state, stale bits, rollover level and which outputs are valid must be identical: a
  discrete gate flipping is a divergence, not rounding.
"""

from __future__ import annotations

import math
import tomllib

import can
import numpy as np
import pytest

from tyrewatch.estimator import dynamics as dyn
from tyrewatch.estimator.core import Estimator, EstimatorParams
from tyrewatch.estimator.differentiator import (
    SCHEMES,
    SuperTwistingDifferentiator,
    corrected_derivative,
    euler_step,
    euler_step_scalar,
    implicit_step,
    implicit_step_scalar,
    implicit_substeps_scalar,
    levant_gains,
    line_fit,
    line_fit_scalar,
)
from tyrewatch.estimator.observer import (
    SquareSuperTwistingObserver,
    SquareVariableGainSMO,
    SuperTwistingObserver,
    VariableGainSMO,
    row_scale,
    square_system,
)
from tyrewatch.estimator.reference import NumpySuperTwistingDifferentiator, ReferenceEstimator
from tyrewatch.estimator.vertical import AxleArrays, VerticalForces
from tyrewatch.replay import estimate_frames
from tyrewatch.resources import data_dir

DRIVE_RTOL = 1e-9  # of each output's peak over the drive (module docstring)
SOLVE_RTOL = 1e-12  # of the largest entry, one solve or product


@pytest.fixture(scope="module")
def cfg() -> dict:
    return tomllib.loads((data_dir("config") / "dlc.toml").read_text())


@pytest.fixture(scope="module")
def rigid(cfg) -> dyn.RigidParams:
    return dyn.RigidParams.from_config(cfg["tractor"], cfg["trailer"])


def _close(fast, dense, rtol=SOLVE_RTOL):
    dense = np.asarray(dense, dtype=float)
    np.testing.assert_allclose(fast, dense, rtol=0.0, atol=rtol * np.max(np.abs(dense)))


# --------------------------------------------------------------------------- square system
@pytest.mark.parametrize("w", [None, 0.0, 0.5, 1.0])
@pytest.mark.parametrize("trail", [0.0, 0.045])
def test_square_system_matches_the_dense_matrix(rigid, trail, w):
    """apply, solve and their transposes against ``square_rows`` of A(δ, θ) and
    numpy.linalg, over steering and articulation angles well beyond the manoeuvres' (±0.6
    and ±1.2 rad), for the masses' hitch-row weight (None), either x balance alone and
    half of each."""
    rng = np.random.default_rng(7)
    sq = dyn.SquareSystem(rigid, trail, w)
    assert sq.w == (dyn.hitch_x_weight(rigid) if w is None else w)
    for _ in range(200):
        delta, theta = rng.uniform(-0.6, 0.6), rng.uniform(-1.2, 1.2)
        A = dyn.system_matrix(delta, theta, rigid, trail)
        W = dyn.square_rows(A, sq.w)
        sq.set_angles(delta, theta)
        F, r = rng.normal(0.0, 3e4, 8), rng.normal(0.0, 3e4, 8)
        _close(sq.apply(F.tolist()), W @ F)
        _close(sq.solve(r.tolist()), np.linalg.solve(W, r))
        _close(sq.apply_transposed(r.tolist()), W.T @ r)
        _close(sq.solve_transposed(F.tolist()), np.linalg.solve(W.T, F))
        assert sq.tractor_x(F.tolist()) == pytest.approx(A[5] @ F, rel=0, abs=SOLVE_RTOL * np.abs(F).max())
        assert sq.trailer_x(F.tolist()) == pytest.approx(A[7] @ F, rel=0, abs=SOLVE_RTOL * np.abs(F).max())


def test_hitch_x_row_at_full_trailer_weight_is_equation_8(rigid):
    """w = 1: the square system is the one of equations 2, 3, 5, 1, 7, 4, 8, 9 (the
    trailer's x balance for Xh, as before 2026-12-25); w = 0: equation 6 instead."""
    A = dyn.system_matrix(0.1, -0.2, rigid, 0.045)
    np.testing.assert_array_equal(dyn.square_rows(A, 1.0), A[[1, 2, 4, 0, 6, 3, 7, 8]])
    np.testing.assert_array_equal(dyn.square_rows(A, 0.0), np.vstack([A[[1, 2, 4, 0, 6, 3]], -A[5], A[8]]))
    b = list(range(9))
    assert dyn.square_rhs(b, 1.0) == [1, 2, 4, 0, 6, 3, 7, 8]
    assert dyn.square_rhs(b, 0.25) == [1, 2, 4, 0, 6, 3, 0.25 * 7 - 0.75 * 5, 8]


# --------------------------------------------------------------------------- differentiator
def test_scalar_steps_equal_the_array_steps_bit_for_bit():
    rng = np.random.default_rng(11)
    n = 500
    xh, z, y = rng.normal(size=(3, n))
    y = y * rng.choice([1e-5, 1e-3, 1.0], n)  # inside and outside the sliding set
    h = rng.uniform(0.0005, 0.02, n)
    alpha, lam = levant_gains(rng.uniform(0.1, 100.0, n))
    ex, ez = euler_step(xh, z, y, h, alpha, lam)
    ix, iz, iss = implicit_step(xh, z, y, h, alpha, lam)
    cz = corrected_derivative(iz, iss, h, alpha)
    acc = np.abs(rng.normal(size=(5, n))) + np.array([[1.0], [0.0], [0.0], [0.0], [0.0]])
    acc[0] = rng.integers(1, 8, n)
    value, slope = line_fit(acc, h)
    for k in range(n):
        args = (float(xh[k]), float(z[k]), float(y[k]), float(h[k]), float(alpha[k]), float(lam[k]))
        assert euler_step_scalar(*args) == (ex[k], ez[k])
        sx, sz, ss = implicit_step_scalar(*args)
        assert (sx, sz, ss) == (ix[k], iz[k], iss[k])
        assert sz + 0.5 * args[3] * args[4] * ss == cz[k]
        assert line_fit_scalar(*acc[:, k].tolist(), float(h[k])) == (value[k], slope[k])


@pytest.mark.parametrize("m", [1, 2, 4])
def test_implicit_substeps_are_the_single_step_repeated(m):
    rng = np.random.default_rng(m)
    fractions = [j / m for j in range(1, m)]
    for _ in range(2000):
        xh, z, y0, y = (float(v) for v in rng.normal(size=4) * rng.choice([1e-4, 1e-2, 1.0], 4))
        h = float(rng.uniform(0.001, 0.02)) / m
        a, lam = (float(v) for v in levant_gains(float(rng.uniform(0.5, 50.0))))
        X, Z, S = xh, z, 0.0
        for f in fractions:
            X, Z, S = implicit_step_scalar(X, Z, y0 + f * (y - y0), h, a, lam)
        X, Z, S = implicit_step_scalar(X, Z, y, h, a, lam)
        assert implicit_substeps_scalar(xh, z, y0, y, fractions, h, a, lam) == (X, Z, S)


def _signal_history(rng: np.random.Generator, n: int = 1200) -> tuple[np.ndarray, np.ndarray]:
    """Rows of 5 samples (NaN = none) and the dt before each: the X1 rates (10 / 20 ms),
    dropped frames, a 0.3 s gap (> max_gap: a restart), jittered dt."""
    t = np.cumsum(rng.uniform(0.0095, 0.0105, n))
    x = np.column_stack([0.1 * np.sin(1.3 * t), 30 + np.sin(0.7 * t), 30.2 + np.sin(0.7 * t + 0.1),
                         0.08 * np.sin(1.3 * t - 0.4), 29.8 + np.cos(0.5 * t)])
    x += rng.normal(0.0, [0.002, 0.012, 0.012, 0.002, 0.008], x.shape)
    x[1::2, 1:3] = np.nan  # wheel speeds every other cycle
    x[1::2, 4] = np.nan
    x[rng.random(x.shape) < 0.05] = np.nan  # dropped frames
    x[400:430, 3] = np.nan  # a gap: restart
    return x, np.diff(t, prepend=0.0) + 0.01 * (np.arange(n) == 0)


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("substeps", [1, 4])
def test_differentiator_equals_its_numpy_version_bit_for_bit(scheme, substeps):
    """Same outputs, gate and innovations every cycle, from cold starts with and without
    ``reset(x0)``: the per-signal scalar recursion does the array version's operations."""
    rng = np.random.default_rng(5)
    x, dts = _signal_history(rng)
    sigma = [2.5, 40.0, 40.0, 1.5, 40.0]
    tol = [0.008, 0.08, 0.08, 0.008, 0.055]
    fast = SuperTwistingDifferentiator(5, sigma, scheme, substeps)
    ref = NumpySuperTwistingDifferentiator(5, sigma, scheme, substeps)
    for d in (fast, ref):
        d.reset(np.array([0.1, np.nan, 30.0, np.nan, np.nan]))
    for row, dt in zip(x, dts, strict=True):
        ef, df = fast.update(row, float(dt))
        er, dr = ref.update(row, float(dt))
        np.testing.assert_array_equal(ef, er)
        np.testing.assert_array_equal(df, dr)
        np.testing.assert_array_equal(fast.converged(tol), ref.converged(tol))
        assert fast.all_converged(tol) == bool(np.all(ref.converged(tol)))
        np.testing.assert_array_equal(fast.innovation, ref.innovation)
    assert np.all(fast.converged(tol)[[0, 1, 2, 4]])  # the gate was exercised open, too
    assert fast.update_list(x[-1].tolist(), 0.01) == pytest.approx(ref.update(x[-1], 0.01)[1].tolist(), abs=0)


# --------------------------------------------------------------------------- observers
def _observer_inputs(rigid: dyn.RigidParams, n: int = 400):
    """A smooth manoeuvre's (δ, θ, b) and the forces that produced b, with noise on b."""
    rng = np.random.default_rng(3)
    t = np.arange(n) * 0.01
    delta, theta = 0.05 * np.sin(2.0 * t), 0.1 * np.sin(2.0 * t - 0.5)
    forces = np.column_stack([np.full(n, -800.0), 6000 + 2000 * np.sin(t), np.full(n, -900.0),
                              9000 * np.sin(2 * t), 12000 * np.sin(2 * t - 0.2), 30000 * np.sin(2 * t - 0.4),
                              4000 + 1000 * np.cos(t), 20000 * np.sin(2 * t - 0.3)])
    out = []
    for k in range(n):
        A = dyn.system_matrix(delta[k], theta[k], rigid, 0.045)
        out.append((delta[k], theta[k], A @ forces[k] + rng.normal(0.0, 50.0, 9)))
    return out


@pytest.mark.parametrize(("dense", "square"),
                         [(SuperTwistingObserver, SquareSuperTwistingObserver),
                          (VariableGainSMO, SquareVariableGainSMO)], ids=["sta", "vgsmo"])
def test_square_observers_track_the_dense_ones(rigid, dense, square):
    """Same estimates and residuals over a manoeuvre from a cold start (100 kN off)."""
    scale = row_scale(rigid)
    ref = dense()
    fast = square([float(scale[k]) for k in dyn.SQUARE_ROWS])
    sq = dyn.SquareSystem(rigid, 0.045)
    est_f, est_r, res_f, res_r = [], [], [], []
    for delta, theta, b in _observer_inputs(rigid):
        A = dyn.system_matrix(delta, theta, rigid, 0.045)
        est_r.append(ref.update(*square_system(A, b, scale, sq.w), 0.01).copy())
        res_r.append(np.array(ref.residual))
        sq.set_angles(delta, theta)
        est_f.append(fast.update(sq, dyn.square_rhs(b.tolist(), sq.w), 0.01))
        res_f.append(fast.residual)
    _close(est_f, est_r, DRIVE_RTOL)
    _close(res_f, res_r, DRIVE_RTOL)


# --------------------------------------------------------------------------- wheel loads
@pytest.mark.parametrize("dampers", [True, False], ids=["dampers", "no-dampers"])
def test_wheel_loads_equal_the_array_step(cfg, dampers):
    """``VerticalForces.wheel_loads`` against ``step`` on the same bellow history, an
    axle gone stale (NaN) and a rough stretch (the damper term faded out) included;
    identical rollover levels. With the config's damper keys and without them."""
    if not dampers:
        cfg = {**cfg, "axle": [{k: v for k, v in a.items()
                                if k not in ("spring_rate", "damper_bump", "damper_rebound")}
                               for a in cfg["axle"]]}
    p = EstimatorParams.from_config(cfg)
    axles = AxleArrays.from_config(p.axles, p.rigid.rw, p.rigid.rwt)
    assert axles.has_damper is dampers
    a, b = VerticalForces(axles), VerticalForces(axles)
    rng = np.random.default_rng(2)
    t = 0.0
    faded = False
    for k in range(600):
        t += 0.01
        if k % 2 == 0:
            for axle_set, base in (((0, 1), 400e3), ((2, 3), 350e3), ((4,), 350e3)):
                if axle_set == (2, 3) and 300 <= k < 340:
                    continue  # TRLR_SUSP1 missing: those wheel loads go NaN
                swing = 150e3 * math.sin(0.02 * k)
                # 400-500: wheel hop in the pressures, the rough-road gate's fade
                noise = 12e3 if 400 <= k < 500 else 1.5e3
                press = [base + (swing if j % 2 else -swing) + rng.normal(0, noise)
                         for j in range(2 * len(axle_set))]
                a.on_bellows(t, axle_set, press)
                b.on_bellows(t, axle_set, press)
        forces = (rng.normal(0, 500), 40e3 * math.sin(0.02 * k), 0.05 * math.sin(0.02 * k),
                  30e3 * math.sin(0.02 * k), 60e3 * math.sin(0.02 * k), 0.1 * math.sin(0.02 * k), 16.0)
        fz, ltr, level = a.wheel_loads(t, *forces)
        ref = b.step(t, *forces)
        faded = faded or any(ref.rough)
        _close(np.nan_to_num(fz, nan=-1.0), np.nan_to_num(ref.fz, nan=-1.0))
        assert np.array_equal(np.isnan(fz), np.isnan(ref.fz))
        np.testing.assert_allclose(ltr, ref.ltr, rtol=0, atol=1e-14)
        assert level == ref.rollover
    assert faded  # the rough-road fade was exercised, not only the plain damper term


# --------------------------------------------------------------------------- a replayed drive
@pytest.fixture(scope="module")
def dlc_drive(simulated):
    folder = simulated("dlc")
    frames = list(can.LogReader(str(folder / "drive.log")))
    return frames, tomllib.loads((folder / "vehicle.toml").read_text())


@pytest.mark.parametrize("method", ["super_twisting", "smo", "kalman", "least_squares"])
def test_replayed_drive_matches_the_numpy_reference(dlc_drive, method):
    """Every cycle of the dlc drive: identical state, stale bits, rollover level and valid
    outputs; values within ``DRIVE_RTOL`` of each output's peak (module docstring)."""
    frames, cfg = dlc_drive
    params = EstimatorParams.from_config(cfg, method=method)
    fast = [e for _, e in estimate_frames(frames, Estimator(params))]
    ref = [e for _, e in estimate_frames(frames, ReferenceEstimator(params))]
    assert len(fast) == len(ref) > 2000
    assert [(e.state, e.stale, e.rollover) for e in fast] == [(e.state, e.stale, e.rollover) for e in ref]
    assert sum(e.state == 2 for e in fast) > 0.9 * len(fast)
    for name in ref[0].values:
        f = [e.values[name] for e in fast]
        r = [e.values[name] for e in ref]
        assert [v is None for v in f] == [v is None for v in r], name
        fv = np.array([np.nan if v is None else v for v in f])
        rv = np.array([np.nan if v is None else v for v in r])
        assert np.array_equal(np.isnan(fv), np.isnan(rv)), name
        peak = np.nanmax(np.abs(rv))
        assert np.nanmax(np.abs(fv - rv)) <= DRIVE_RTOL * peak, (name, np.nanmax(np.abs(fv - rv)), peak)
    for name in ref[0].diagnostics:
        fv = np.array([e.diagnostics[name] for e in fast])
        rv = np.array([e.diagnostics[name] for e in ref])
        np.testing.assert_allclose(fv, rv, rtol=0, atol=DRIVE_RTOL * np.nanmax(np.abs(rv)), err_msg=name)
