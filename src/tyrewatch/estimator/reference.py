"""The estimator's per-cycle math as a straightforward numpy implementation: the baseline.

``ReferenceEstimator`` is ``Estimator`` as it was written first: each cycle builds the
9 × 8 system A(δ, θ)·uF = b as numpy arrays, takes the observer's square system by
fancy indexing and solves it with ``numpy.linalg.solve``, and steps the five signals of
the differentiator as arrays (``NumpySuperTwistingDifferentiator``) with the vectorised
step functions of ``differentiator``. Same equations, same order of the steps, same
constructor and ``handle`` / ``step`` interface as ``Estimator``.

What it is for: ``bench/bench_estimator.py`` times it in the same run as ``Estimator``
(the cost target is stated against it), and ``tests/estimator/test_fast_equivalence.py``
replays a drive through both and asserts the fast path agrees with it. It is not used
by the daemon. The parts that were already scalar Python (the input mapping, roll,
accelerometer bias, the bellow filter's update, the validity state machine) are shared
with ``Estimator``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from tyrewatch.estimator import dynamics as dyn
from tyrewatch.estimator import validity
from tyrewatch.estimator.core import (
    _BELLOWS,
    DIFF_TAU,
    VELOCITIES,
    AccelBias,
    Estimate,
    EstimatorParams,
    State,
    _zero_nan,
)
from tyrewatch.estimator.differentiator import (
    DEFAULT_INIT_TIME,
    DEFAULT_SCHEME,
    DEFAULT_SUBSTEPS,
    GATE_TOL_X1,
    K_ALPHA,
    K_LAMBDA,
    SCHEMES,
    SIGMA_X1,
    corrected_derivative,
    euler_step,
    implicit_step,
    levant_gains,
    line_fit,
)
from tyrewatch.estimator.filters import FilteredDifference
from tyrewatch.estimator.inputs import GROUPS, InputMap, InputState
from tyrewatch.estimator.observer import (
    RandomWalkKalman,
    SuperTwistingObserver,
    VariableGainSMO,
    least_squares,
    row_scale,
    square_system,
)
from tyrewatch.estimator.roll import RollEstimator, suspension_roll_moment
from tyrewatch.estimator.vertical import AxleArrays, RolloverMonitor, VerticalForces
from tyrewatch.names import OUTPUT_NAMES


# --------------------------------------------------------------------------- step 1 on arrays
class NumpySuperTwistingDifferentiator:
    """``SuperTwistingDifferentiator`` on arrays: all n signals stepped at once with the
    vectorised step functions (``implicit_step`` …), as it was written first.

    Call :meth:`update` once per estimator cycle with the newest sample of each signal,
    NaN where no new sample has arrived since the last call, and the time ``dt`` since
    the last call. Each signal steps its own clock: a NaN only adds ``dt`` to the time
    since that signal's last sample, and the next sample is processed as one step (or
    ``substeps`` steps) over the whole interval. Between samples the estimate is
    predicted (x̂ + τ z for the implicit schemes; the explicit scheme's state is already
    its one-step prediction) and the derivative held. NaN never enters the state.

    Cold start. The super-twisting z can move by at most α per second, so from z = 0
    it needs at least |ẋ|/α to reach ẋ: 150 ms for a yaw acceleration of 0.42 rad/s²
    at σ = 2.5. Rather than raise σ (and the noise, which grows as √σ) for the sake of
    the first 100 ms, the samples of the first ``init_time`` after a (re)start are
    fitted with a least-squares line (growing window, ``line_fit``) whose value and
    slope are the output and then the super-twisting's initial state. With
    ``init_time`` = 0 the differentiator starts from z = 0 (the plain super-twisting
    cold start).

    Parameters
    ----------
    n:
        Number of signals.
    sigma:
        Per signal (or one for all), the bound on |ẍ| the gains are made for (Levant's
        C, the paper's σᵢ): α = k_alpha·σ, λ = k_lambda·√σ. Where |ẍ| has no useful
        bound (wheel speeds under braking) a tuning; ``SIGMA_X1`` for X1.
    scheme:
        One of :data:`SCHEMES`.
    substeps:
        Steps per interval between two samples of a signal.
    k_alpha, k_lambda:
        Gain factors (Levant 2003: 1.1 and 1.5).
    init_time:
        s, length of the least-squares start (see above).
    max_gap:
        s; a signal silent for longer than this restarts from its next sample, like a
        cold start, and counts as not converged until its gate window has refilled.
    gate_samples:
        Samples in the window :meth:`converged` looks at.
    """

    def __init__(self, n: int, sigma: np.ndarray | float, scheme: str = DEFAULT_SCHEME,
                 substeps: int = DEFAULT_SUBSTEPS, *, k_alpha: float = K_ALPHA,
                 k_lambda: float = K_LAMBDA, init_time: float = DEFAULT_INIT_TIME,
                 max_gap: float = 0.2, gate_samples: int = 4):
        if n < 1:
            raise ValueError("n must be >= 1")
        if scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r}; one of {SCHEMES}")
        if substeps < 1:
            raise ValueError("substeps must be >= 1")
        if gate_samples < 1:
            raise ValueError("gate_samples must be >= 1")
        self.n = n
        self.sigma = np.broadcast_to(np.asarray(sigma, dtype=float), (n,)).copy()
        self.alpha, self.lam = levant_gains(self.sigma, k_alpha, k_lambda)
        self.scheme = scheme
        self.substeps = int(substeps)
        self.init_time = float(init_time)
        self.max_gap = float(max_gap)
        self.gate_samples = int(gate_samples)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, x0: np.ndarray | None = None) -> None:
        """Cold start: forget everything. With ``x0`` its finite entries are taken as
        those signals' first samples (x̂ = x0, z = 0, and x0 opens the least-squares
        start); signals left NaN start from their first sample."""
        n = self.n
        self._xh = np.zeros(n)  # x̂ at the signal's last sample (euler: its prediction)
        self._z = np.zeros(n)  # z, the derivative state
        self._dz = np.zeros(n)  # the derivative output
        self._last_y = np.zeros(n)  # last sample (for the interpolated sub-steps)
        self._age = np.zeros(n)  # s since the signal's last sample
        self._since = np.zeros(n)  # s since the signal's (re)start
        self._init = np.zeros(n, dtype=bool)
        self._count = np.zeros(n, dtype=int)  # samples since (re)start, the first included
        self._acc = np.zeros((5, n))  # line-fit sums (n, Σt, Σt², Σy, Σty) of the start
        self._innov = np.full((self.gate_samples, n), np.inf)  # a-priori error², per column a ring
        self._pos = np.zeros(n, dtype=int)  # next ring slot of each signal
        self._cols = np.arange(n)
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            self._start(np.isfinite(x0), x0)

    def _start(self, which: np.ndarray, y: np.ndarray) -> None:
        """(Re)start the signals ``which`` at their sample ``y`` (z is kept)."""
        self._xh[which] = y[which]
        self._last_y[which] = y[which]
        self._age[which] = 0.0
        self._since[which] = 0.0
        self._init |= which
        self._count[which] = 1
        self._acc[:, which] = 0.0
        self._acc[0, which] = 1.0
        self._acc[3, which] = y[which]
        self._innov[:, which] = np.inf

    # ------------------------------------------------------------------ update
    def update(self, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance by ``dt`` (s, > 0) and take the new samples ``x`` (NaN = none).

        Returns (estimate of x now, estimate of ẋ), both of shape (n,). A signal that
        has never had a sample returns NaN in both (and is not :meth:`converged`)."""
        if not dt > 0:
            raise ValueError("dt must be > 0")
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n,):
            raise ValueError(f"x must have shape ({self.n},)")
        self._age += dt
        self._since += dt
        new = np.isfinite(x)
        start = new & ~(self._init & (self._age <= self.max_gap))
        if np.count_nonzero(start):
            self._start(start, x)
            new &= ~start
        if np.count_nonzero(new):
            y = np.where(new, x, self._last_y)
            fit = new & (self._since <= self.init_time + 1e-9)
            if np.count_nonzero(fit):
                self._fit(fit, y)
                new &= ~fit
            if np.count_nonzero(new):
                self._step(new, y)
        return self.estimate, self.derivative

    def _fit(self, idx: np.ndarray, y: np.ndarray) -> None:
        """A sample of the least-squares start: refit, take the line's value and slope."""
        t, tau = self._since, self._age
        innov = y - self._xh - (0.0 if self.scheme == "euler" else tau * self._z)
        acc = self._acc + np.stack([np.ones_like(t), t, t * t, y, t * y])
        self._acc = np.where(idx, acc, self._acc)
        value, slope = line_fit(self._acc, t)
        if self.scheme == "euler":  # its state is its prediction for the next sample
            value = value + tau * slope
        self._xh = np.where(idx, value, self._xh)
        self._z = np.where(idx, slope, self._z)
        self._dz = np.where(idx, slope, self._dz)
        self._done(idx, y, innov)

    def _step(self, idx: np.ndarray, y: np.ndarray) -> None:
        """A sample of the super-twisting proper: ``substeps`` steps of the scheme.
        Computed on all n signals (y = last sample where ``idx`` is False, all finite)
        and kept where ``idx`` is True: cheaper than gathering at n = 5."""
        tau = np.where(idx, self._age, 1.0)
        xh, z, a, lam = self._xh, self._z, self.alpha, self.lam
        m = self.substeps
        h = tau / m
        if self.scheme == "euler":
            innov = y - xh
            for _ in range(m):
                xh, z = euler_step(xh, z, y, h, a, lam)
            dz = z
        else:
            innov = y - xh - tau * z
            y0 = self._last_y
            s = z
            for j in range(1, m + 1):
                target = y if j == m else y0 + (j / m) * (y - y0)
                xh, z, s = implicit_step(xh, z, target, h, a, lam)
            dz = corrected_derivative(z, s, h, a) if self.scheme == "implicit_corrected" else z
        self._xh = np.where(idx, xh, self._xh)
        self._z = np.where(idx, z, self._z)
        self._dz = np.where(idx, dz, self._dz)
        self._done(idx, y, innov)

    def _done(self, idx: np.ndarray, y: np.ndarray, innov: np.ndarray) -> None:
        self._last_y = np.where(idx, y, self._last_y)
        self._age = np.where(idx, 0.0, self._age)
        self._count += idx
        flat = self._pos * self.n + self._cols
        self._innov.flat[flat] = np.where(idx, innov * innov, self._innov.flat[flat])
        self._pos = np.where(idx, (self._pos + 1) % self.gate_samples, self._pos)

    # ------------------------------------------------------------------ outputs
    @property
    def estimate(self) -> np.ndarray:
        """x̂ now: NaN for signals that never had a sample."""
        out = self._xh if self.scheme == "euler" else self._xh + self._age * self._z
        return np.where(self._init, out, np.nan)

    @property
    def derivative(self) -> np.ndarray:
        """The derivative estimate ż ≈ ẋ: NaN for signals that never had a sample."""
        return np.where(self._init, self._dz, np.nan)

    @property
    def innovation(self) -> np.ndarray:
        """|a-priori prediction error| y − x̂⁻ of each signal's last sample (x units)."""
        return np.sqrt(self._innov.flat[((self._pos - 1) % self.gate_samples) * self.n + self._cols])

    def converged(self, tol: np.ndarray | float) -> np.ndarray:
        """Per signal: at least ``gate_samples`` samples since the (re)start, and the RMS
        of the a-priori prediction errors y − x̂⁻ of the last ``gate_samples`` samples
        within ``tol`` (x units).

        While z is still off by Δ the prediction misses each sample by about
        (Δ/λ)² + Δτ; once the differentiator slides it misses by little more than the
        noise (1.2-2.2× its standard deviation in the benchmark). ``tol`` ≈ 3× that
        converged RMS is the intended use: ``GATE_TOL_X1`` for X1 (docs/differentiator.md,
        section 5)."""
        tol = np.broadcast_to(np.asarray(tol, dtype=float), (self.n,))
        ok = self._init & (self._count >= self.gate_samples)
        return ok & (np.sqrt(np.mean(self._innov, axis=0)) <= tol)


# --------------------------------------------------------------------------- the cycle
class ReferenceEstimator:
    """``Estimator`` as it was before the scalar fast path: the same equations, per-cycle
    numpy arrays throughout (the 9 × 8 matrix, ``numpy.linalg.solve``, the vectorised
    differentiator). Same constructor, ``handle`` and ``step``."""

    def __init__(self, p: EstimatorParams,
                 differentiator: Callable[[int], Any] | None = None):
        self.p = p
        rp = p.rigid
        self.inputs = InputState()
        self.map = InputMap(rp.rw, rp.rwt, tuple(a.brake_gain for a in p.axles))
        if differentiator is None:
            # Step 1 is the robust exact differentiator; the explicit-inversion peer keeps
            # the filtered finite difference it is defined with (MODEL.md §5).
            differentiator = ((lambda n: FilteredDifference(n, tau=DIFF_TAU)) if p.method == "least_squares"
                              else (lambda n: NumpySuperTwistingDifferentiator(n, SIGMA_X1)))
        self.diff = differentiator(5)
        self._last_used = np.full(5, -math.inf)
        self.scale = row_scale(rp)
        self.hitch_weight = dyn.hitch_x_weight(rp, p.hitch_x_weight)
        if p.method == "super_twisting":
            self.observer: Any = SuperTwistingObserver()
        elif p.method == "smo":
            self.observer = VariableGainSMO()
        elif p.method == "kalman":
            self.observer = RandomWalkKalman()
        elif p.method == "least_squares":
            self.observer = VariableGainSMO()  # unused: its residual stays zero
        else:
            raise ValueError(f"unknown method {p.method!r}")
        tractor_axles = [a for a in p.axles if a.unit == 0]
        trailer_axles = [a for a in p.axles if a.unit == 1]
        self._roll = (RollEstimator(p.roll_gradient), RollEstimator(p.roll_gradient))
        self._axle_sets = (tractor_axles, trailer_axles)
        self._theta = 0.0
        self.validity = validity.Validity()
        self._residual_lp = np.zeros(8)
        self._converged = False
        self._implausible_since: float | None = None
        self._rollover_level = 0
        # Step 3: the ten wheel loads from the bellows (slip-based trailer split; the
        # damper term on the axles whose config gives spring_rate and damper rates).
        self.vertical = VerticalForces(AxleArrays.from_config(p.axles, rp.rw, rp.rwt),
                                       split="slip", monitor=RolloverMonitor(),
                                       cornering_coefficient=p.cornering_coefficient)
        self._bias_1 = AccelBias()
        self._trailer_x = np.array([a.position for a in p.axles if a.unit == 1])
        self._bias_t = AccelBias()
        self.t: float | None = None
        self.state = State.STARTING
        self.condition = math.nan

    # ------------------------------------------------------------------ inputs
    def handle(self, t: float, group: str, values: Mapping[str, float]) -> None:
        """One decoded input group (its DBC name) received at ``t``."""
        if group in GROUPS or group == "CCVS1":
            self.map.update(self.inputs, group, t, values)
        bellows = _BELLOWS.get(group)
        if bellows is not None:
            axles, names = bellows
            self.vertical.on_bellows(t, axles, [values.get(n, math.nan) * 1000.0 for n in names])

    # ------------------------------------------------------------------ one cycle
    def step(self, t: float) -> Estimate:
        p, rp, st = self.p, self.p.rigid, self.inputs
        dt = 1.0 / p.rate_hz if self.t is None else max(t - self.t, 1e-4)
        # Cycle times are epoch seconds, good to ~0.2 µs as floats: a nominal step comes
        # out as 0.0099999904 s. Snapped, the step no longer depends on where the run
        # starts, so a live run and the replay of its log agree bit for bit.
        if abs(dt - 1.0 / p.rate_hz) < 1e-6:
            dt = 1.0 / p.rate_hz
        self.t = t
        get = st.get

        # Step 1: derivatives of the five measured velocities; a signal feeds the
        # differentiator only when a new sample of it has arrived.
        x = np.array([get(n) for n in VELOCITIES])
        times = np.array([st.signals[n].time if n in st.signals else -math.inf for n in VELOCITIES])
        new = times > self._last_used
        self._last_used = np.where(new, times, self._last_used)
        xdot = np.array(self._differentiate(np.where(new, x, np.nan), t, dt))

        r1, r2 = x[0], x[3]
        delta = get("steer_wheel_angle") / rp.steering_ratio
        theta = get("articulation")
        if st.fresh("articulation", t, 0.05) and math.isfinite(theta):
            self._theta = theta
        elif math.isfinite(r1) and math.isfinite(r2):
            # No hitch-angle sensor: θ̇ = r2 − r1.
            self._theta += (r2 - r1) * dt
        theta = self._theta

        # Accelerations of the units' CoGs (lever arms, roll).
        bellows = self.map.bellows(st)
        g_phi = []
        for unit, (f_key, axles) in enumerate((("ay_sensor", self._axle_sets[0]),
                                               ("trailer_ay_sensor", self._axle_sets[1]))):
            idx = [i for i, a in enumerate(p.axles) if a.unit == unit]
            pres = [bellows[2 * i + j] for i in idx for j in (0, 1)]
            m_s = suspension_roll_moment(pres, [a.spring_track / 2 for a in axles],
                                         [a.bellow_area for a in axles])
            speed = x[1] * rp.rw if unit == 0 else x[4] * rp.rwt
            g_phi.append(self._roll[unit].update(m_s, get(f_key), speed, x[3 * unit],
                                                 xdot[3 * unit], dt))
        roll1, roll2 = self._roll
        ax1, ay1 = dyn.cog_acceleration(get("ax_sensor"), get("ay_sensor") - roll1.bias, r1, xdot[0],
                                        RollEstimator.angle(g_phi[0]), 0.0,
                                        p.sensor_tractor, p.cog_height_tractor)
        axt, ayt = dyn.cog_acceleration(get("trailer_ax_sensor"), get("trailer_ay_sensor") - roll2.bias,
                                        r2, xdot[3], RollEstimator.angle(g_phi[1]), 0.0,
                                        p.sensor_trailer, p.cog_height_trailer)

        # Longitudinal accelerometer bias (and slow pitch): against the free-rolling
        # wheels' acceleration, learned while no brake acts on them.
        axt = self._bias_t.correct(axt, rp.rwt * xdot[4], get("brake_torque_trailer"), dt)
        ax1 = self._bias_1.correct(ax1, rp.rw * xdot[1], get("brake_torque_front"), dt)

        gear = get("gear_ratio")
        spins = (dyn.spin(float(x[1])), dyn.spin(float(x[2])), dyn.spin(float(x[4])))
        tf, tr, tt = dyn.wheel_torques(get("engine_torque_pct"), gear,
                                       _zero_nan(get("brake_torque_front")),
                                       _zero_nan(get("brake_torque_rear")),
                                       _zero_nan(get("brake_torque_trailer")), rp, spins)
        loads = self._static_group_loads()
        speed = get("omega_trailer") * rp.rwt
        scrub = dyn.tridem_scrub_moment(r2, speed, self._trailer_x, loads[2], p.cornering_coefficient)
        known = dyn.KnownTerms(xdot[0], xdot[3], xdot[1], xdot[2], xdot[4], tf, tr, tt,
                               ax1, ay1, axt, ayt, loads[0], loads[1], loads[2], gear, scrub,
                               float(x[1]) * rp.rw, float(x[4]) * rp.rwt, *spins)
        A = dyn.system_matrix(delta, theta, rp, p.tyre_trail)
        b = dyn.right_hand_side(known, rp)
        values: dict[str, float | None] = dict.fromkeys(OUTPUT_NAMES)
        ready = np.all(np.isfinite(b)) and np.all(np.isfinite(A))
        if ready:
            if p.method == "least_squares":
                forces, self.condition = least_squares(A, b, self.scale)
            elif p.method == "kalman":
                forces = self.observer.update(A / self.scale[:, None], b / self.scale, dt)
            else:
                W, y = square_system(A, b, self.scale, self.hitch_weight)
                forces = self.observer.update(W, y, dt)
            f = dict(zip(dyn.FORCE_NAMES, forces.tolist(), strict=True))
            values.update(fx_front=f["Ffx"], fx_rear=f["Frx"], fx_trailer=f["Ftx"], fx_hitch=f["Xh"],
                          fy_front=f["Ffy"], fy_rear=f["Fry"], fy_trailer=f["Fty"], fy_hitch=f["Yh"])
            speed2 = get("omega_trailer") * rp.rwt
            vert = self.vertical.step(t, f["Ffx"], f["Ffy"], delta, f["Fry"], f["Fty"], r2, speed2)
            fz = vert.fz.tolist()
            for i, name in enumerate(validity.WHEELS):
                values[f"fz_{name}"] = fz[i]
            values["ltr_tractor"], values["ltr_trailer"] = vert.ltr
            self._rollover_level = vert.rollover
        stale = st.stale_groups(t, {})
        seen_all = all(g in st.group_time for g in GROUPS)
        fed = validity.mask(stale)  # outputs whose inputs are all fresh: these must be finite
        # Converged: the observer's residual, averaged over 0.2 s so that the inputs'
        # noise cancels, is small (a persistent residual means it has not caught up).
        if ready:
            self._residual_lp += (1.0 - math.exp(-dt / 0.2)) * (self.observer.residual - self._residual_lp)
        # Latched: once converged, a later transient (a pothole through the wheel rows)
        # is the plausibility gates' business; an input gap or a fault clears it.
        if self.state in (State.STARTING, State.DEGRADED, State.FAULT) or not ready:
            self._converged = False
        if (ready and float(np.max(np.abs(self._residual_lp))) < 0.05 * rp.m1 * dyn.G
                and self._differentiator_converged()):
            self._converged = True
        converged = self._converged
        # A gate must fail for 0.1 s to count: a pothole spikes the wheel rows for a
        # cycle or two without the estimate being wrong.
        if ready and self._plausible(A, b, values):
            self._implausible_since = None
        elif self._implausible_since is None:
            self._implausible_since = t
        plausible = ready and (self._implausible_since is None or t - self._implausible_since < 0.1)
        finite = ready and validity.finite({k: v for k, v in values.items() if fed[k]})
        # Plain bools and ints: numpy's are not what the annotations say (a compiled
        # validity module, mypyc's, refuses them).
        level = self.validity.update(t, bool(seen_all), int(stale), bool(converged), bool(plausible),
                                     bool(finite))
        self.state = State(level)
        ok = validity.outputs_valid(self.state, stale)
        rollover = self._rollover_level
        values = {k: (v if ok[k] else None) for k, v in values.items()}
        return Estimate(t, values, self.state, rollover if ok["ltr_trailer"] else 0, stale,
                        {"ay1": ay1, "ayt": ayt, "g_phi1": g_phi[0], "g_phi2": g_phi[1],
                         "roll_gradient_tractor": roll1.gradient, "roll_gradient_trailer": roll2.gradient})

    def _plausible(self, A: np.ndarray, b: np.ndarray, values: Mapping[str, float | None]) -> bool:
        """Gates on what the observer did not use: the two x balances' residuals, summed
        (the train's x balance), must close within 10 % of the tractor's weight, and no
        lateral force may exceed the weight it acts on (``Estimator._plausible``)."""
        rp = self.p.rigid
        forces = np.array([values[n] for n in ("fx_front", "fx_rear", "fx_trailer", "fy_front",
                                               "fy_rear", "fy_trailer", "fx_hitch", "fy_hitch")])
        if not np.all(np.isfinite(forces)):
            return False
        x_row = abs(float(A[5] @ forces - b[5] + A[7] @ forces - b[7]))
        weight = (rp.m1 + rp.m2) * dyn.G
        lateral = abs(forces[3]) + abs(forces[4]) + abs(forces[5])
        return x_row < 0.1 * rp.m1 * dyn.G and lateral < weight

    def _differentiator_converged(self) -> bool:
        if isinstance(self.diff, NumpySuperTwistingDifferentiator):
            return bool(np.all(self.diff.converged(GATE_TOL_X1)))
        return True

    def _differentiate(self, x: np.ndarray, t: float, dt: float) -> np.ndarray:
        if isinstance(self.diff, FilteredDifference):
            return self.diff.update(x, t)
        _, d = self.diff.update(x, dt)
        return d

    def _static_group_loads(self) -> tuple[float, float, float]:
        """Static vertical loads of the front axle, drive axle and trailer axles, N."""
        rp = self.p.rigid
        # Moment balance of each unit with the king-pin load carried by the tractor.
        w2 = rp.m2 * dyn.G
        kingpin = w2 * rp.lrt / (rp.lft + rp.lrt)
        w1 = rp.m1 * dyn.G
        wb = rp.lf + rp.lr
        front = w1 * rp.lr / wb + kingpin * (rp.lr - rp.lh) / wb
        rear = w1 + kingpin - front
        return front, rear, w2 - kingpin

