"""The super-twisting differentiator (step 1): exactness, cold start, NaN handling,
the default scheme against explicit Euler, and no chattering blow-up.

Figures and margins come from bench/bench_differentiator.py (docs/differentiator.md).
One short simulation (dlc, 6.6 s, ~4 s) is shared by the simulator-based tests.
"""

from __future__ import annotations

import numpy as np
import pytest

from tyrewatch.estimator.differentiator import (
    DEFAULT_SCHEME,
    DEFAULT_SUBSTEPS,
    GATE_TOL_X1,
    RESET_X1,
    SCHEMES,
    SIGMA_X1,
    SuperTwistingDifferentiator,
    implicit_step,
    levant_gains,
)

CYCLE = 0.010  # s, the estimator's


def _run(d: SuperTwistingDifferentiator, samples: np.ndarray, dt: float) -> np.ndarray:
    """Derivative outputs for rows of samples fed at ``dt``."""
    return np.array([d.update(row, dt)[1].copy() for row in samples])


# --------------------------------------------------------------------------- exactness
@pytest.mark.parametrize("scheme", SCHEMES)
def test_parabola(scheme):
    """x = ½at² + bt with |a| < α, 10 ms samples, plain cold start z = 0 (reached in
    b/(α − a) = 1 s), checked after 1.5 s.

    implicit_corrected is exact (e = 0 and the half-step lag removed), implicit has
    exactly the backward difference's lag a·h/2, explicit Euler chatters within
    2·α·h (one z increment either side), all by the derivations in the module."""
    h, a, b = 0.01, 0.8, 0.3
    t = np.arange(0.0, 3.0, h)
    x = (0.5 * a * t**2 + b * t)[:, None]
    d = SuperTwistingDifferentiator(1, 1.0, scheme, 1, init_time=0.0)
    d.reset(x[0])
    err = _run(d, x[1:], h)[:, 0] - (a * t[1:] + b)
    late = err[t[1:] > 1.5]
    alpha = 1.1
    if scheme == "implicit_corrected":
        assert np.abs(late).max() < 1e-9
    elif scheme == "implicit":
        assert np.allclose(late, -a * h / 2, atol=1e-9)
    else:
        assert np.abs(late).max() <= 2 * alpha * h


@pytest.mark.parametrize("scheme", ["implicit", "implicit_corrected"])
def test_parabola_with_substeps_lags_half_a_sample(scheme):
    """With m = 4 sub-steps the samples are joined by straight lines, whose slope at a
    sample is the backward difference: both implicit variants then lag by about a·h/2
    (measured: a constant 0.97 and 1.00 × a·h/2)."""
    h, a, b = 0.01, 0.8, 0.3
    t = np.arange(0.0, 3.0, h)
    x = (0.5 * a * t**2 + b * t)[:, None]
    d = SuperTwistingDifferentiator(1, 1.0, scheme, 4, init_time=0.0)
    d.reset(x[0])
    err = _run(d, x[1:], h)[:, 0] - (a * t[1:] + b)
    assert np.allclose(err[t[1:] > 1.5], -a * h / 2, rtol=0.05)


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("substeps", [1, 4])
def test_sine_with_known_sigma(scheme, substeps):
    """x = A sin ωt, σ = Aω² exactly, noise-free 10 ms samples, α = 1.1σ: after the
    first second the derivative error stays within a multiple of α·h. Measured maxima
    (in α·h): euler 2.02 (m=1) and 3.63 (m=4, its zero-order hold); implicit 0.45 and
    0.37; implicit_corrected 0.009 (m=1: a sine is locally a parabola, on which it is
    exact) and 0.38 (m=4: the linear interpolation between samples lags by h/2 again).
    Bounds: about 10 % above those."""
    h, A, w = 0.01, 0.5, 3.0
    sigma = A * w * w
    t = np.arange(0.0, 4.0, h)
    x = (A * np.sin(w * t))[:, None]
    d = SuperTwistingDifferentiator(1, sigma, scheme, substeps)
    d.reset(x[0])
    err = _run(d, x[1:], h)[:, 0] - A * w * np.cos(w * t[1:])
    bound = {("euler", 1): 2.2, ("euler", 4): 4.0, ("implicit", 1): 0.5, ("implicit", 4): 0.42,
             ("implicit_corrected", 1): 0.01, ("implicit_corrected", 4): 0.42}[scheme, substeps]
    bound *= 1.1 * sigma * h
    assert np.abs(err[t[1:] > 1.0]).max() <= bound


def test_implicit_step_solves_the_implicit_equations():
    """The closed form satisfies x̂⁺ = x̂ + h z⁺ + hλ|e⁺|^½ s, z⁺ = z + hα s, s ∈ Sgn(e⁺)."""
    rng = np.random.default_rng(3)
    xh, z, y = rng.normal(size=(3, 200))
    h = rng.uniform(0.001, 0.05, 200)
    alpha, lam = levant_gains(rng.uniform(0.1, 100.0, 200))
    y = y * rng.choice([1e-4, 1e-2, 1.0], 200)  # inside and outside the sliding set
    xn, zn, s = implicit_step(xh, z, y, h, alpha, lam)
    e = y - xn
    assert np.allclose(zn, z + h * alpha * s)
    assert np.allclose(xn, xh + h * zn + h * lam * np.sqrt(np.abs(e)) * s, atol=1e-12)
    assert np.all(np.abs(s) <= 1.0 + 1e-12)
    assert np.all((e == 0) | (s == np.sign(e)))


# --------------------------------------------------------------------------- NaN, gaps
def test_nan_means_no_sample_and_never_enters_the_state():
    d = SuperTwistingDifferentiator(2, [1.0, 10.0])
    d.reset(np.array([0.0, np.nan]))
    est, der = d.update(np.array([0.01, np.nan]), CYCLE)
    assert np.isfinite(est[0]) and np.isnan(est[1]) and np.isnan(der[1])  # never sampled yet
    assert not d.converged(1.0)[1]
    slope = 0.5
    for k in range(2, 200):  # signal 1 only every other cycle, signal 0 drops out now and then
        x0 = slope * k * CYCLE if k % 7 else np.nan
        x1 = 2.0 - slope * k * CYCLE if k % 2 == 0 else np.nan
        est, der = d.update(np.array([x0, x1]), CYCLE)
        assert np.all(np.isfinite(est)) and np.all(np.isfinite(der))
    assert der == pytest.approx([slope, -slope], abs=0.02)
    # Between samples the estimate is predicted (x̂ + τ z), the derivative held.
    before = d.derivative.copy()
    e1 = d.update(np.array([np.nan, np.nan]), CYCLE)[0]
    e2 = d.update(np.array([np.nan, np.nan]), CYCLE)[0]
    assert np.allclose(e2 - e1, before * CYCLE) and np.allclose(d.derivative, before)


def test_a_long_gap_restarts_the_signal_and_closes_the_gate():
    d = SuperTwistingDifferentiator(1, 1.0)
    d.reset(np.array([0.0]))
    for k in range(1, 50):
        d.update(np.array([0.1 * k * CYCLE]), CYCLE)
    assert d.converged(0.01)[0]
    for _ in range(30):  # 0.3 s silent > max_gap
        d.update(np.array([np.nan]), CYCLE)
    d.update(np.array([0.5]), CYCLE)
    assert not d.converged(0.01)[0]
    assert np.isfinite(d.derivative[0])


def _garbage_then_ramp(reset_error: float) -> tuple[SuperTwistingDifferentiator, list[float]]:
    """A wheel speed (rad/s, 20 ms samples) on a ramp of 2 rad/s², 0.3 s of garbage
    (0-140 rad/s, what a 250 km/h field holds), then the ramp again: the derivative
    error of each sample after the garbage."""
    d = SuperTwistingDifferentiator(1, SIGMA_X1[1], reset_error=reset_error)
    rng = np.random.default_rng(1)
    t, errors = 0.0, []
    for k in range(300):
        t += 0.02
        garbage = 100 <= k < 115
        y = rng.uniform(0.0, 140.0) if garbage else 20.0 + 2.0 * t
        d.update(np.array([y]), 0.02)
        if k >= 115:
            errors.append(abs(d.derivative[0] - 2.0))
    return d, errors


def test_a_jump_no_vehicle_makes_restarts_the_signal():
    """Stepped through, garbage drives z to hundreds of rad/s², which the super-twisting
    unwinds at only α = 44 rad/s² per second; restarted on it (``RESET_X1``: a priori
    errors over 2 rad/s on a wheel), the signal is right again after its 60 ms line fit."""
    d, errors = _garbage_then_ramp(RESET_X1[1])
    assert d.restarts >= 10
    first_good = next(k for k, e in enumerate(errors) if e < 0.5)
    assert first_good <= 5 and max(errors[5:]) < 0.5  # within 0.1 s, and stays
    assert d.converged(GATE_TOL_X1[1:2])[0]
    d, errors = _garbage_then_ramp(np.inf)  # without: seconds
    assert d.restarts == 0
    assert max(errors[50:]) > 2.0  # still wrong a second after the garbage


def test_the_reset_threshold_is_far_above_a_braked_wheel():
    """A 5 rad/s² brake application stepped in within 20 ms (the σ the wheel gains are
    made for) is no restart."""
    d = SuperTwistingDifferentiator(1, SIGMA_X1[1], reset_error=RESET_X1[1])
    t, v = 0.0, 30.0
    for k in range(200):
        t += 0.02
        v -= (5.0 if k >= 100 else 0.0) * 0.02
        d.update(np.array([v]), 0.02)
    assert d.restarts == 0


def test_bad_arguments():
    with pytest.raises(ValueError):
        SuperTwistingDifferentiator(2, 1.0, "rk4")
    with pytest.raises(ValueError):
        SuperTwistingDifferentiator(2, -1.0)
    with pytest.raises(ValueError):
        SuperTwistingDifferentiator(2, 1.0, reset_error=0.0)
    d = SuperTwistingDifferentiator(2, 1.0)
    with pytest.raises(ValueError):
        d.update(np.zeros(2), 0.0)
    with pytest.raises(ValueError):
        d.update(np.zeros(3), CYCLE)


# --------------------------------------------------------------------------- no blow-up
@pytest.mark.parametrize("sigma", [1e3, 1e5])
def test_no_chattering_blow_up_at_20ms_with_large_sigma(sigma):
    """Wheel-speed-like samples (20 ms, 0.012 rad/s noise) with σ far too large: the
    default scheme's error is bounded by the plain backward difference's (√2·noise/h,
    0.85 rad/s²) whatever σ, where explicit Euler's grows with h·α."""
    rng = np.random.default_rng(0)
    h, sd = 0.020, 0.0118
    t = np.arange(0.0, 4.0, h)
    x = (30.0 + 2.0 * np.sin(2.0 * t) + rng.normal(0.0, sd, t.size))[:, None]
    truth = 4.0 * np.cos(2.0 * t[1:])
    fd_noise = np.sqrt(2.0) * sd / h
    out = {}
    for scheme in (DEFAULT_SCHEME, "euler"):
        d = SuperTwistingDifferentiator(1, sigma, scheme, DEFAULT_SUBSTEPS if scheme != "euler" else 1)
        d.reset(x[0])
        der = _run(d, x[1:], h)[:, 0]
        assert np.all(np.isfinite(der))
        out[scheme] = np.sqrt(np.mean((der - truth)[t[1:] > 0.5] ** 2))
    assert out[DEFAULT_SCHEME] <= 1.1 * fd_noise
    assert out["euler"] > 10 * fd_noise  # what the default avoids


# --------------------------------------------------------------------------- simulator
WHEEL_R = 0.5


def _sample(res, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cycle times, samples per cycle (NaN = none), true Ẋ1 at the cycle times): the
    sensors of INTERFACE.md as bench/bench_differentiator.py builds them (rates, phase,
    ±0.5 ms stamp jitter, noise, bias, J1939 quantisation), binned by a 100 Hz cycle."""
    rng = np.random.default_rng([seed, 1])
    dt = 0.001
    om, r = res["omega"], res["r"]
    n = r.shape[0]
    X = np.column_stack([r[:, 0], om[:, 0:2].mean(1), om[:, 2:4].mean(1), r[:, 1], om[:, 4:8].mean(1)])
    xdot = np.gradient(X, dt, axis=0)
    xdot[:, 0], xdot[:, 3] = res["rdot"][:, 0], res["rdot"][:, 1]

    def frames(period):
        ts = rng.uniform(0.0, period) + period * np.arange(int(n * dt / period))
        ts = ts[ts < (n - 1) * dt]
        return np.rint(ts / dt).astype(int), ts + 0.3e-3 + rng.uniform(-0.5e-3, 0.5e-3, ts.size)

    def yaw(v):
        return np.rint((v + rng.normal(0, 0.001) + rng.normal(0, 0.002, v.size) + 3.92) * 8192) / 8192 - 3.92

    def wheels(w):
        kmh = np.rint((w * WHEEL_R * 3.6 + rng.normal(0, 0.03, w.shape)) * 256) / 256
        return kmh / 3.6 / WHEEL_R

    groups = []
    for col, unit in ((0, 0), (3, 1)):
        i, st = frames(0.010)
        groups.append(((col,), st, yaw(r[i, unit])[:, None]))
    i, st = frames(0.020)
    w = wheels(om[i, 0:4])
    groups.append(((1, 2), st, np.column_stack([w[:, :2].mean(1), w[:, 2:].mean(1)])))
    i, st = frames(0.020)
    groups.append(((4,), st, wheels(om[i, 4:8]).mean(1)[:, None]))
    t = rng.uniform(0.0, CYCLE) + CYCLE * np.arange(int(n * dt / CYCLE) - 1)
    x = np.full((t.size, 5), np.nan)
    for cols, st, vals in groups:
        k = np.searchsorted(t, st)
        ok = k < t.size
        for j, c in enumerate(cols):
            x[k[ok], c] = vals[ok, j]
    return t, x, xdot[np.minimum(np.rint(t / dt).astype(int), n - 1)]


@pytest.fixture(scope="module")
def dlc():
    from tyrewatch.sim.run import simulate
    from tyrewatch.sim.scenarios import SCENARIOS

    return _sample(simulate(SCENARIOS["dlc"], duration=6.6))


def _errors(x, xdot, make, start=0, stop=None):
    d = make()
    stop = x.shape[0] if stop is None else stop
    est = np.empty((stop - start, 5))
    gate = np.zeros((stop - start, 5), dtype=bool)
    for j, k in enumerate(range(start, stop)):
        est[j] = d.update(x[k], CYCLE)[1]
        gate[j] = d.converged(GATE_TOL_X1)
    return est - xdot[start:stop], gate


def _default():
    return SuperTwistingDifferentiator(5, SIGMA_X1)


def test_cold_start_converges_within_100ms(dlc):
    """Release target: from a cold start the derivative error is within noise in
    ≤ 100 ms, at the real sample rates. Cold starts at the instants of largest |ẋ| (the
    largest step-like initial error z = 0 can meet: up to 0.42 rad/s² yaw), and for
    the wheel speeds with a −5 rad/s² ramp (braking at 2.5 m/s²) added to the samples
    from the start on. "Within noise": |error| ≤ 3× the steady RMS of a differentiator
    running all along, or no worse than that differentiator's own error + 1 RMS (its
    excursions beyond 3× RMS are not a cold-start effect). Measured here: 20-60 ms, the
    worst 90 ms (trailer yaw rate at 4.6 s); the bench's 90 starts per signal: ≤ 100 ms."""
    t, x, xdot = dlc
    warm, _ = _errors(x, xdot, _default)
    rms = np.sqrt(np.mean(warm[50:] ** 2, axis=0))
    w = 45  # cycles watched after each start (the run's end allows no more)
    starts = {i: [] for i in range(5)}
    for i in (0, 3):
        a = np.abs(xdot[:, i]).copy()
        a[:100], a[-w - 1:] = -1.0, -1.0
        for _ in range(3):
            k = int(np.argmax(a))
            starts[i].append(k)
            a[max(0, k - 100):k + 100] = -1.0
    for k0 in (150, 300, 450):
        for i in (1, 2, 4):
            starts[i].append(k0)
    ramp = -5.0
    for i, ks in starts.items():
        for k0 in ks:
            xs, truth, wref = x.copy(), xdot.copy(), warm.copy()
            if i in (1, 2, 4):  # braking from k0 on: the warm reference run as well
                tt = np.clip(t - t[k0], 0.0, None)
                xs[:, i] += ramp * tt
                truth[:, i] += np.where(t >= t[k0], ramp, 0.0)
                wref, _ = _errors(xs, truth, _default)
            err, gate = _errors(xs, truth, _default, k0, k0 + w)
            e, we = np.abs(err[:, i]), np.abs(wref[k0:k0 + w, i])
            ok = (e <= 3 * rms[i]) | (e <= we + rms[i])
            bad = np.flatnonzero(~ok)
            t_conv = 0.0 if bad.size == 0 else (bad[-1] + 2) * CYCLE
            assert t_conv <= 0.100, (i, t[k0], t_conv)
            # The validity gate opens once the signal has 5 samples (4 innovations):
            # measured 40 ms for the yaw rates, 90 ms for the wheels (20 ms samples).
            opened = np.flatnonzero(gate[:, i])
            assert opened.size and opened[0] * CYCLE <= (0.06 if i in (0, 3) else 0.12)
            assert gate[-10:, i].all()


def test_default_beats_explicit_euler_on_jittered_quantised_data(dlc):
    """RMS derivative error after 0.5 s, default scheme ÷ explicit Euler (m = 1), same
    σ, same samples. On this 6.6 s dlc the ratios over sampling seeds 0-4 are 0.80-0.87
    (r1), 0.53-0.59 (ωf), 0.51-0.58 (ωr), 0.84-0.88 (r2), 0.48-0.53 (ωt); seed 0, used
    here, gives [0.80, 0.59, 0.57, 0.86, 0.51]. The yaw rates gain least: at their small
    σ explicit Euler's chattering, h·α ≤ 0.03 rad/s², is comparable with the gyro noise's
    own effect. Asserted: the worst seed's ratio + 0.05, the margin covering the
    seed-to-seed spread (±0.03) with room, so that a default which loses its edge over
    the baseline on any signal fails, while sampling noise alone does not."""
    _, x, xdot = dlc
    base, _ = _errors(x, xdot, lambda: SuperTwistingDifferentiator(5, SIGMA_X1, "euler", 1))
    new, _ = _errors(x, xdot, _default)
    ratio = np.sqrt(np.mean(new[50:] ** 2, axis=0) / np.mean(base[50:] ** 2, axis=0))
    assert np.all(ratio <= np.array([0.87, 0.59, 0.58, 0.88, 0.53]) + 0.05), ratio
    assert np.mean(ratio) <= 0.75, ratio
