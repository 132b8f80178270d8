"""Step 1 of the estimator: Levant's robust exact (super-twisting) differentiator.

MODEL.md section 2 and Khemoudj, Imine & Djemaï (2013), eqs. (21)-(24): for each of the
five measured velocities X1 = [r1, ωf, ωr, r2, ωt]

    x̂' = z + λ|e|^½ sign(e),    z' = α sign(e),    e = x − x̂,                   (1)

and z → ẋ in finite time when |ẍ| ≤ σ and the gains are large enough (Levant 1998,
Automatica 34(3); the recursive form and the gains α = 1.1σ, λ = 1.5√σ are Levant 2003,
Int. J. Control 76(9/10)). With noise of amplitude ε on x the derivative error is of
order √(σε); with sampling at step h and no noise it is of order σh.

The samples arrive every 10 ms (yaw rates) or 20 ms (wheel speeds), so (1) has to be
discretised. This module offers three one-step maps, each a short function below and
written out in docs/differentiator.md:

``euler``
    Explicit (forward) Euler of (1) with the newest sample held:
    eₖ = yₖ − x̂ₖ,  x̂ₖ₊₁ = x̂ₖ + h(zₖ + λ|eₖ|^½ sign eₖ),  zₖ₊₁ = zₖ + hα sign eₖ,
    computed as soon as yₖ arrives (x̂ₖ₊₁ is then the prediction of the next sample).
    The baseline: it chatters with amplitude hα in z even on noise-free data.
``implicit``
    Backward (implicit) Euler, the error taken at the end of the step, sign(·) read as
    the set-valued Sgn(0) = [−1, 1] (Acary & Brogliato 2010, Syst. Control Lett. 59;
    for the super-twisting algorithm Brogliato, Polyakov & Efimov 2020, IEEE TAC 65(8)):
    x̂ₖ₊₁ = x̂ₖ + h zₖ₊₁ + hλ|eₖ₊₁|^½ sₖ₊₁,  zₖ₊₁ = zₖ + hα sₖ₊₁,  sₖ₊₁ ∈ Sgn(eₖ₊₁),
    eₖ₊₁ = yₖ₊₁ − x̂ₖ₊₁. It has an exact per-step solution (``implicit_step``): with the
    predicted error p = yₖ₊₁ − x̂ₖ − h zₖ, either |p| ≤ h²α (then e = 0, s = p/(h²α)) or
    |e|^½ is the positive root of w² + hλ w − (|p| − h²α) = 0. No discretisation
    chattering: on a parabola with |ẍ| ≤ α it reaches e = 0 exactly, and z is then
    the backward difference (yₖ₊₁ − yₖ)/h, which lags ẋ(tₖ₊₁) by ẍh/2.
``implicit_corrected``
    The same implicit recursion with its output taken as a combination of the state
    and the step's increment, ż = zₖ₊₁ + (h/2)·α sₖ₊₁ (α s is the equivalent value of
    ẍ), which removes the half-step lag: exact on parabolas with |ẍ| ≤ α. This is the
    idea of Seeber 2024 (arXiv 2404.02770: proper implicit discretisation by computing
    the outputs as linear combinations of the state variables), derived here for the
    first-order differentiator; it is not a transcription of that paper.

Sub-stepping (``substeps`` = m > 1) splits the interval between two samples into m steps
h = τ/m: the explicit scheme holds the newest sample (zero-order hold), the implicit
ones interpolate linearly between the previous and the newest sample.

A cold start fits a least-squares line to the samples of the first 60 ms and starts
the recursion from its value and slope (``line_fit``; the class docstring says why).

The default, ``implicit`` with 4 sub-steps and σ = ``SIGMA_X1``, is what the
measurement picked (bench/bench_differentiator.py, docs/differentiator.md): the lowest
RMS derivative error on the yaw rates (0.89× and 0.84× explicit Euler's) and within 6 %
of the best on the wheel speeds (0.57-0.84×), the cold start within 100 ms on every
benchmark start, and no chattering however large σ is (its error is bounded by the
backward difference's). The one-step Acary-Brogliato scheme (substeps=1) is 6-8 % worse
on the yaw rates at about 80 % of the cost.

Implementation. The step functions come twice: on arrays (``implicit_step`` …, the
equations as written and what ``tyrewatch.estimator.reference`` runs) and on one signal
in plain floats (``implicit_step_scalar`` …), which is what the class runs. With five
signals numpy's ~0.5-1 µs per call dominates (docs/differentiator.md, section 4): the
scalar forms do the same operations in the same order, so they give the same bits.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

SCHEMES: tuple[str, ...] = ("euler", "implicit", "implicit_corrected")

#: Default scheme and sub-steps: the best by RMS derivative error in
#: bench/bench_differentiator.py among those meeting the cold-start target
#: (docs/differentiator.md, section 4).
DEFAULT_SCHEME = "implicit"
DEFAULT_SUBSTEPS = 4
#: s, length of the least-squares cold start (the class docstring; docs/differentiator.md).
DEFAULT_INIT_TIME = 0.06

#: σ (rad/s³) the gains are made for, X1 = [r1, ωf, ωr, r2, ωt] (docs/differentiator.md,
#: section 3): for the yaw rates above the largest |ẍ| of the bundled manoeuvres (2.0
#: and 0.71 rad/s³) with the cold start within 100 ms; for the wheel speeds, whose ẍ
#: has no useful bound (a brake application steps ẋ by 5 rad/s² in 20 ms), the
#: smallest σ that follows that step within 100 ms.
SIGMA_X1 = np.array([2.5, 40.0, 40.0, 1.5, 40.0])

#: Noise standard deviation of X1 with the sensors of INTERFACE.md (rad/s): gyro
#: 0.002; 0.03 km/h per wheel = 0.0167 rad/s at r = 0.5 m, /√2 for an axle mean (ωf,
#: ωr), /2 for the four wheels of ωt.
NOISE_SD_X1 = np.array([0.002, 0.0118, 0.0118, 0.002, 0.0083])

#: ``converged`` tolerance for X1 (rad/s): 3× the RMS of the a-priori prediction error
#: once converged, as the benchmark measures it (docs/differentiator.md, section 5).
GATE_TOL_X1 = np.array([0.008, 0.08, 0.08, 0.008, 0.055])

#: A priori error (rad/s) past which a sample restarts its signal, for X1: 25× the gate
#: tolerance. Fault-free, the five bundled drives' largest is 0.0096 on the yaw rates and
#: 0.23 on the wheels (brake_turn), 20× and 8.7× below. Such a jump is garbage or a step
#: after lost frames; stepped through, it drives z to hundreds of rad/s², which the
#: super-twisting unwinds at only α per second: after a fuzzer's storm the wheel signals
#: took over 12 s to converge again, with the estimate held *converging*.
RESET_X1 = 25.0 * GATE_TOL_X1

#: Levant 2003 gain factors: α = 1.1σ, λ = 1.5√σ.
K_ALPHA = 1.1
K_LAMBDA = 1.5


# --------------------------------------------------------------------------- gains
def levant_gains(sigma: np.ndarray | float, k_alpha: float = K_ALPHA,
                 k_lambda: float = K_LAMBDA) -> tuple[np.ndarray, np.ndarray]:
    """(α, λ) = (k_α σ, k_λ √σ): Levant's rule, 1.1 and 1.5 in Levant 2003."""
    s = np.asarray(sigma, dtype=float)
    if np.any(s <= 0) or not np.all(np.isfinite(s)):
        raise ValueError("sigma must be finite and > 0")
    if k_alpha <= 1.0:
        raise ValueError("k_alpha must exceed 1 (α > σ, Khemoudj et al. eq. 23)")
    return k_alpha * s, k_lambda * np.sqrt(s)


def paper_lambda_bound(sigma: np.ndarray | float, alpha: np.ndarray | float) -> np.ndarray:
    """The sufficient condition of Khemoudj et al. eq. (24) as MODEL.md restates it:
    λ > (σ + α)·√(2/(α − σ)), for α > σ (eq. 23)."""
    s, a = np.asarray(sigma, dtype=float), np.asarray(alpha, dtype=float)
    return (s + a) * np.sqrt(2.0 / (a - s))


def levant1998_lambda_bound(sigma: np.ndarray | float, alpha: np.ndarray | float) -> np.ndarray:
    """Levant's 1998 sufficient condition: λ² ≥ 4σ(α + σ)/(α − σ), for α > σ."""
    s, a = np.asarray(sigma, dtype=float), np.asarray(alpha, dtype=float)
    return np.sqrt(4.0 * s * (a + s) / (a - s))


# --------------------------------------------------------------------------- steps
def signed_sqrt(e: np.ndarray) -> np.ndarray:
    """|e|^½ sign(e), the super-twisting's continuous injection."""
    return np.sign(e) * np.sqrt(np.abs(e))


def euler_step(xh: np.ndarray, z: np.ndarray, y: np.ndarray, h: np.ndarray | float,
               alpha: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One explicit Euler step of (1) over ``h`` with the sample ``y`` held:
    e = y − x̂;  x̂ ← x̂ + h(z + λ|e|^½ sign e);  z ← z + hα sign e."""
    e = y - xh
    return xh + h * (z + lam * signed_sqrt(e)), z + h * alpha * np.sign(e)


def implicit_sqrt_root(c: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The non-negative root w of w² + b w − c = 0 (b > 0, c ≥ 0), written
    w = 2c/(b + √(b² + 4c)) so that it loses no digits when c ≪ b²."""
    return 2.0 * c / (b + np.sqrt(b * b + 4.0 * c))


def implicit_step(xh: np.ndarray, z: np.ndarray, y: np.ndarray, h: np.ndarray | float,
                  alpha: np.ndarray, lam: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One backward Euler step of (1) to the sample ``y`` at the end of the step (h > 0),
    solved exactly. Returns (x̂ₖ₊₁, zₖ₊₁, sₖ₊₁), sₖ₊₁ ∈ Sgn(eₖ₊₁) the selection made.

    Substituting zₖ₊₁ = zₖ + hα s into x̂ₖ₊₁ = x̂ₖ + h zₖ₊₁ + hλ|e|^½ s, with e = y − x̂ₖ₊₁:
        p := y − x̂ₖ − h zₖ = e + (h²α + hλ|e|^½)·s.
    - |p| ≤ h²α: e = 0 and s = p/(h²α) ∈ [−1, 1] (the discrete sliding set);
    - otherwise s = sign p and w = |e|^½ ≥ 0 solves w² + hλ w − (|p| − h²α) = 0.
    """
    p = y - xh - h * z
    thr = h * h * alpha
    c = np.abs(p) - thr
    sg = np.sign(p)
    w = implicit_sqrt_root(np.maximum(c, 0.0), h * lam)  # 0 inside the sliding set
    s = np.where(c <= 0.0, p / thr, sg)
    return y - sg * w * w, z + h * alpha * s, s


def corrected_derivative(z: np.ndarray, s: np.ndarray, h: np.ndarray | float,
                         alpha: np.ndarray) -> np.ndarray:
    """The implicit scheme's derivative at the end of its step: zₖ₊₁ + (h/2)·α sₖ₊₁.

    On a parabola (ẍ = a, |a| ≤ α) the implicit step settles at e = 0 with
    zₖ₊₁ = (yₖ₊₁ − yₖ)/h = ẋ(tₖ₊₁) − a h/2 and α s = a, so this is ẋ(tₖ₊₁) exactly."""
    return z + 0.5 * h * alpha * s


def line_fit(acc: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares line through the samples summed in ``acc`` = (n, Σt, Σt², Σy, Σty):
    (value at time ``t``, slope). The cold-start initialisation of z (see the class)."""
    n, st, stt, sy, sty = acc
    den = n * stt - st * st
    slope = np.divide(n * sty - st * sy, den, out=np.zeros_like(sy), where=den > 0)
    return (sy - slope * st) / np.maximum(n, 1.0) + slope * t, slope


# --------------------------------------------------------------------------- steps, one signal
# The same maps on one signal in plain floats: what the class runs. Each does the array
# version's operations in the same order (checked bit for bit by the tests).
def euler_step_scalar(xh: float, z: float, y: float, h: float, alpha: float, lam: float
                      ) -> tuple[float, float]:
    """``euler_step`` for one signal: e = y − x̂; x̂ ← x̂ + h(z + λ|e|^½ sign e); z ← z + hα sign e."""
    e = y - xh
    sg = 1.0 if e > 0.0 else -1.0 if e < 0.0 else 0.0
    return xh + h * (z + lam * (sg * math.sqrt(abs(e)))), z + h * alpha * sg


def implicit_step_scalar(xh: float, z: float, y: float, h: float, alpha: float, lam: float
                         ) -> tuple[float, float, float]:
    """``implicit_step`` for one signal, solved exactly: (x̂ₖ₊₁, zₖ₊₁, sₖ₊₁).

    p = y − x̂ₖ − h zₖ; inside the discrete sliding set |p| ≤ h²α the step ends on
    e = 0 with s = p/(h²α); outside, s = sign p and w = |e|^½ is the non-negative root of
    w² + hλ w − (|p| − h²α) = 0 (``implicit_sqrt_root``)."""
    p = y - xh - h * z
    thr = h * h * alpha
    c = abs(p) - thr
    if c <= 0.0:
        s = p / thr
        return y, z + h * alpha * s, s
    b = h * lam
    w = 2.0 * c / (b + math.sqrt(b * b + 4.0 * c))
    s = 1.0 if p > 0.0 else -1.0  # c > 0: p ≠ 0
    return y - s * w * w, z + h * alpha * s, s


def implicit_substeps_scalar(xh: float, z: float, y0: float, y: float, fractions: Sequence[float],
                             h: float, alpha: float, lam: float) -> tuple[float, float, float]:
    """``implicit_step_scalar`` repeated over the sub-steps of one sample interval, the
    targets on the straight line from the previous sample ``y0`` to ``y`` (at
    ``fractions`` = j/m, j < m, then ``y`` itself): (x̂, z, s) after the last.

    The step's constants h²α, hλ, (hλ)², hα are the same for every sub-step and are
    computed once; otherwise each pass is ``implicit_step_scalar`` verbatim (same
    operations, same bits: the tests check)."""
    thr = h * h * alpha
    b = h * lam
    bb = b * b
    ha = h * alpha
    dy = y - y0
    s = 0.0
    for target in [*(y0 + f * dy for f in fractions), y]:
        p = target - xh - h * z
        c = abs(p) - thr
        if c <= 0.0:  # the discrete sliding set: e = 0
            s = p / thr
            xh = target
        else:
            w = 2.0 * c / (b + math.sqrt(bb + 4.0 * c))
            s = 1.0 if p > 0.0 else -1.0
            xh = target - s * w * w
        z = z + ha * s
    return xh, z, s


def line_fit_scalar(n: float, st: float, stt: float, sy: float, sty: float, t: float
                    ) -> tuple[float, float]:
    """``line_fit`` for one signal: (value at ``t``, slope) of the least-squares line
    through the samples summed in (n, Σt, Σt², Σy, Σty)."""
    den = n * stt - st * st
    slope = (n * sty - st * sy) / den if den > 0 else 0.0
    return (sy - slope * st) / max(n, 1.0) + slope * t, slope


# --------------------------------------------------------------------------- the class
class _Signal:
    """One signal's state (see ``SuperTwistingDifferentiator``)."""

    __slots__ = ("acc", "age", "alpha", "count", "dz", "gate_rms", "init", "innov", "lam", "last_y",
                 "pos", "reset", "since", "xh", "z")

    def __init__(self, alpha: float, lam: float, gate_samples: int, reset: float = math.inf):
        self.alpha = alpha
        self.lam = lam
        self.reset = reset  # a priori error that restarts the signal
        self.xh = 0.0  # x̂ at the signal's last sample (euler: its prediction)
        self.z = 0.0  # z, the derivative state
        self.dz = 0.0  # the derivative output
        self.last_y = 0.0  # last sample (for the interpolated sub-steps)
        self.age = 0.0  # s since the signal's last sample
        self.since = 0.0  # s since the signal's (re)start
        self.init = False
        self.count = 0  # samples since (re)start, the first included
        self.acc = [0.0] * 5  # line-fit sums (n, Σt, Σt², Σy, Σty) of the start
        self.innov = [math.inf] * gate_samples  # ring of a-priori errors²
        self.pos = 0  # next ring slot
        self.gate_rms = math.inf  # RMS of the ring, kept up to date for ``converged``


class SuperTwistingDifferentiator:
    """Levant's robust exact differentiator for ``n`` sampled signals at once.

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

    The signals are independent, so each is stepped on its own in plain floats
    (``*_scalar`` step functions); :meth:`update_list` is the array-free entry point the
    estimator uses. ``tyrewatch.estimator.reference.NumpySuperTwistingDifferentiator``
    is the same recursion on arrays.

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
    reset_error:
        Per signal (or one for all), the a priori error |y − x̂⁻| past which a sample
        restarts its signal instead of being stepped to (``RESET_X1`` for X1; default
        never). :attr:`restarts` counts them.
    """

    def __init__(self, n: int, sigma: np.ndarray | float, scheme: str = DEFAULT_SCHEME,
                 substeps: int = DEFAULT_SUBSTEPS, *, k_alpha: float = K_ALPHA,
                 k_lambda: float = K_LAMBDA, init_time: float = DEFAULT_INIT_TIME,
                 max_gap: float = 0.2, gate_samples: int = 4,
                 reset_error: np.ndarray | float = math.inf):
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
        self.reset_error = np.broadcast_to(np.asarray(reset_error, dtype=float), (n,)).copy()
        if not np.all(self.reset_error > 0):
            raise ValueError("reset_error must be > 0")
        self.restarts = 0  # samples whose a priori error restarted their signal
        self._fit_until = self.init_time + 1e-9
        # The interpolation points j/m of the sub-steps before the last (which is y itself).
        self._fractions = [j / self.substeps for j in range(1, self.substeps)]
        self._corrected = scheme == "implicit_corrected"
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, x0: np.ndarray | None = None) -> None:
        """Cold start: forget everything. With ``x0`` its finite entries are taken as
        those signals' first samples (x̂ = x0, z = 0, and x0 opens the least-squares
        start); signals left NaN start from their first sample."""
        g = self.gate_samples
        self._signals = [_Signal(a, lam, g, r) for a, lam, r in zip(self.alpha.tolist(), self.lam.tolist(),
                                                                    self.reset_error.tolist(), strict=True)]
        if x0 is not None:
            x0 = np.broadcast_to(np.asarray(x0, dtype=float), (self.n,))
            for sg, y in zip(self._signals, x0.tolist(), strict=True):
                if math.isfinite(y):
                    self._start(sg, y)

    def _start(self, sg: _Signal, y: float) -> None:
        """(Re)start a signal at its sample ``y`` (z is kept)."""
        sg.xh = y
        sg.last_y = y
        sg.age = 0.0
        sg.since = 0.0
        sg.init = True
        sg.count = 1
        sg.acc = [1.0, 0.0, 0.0, y, 0.0]
        sg.innov = [math.inf] * self.gate_samples
        sg.gate_rms = math.inf

    def _jump(self, sg: _Signal, y: float) -> None:
        """A sample ``reset_error`` away from its prediction: restarted there, with no
        derivative (the one before is of the values it jumped from, most likely garbage)."""
        self.restarts += 1
        self._start(sg, y)
        sg.z = sg.dz = 0.0

    # ------------------------------------------------------------------ update
    def update(self, x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance by ``dt`` (s, > 0) and take the new samples ``x`` (NaN = none).

        Returns (estimate of x now, estimate of ẋ), both of shape (n,). A signal that
        has never had a sample returns NaN in both (and is not :meth:`converged`)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n,):
            raise ValueError(f"x must have shape ({self.n},)")
        self.update_list(x.tolist(), dt)
        return self.estimate, self.derivative

    def update_list(self, x: Sequence[float], dt: float) -> list[float]:
        """:meth:`update` on plain floats (``len(x)`` = n, NaN = no sample); returns the
        derivative estimates only (NaN for signals never sampled)."""
        if not dt > 0:
            raise ValueError("dt must be > 0")
        isfinite = math.isfinite
        max_gap, fit_until = self.max_gap, self._fit_until
        for sg, y in zip(self._signals, x, strict=True):
            sg.age += dt
            sg.since += dt
            if not isfinite(y):
                continue
            if not (sg.init and sg.age <= max_gap):
                self._start(sg, y)
            elif sg.since <= fit_until:
                self._fit(sg, y)
            else:
                self._step(sg, y)
        nan = math.nan
        return [sg.dz if sg.init else nan for sg in self._signals]

    def _fit(self, sg: _Signal, y: float) -> None:
        """A sample of the least-squares start: refit, take the line's value and slope."""
        t, tau = sg.since, sg.age
        euler = self.scheme == "euler"
        innov = y - sg.xh - (0.0 if euler else tau * sg.z)
        if innov > sg.reset or innov < -sg.reset:
            # The line would join garbage to the truth: a slope of hundreds of rad/s².
            self._jump(sg, y)
            return
        acc = sg.acc
        acc[0] += 1.0
        acc[1] += t
        acc[2] += t * t
        acc[3] += y
        acc[4] += t * y
        value, slope = line_fit_scalar(acc[0], acc[1], acc[2], acc[3], acc[4], t)
        if euler:  # its state is its prediction for the next sample
            value = value + tau * slope
        sg.xh = value
        sg.z = slope
        sg.dz = slope
        self._done(sg, y, innov)

    def _step(self, sg: _Signal, y: float) -> None:
        """A sample of the super-twisting proper: ``substeps`` steps of the scheme."""
        tau = sg.age
        xh, z, a, lam = sg.xh, sg.z, sg.alpha, sg.lam
        h = tau / self.substeps
        innov = y - xh if self.scheme == "euler" else y - xh - tau * z
        if innov > sg.reset or innov < -sg.reset:
            self._jump(sg, y)
            return
        if self.scheme == "euler":
            for _ in range(self.substeps):
                xh, z = euler_step_scalar(xh, z, y, h, a, lam)
            dz = z
        else:
            # The samples joined by a straight line, ``substeps`` implicit steps along it.
            xh, z, s = implicit_substeps_scalar(xh, z, sg.last_y, y, self._fractions, h, a, lam)
            dz = z + 0.5 * h * a * s if self._corrected else z  # corrected_derivative
        sg.xh = xh
        sg.z = z
        sg.dz = dz
        self._done(sg, y, innov)

    def _done(self, sg: _Signal, y: float, innov: float) -> None:
        sg.last_y = y
        sg.age = 0.0
        sg.count += 1
        ring = sg.innov
        ring[sg.pos] = innov * innov
        sg.pos = (sg.pos + 1) % self.gate_samples
        sg.gate_rms = math.sqrt(sum(ring) / self.gate_samples)

    # ------------------------------------------------------------------ outputs
    @property
    def estimate(self) -> np.ndarray:
        """x̂ now: NaN for signals that never had a sample."""
        euler = self.scheme == "euler"
        return np.array([(sg.xh if euler else sg.xh + sg.age * sg.z) if sg.init else math.nan
                         for sg in self._signals])

    @property
    def derivative(self) -> np.ndarray:
        """The derivative estimate ż ≈ ẋ: NaN for signals that never had a sample."""
        return np.array([sg.dz if sg.init else math.nan for sg in self._signals])

    @property
    def innovation(self) -> np.ndarray:
        """|a-priori prediction error| y − x̂⁻ of each signal's last sample (x units)."""
        g = self.gate_samples
        return np.sqrt([sg.innov[(sg.pos - 1) % g] for sg in self._signals])

    def converged(self, tol: np.ndarray | float) -> np.ndarray:
        """Per signal: at least ``gate_samples`` samples since the (re)start, and the RMS
        of the a-priori prediction errors y − x̂⁻ of the last ``gate_samples`` samples
        within ``tol`` (x units).

        While z is still off by Δ the prediction misses each sample by about
        (Δ/λ)² + Δτ; once the differentiator slides it misses by little more than the
        noise (1.2-2.2× its standard deviation in the benchmark). ``tol`` ≈ 3× that
        converged RMS is the intended use: ``GATE_TOL_X1`` for X1 (docs/differentiator.md,
        section 5)."""
        tols: list[float] = np.broadcast_to(np.asarray(tol, dtype=float), (self.n,)).tolist()
        return np.array(self._converged(tols))

    def all_converged(self, tol: Sequence[float]) -> bool:
        """``all(converged(tol))`` for a per-signal ``tol`` sequence, without arrays."""
        g = self.gate_samples
        for sg, tl in zip(self._signals, tol, strict=True):
            if not (sg.init and sg.count >= g and sg.gate_rms <= tl):
                return False
        return True

    def _converged(self, tol: Sequence[float]) -> list[bool]:
        g = self.gate_samples
        return [sg.init and sg.count >= g and sg.gate_rms <= tl
                for sg, tl in zip(self._signals, tol, strict=True)]
