"""Step 2: the sliding-mode observers of the eight unknown forces (MODEL.md §3).

Both observers see the same thing each cycle: the square system W(u)·uF = y built
from the nine equations of ``dynamics`` (``SQUARE_ROWS``: seven of them, and the blend
of the two x balances for Xh), with y from the measurements and the differentiator. The
error they drive to zero is the residual s = y − W·X̂2 (= W·X̃2, MODEL.md §3), so
neither needs the true forces.

- ``VariableGainSMO`` — the paper's observer, eqs. (25)-(28):
  X̂2' = K1·sign(W X̃2), K1 = Wᵀ(u)·K2, K2 = diag(k2i) > 0, with the gains k2i growing
  with the residual (the "variable gain": fast from a wrong start, small chattering
  near the solution). Lyapunov V = ½X̃2ᵀX̃2: V' = −(W X̃2)ᵀ K2 sign(W X̃2) < 0.
  The discontinuous injection chatters; its equivalent value, a first-order low pass
  of X̂2, is the estimate.
- ``SuperTwistingObserver`` — the second-order sliding-mode version:
  X̂2' = Wᵀ(k1·|s|^½ sign(s) + z), z' = k3·sign(s); continuous injection, no filter.

Rows of the residual are scaled to newtons (moment rows divided by a lever length,
wheel rows by the wheel radius) so that one gain per row is meaningful.

Each observer comes twice: on a dense W (numpy; the form the equations are written in,
and what ``tyrewatch.estimator.reference`` runs) and on ``dynamics.SquareSystem``
(``SquareSuperTwistingObserver``, ``SquareVariableGainSMO``: plain floats, W⁻¹ and
W⁻ᵀ by closed-form elimination), which is what the estimator runs. With W = D⁻¹A_sq
(D = diag of the row scales) every product with W, Wᵀ or their inverses is one with
A_sq and a scaling; the tests check both forms against each other.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from tyrewatch.estimator.dynamics import SQUARE_ROWS, RigidParams, SquareSystem, square_rows

N_FORCES = 8


def row_scale(p: RigidParams) -> np.ndarray:
    """Divisors that turn each of the nine equations into newtons."""
    wheelbase = p.lf + p.lr
    return np.array([wheelbase, p.rw, p.rw, p.lft + p.lrt, p.rwt, 1.0, 1.0, 1.0, 1.0])


def square_system(A: np.ndarray, b: np.ndarray, scale: np.ndarray, w: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(W, y): the eight rows of MODEL.md §3 in ``SQUARE_ROWS`` order, in newtons, the
    hitch's x row the blend of the two x balances with the trailer's share ``w``
    (``dynamics.square_rows``; both x rows are in newtons already)."""
    s = scale[list(SQUARE_ROWS)]
    return square_rows(A, w) / s[:, None], square_rows(b, w) / s


def sign_injection(W: np.ndarray, residual: np.ndarray, k2: np.ndarray) -> np.ndarray:
    """K1·sign(W X̃2) with K1 = Wᵀ K2 (eq. 25): the direction that lowers V for any W."""
    return W.T @ (k2 * np.sign(residual))


class VariableGainSMO:
    """The paper's variable-gain sliding-mode observer with its equivalent-value filter.

    ``k_min`` (N/s) bounds how fast a force may change and still be followed; the gain
    grows by ``k_rel`` (1/s) times the residual, so a start 100 kN off converges in a
    few tenths of a second. ``tau`` (s) is the low pass that extracts the equivalent
    value from the chattering state.
    """

    def __init__(self, k_min: float = 2.0e5, k_rel: float = 25.0, tau: float = 0.02):
        self.k_min = k_min
        self.k_rel = k_rel
        self.tau = tau
        self.x = np.zeros(N_FORCES)  # X̂2, the sliding state
        self.estimate = np.zeros(N_FORCES)  # its equivalent value
        self.residual = np.zeros(N_FORCES)

    def reset(self, forces: np.ndarray | None = None) -> None:
        self.x = np.zeros(N_FORCES) if forces is None else np.array(forces, dtype=float)
        self.estimate = self.x.copy()

    def update(self, W: np.ndarray, y: np.ndarray, dt: float) -> np.ndarray:
        s = y - W @ self.x
        self.residual = s
        k2 = self.k_min + self.k_rel * np.abs(s)
        self.x = self.x + dt * W.T @ (k2 * implicit_sign(W, s, k2, dt))
        a = dt / (self.tau + dt)
        self.estimate = self.estimate + a * (self.x - self.estimate)
        return self.estimate


def implicit_sign(W: np.ndarray, s: np.ndarray, k2: np.ndarray, dt: float) -> np.ndarray:
    """sign(s) of eq. (25) discretised implicitly (Acary & Brogliato 2010).

    Explicit Euler of x' = Wᵀ K2 sign(s) jumps by dt·Wᵀ K2 every cycle and chatters
    around the surface with that amplitude. Taking the sign at the *next* residual,
    s⁺ = s − M σ with M = dt·W Wᵀ K2 and σ ∈ Sign(s⁺): where M⁻¹s lies inside the unit
    box, σ = M⁻¹s reaches the surface in this step (s⁺ = 0); outside, the saturated
    σ = sat(M⁻¹s) moves at the full gain. No chattering, and the gains keep their
    meaning as rate limits.
    """
    M = dt * (W @ W.T) * k2[None, :]
    return np.clip(np.linalg.solve(M, s), -1.0, 1.0)


class SuperTwistingObserver:
    """Super-twisting injection through Wᵀ: continuous, finite-time, no chattering filter."""

    def __init__(self, k1: float = 3.0e3, k3: float = 2.0e5):
        self.k1 = k1  # N^½ / s
        self.k3 = k3  # N / s²
        self.x = np.zeros(N_FORCES)
        self.z = np.zeros(N_FORCES)
        self.residual = np.zeros(N_FORCES)

    @property
    def estimate(self) -> np.ndarray:
        return self.x

    def reset(self, forces: np.ndarray | None = None) -> None:
        self.x = np.zeros(N_FORCES) if forces is None else np.array(forces, dtype=float)
        self.z = np.zeros(N_FORCES)

    def update(self, W: np.ndarray, y: np.ndarray, dt: float) -> np.ndarray:
        # Each residual row is a scalar super-twisting loop s' = −(k1|s|^½ sign s + z),
        # z' = k3 sign s, mapped back to the forces through W⁻¹ (W is well conditioned:
        # cond < 20 along every manoeuvre). Implicit discretisation per row.
        s = y - W @ self.x
        self.residual = s
        s_next, sigma = implicit_super_twisting(s, self.z, self.k1, self.k3, dt)
        v = (s - s_next) / dt
        self.z = self.z + dt * self.k3 * sigma
        self.x = self.x + dt * np.linalg.solve(W, v)
        return self.x


def implicit_super_twisting(s: np.ndarray, z: np.ndarray, k1: float, k3: float, dt: float
                            ) -> tuple[np.ndarray, np.ndarray]:
    """One implicit step of s⁺ = s − dt(k1|s⁺|^½ σ + z + dt·k3·σ), σ ∈ Sign(s⁺).

    With q = s − dt·z: if |q| ≤ dt²k3 the step ends on the surface (s⁺ = 0,
    σ = q/(dt²k3)); otherwise s⁺ = sign(q)·w² with w the positive root of
    w² + dt·k1·w + dt²k3 − |q| = 0. (Brogliato & Polyakov's implicit super-twisting.)
    """
    q = s - dt * z
    c = dt * dt * k3
    inside = np.abs(q) <= c
    bq = dt * k1
    w = 0.5 * (-bq + np.sqrt(bq * bq + 4.0 * np.maximum(np.abs(q) - c, 0.0)))
    s_next = np.where(inside, 0.0, np.sign(q) * w * w)
    sigma = np.where(inside, q / c, np.sign(q))
    return s_next, sigma


def least_squares(A: np.ndarray, b: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, float]:
    """Peer 1, explicit inversion: least squares of all nine (scaled) equations, and the
    condition number of the scaled system."""
    As = A / scale[:, None]
    bs = b / scale
    x, *_ = np.linalg.lstsq(As, bs, rcond=None)
    return x, float(np.linalg.cond(As))


class RandomWalkKalman:
    """Peer 2, the Kalman filter of Ray (1995): the eight forces as random walks.

    State uF with uF⁺ = uF + w, w ~ N(0, Q·dt); measurement: all nine scaled equations,
    H = A/scale (linear in uF once δ and θ are known, so the "extended" filter's
    linearisation is exact here), with noise R from the sensors' noise carried through
    each equation. ``force_rate`` (N/√s) is the random walk's intensity: how fast the
    forces may wander between cycles.
    """

    def __init__(self, force_rate: float | np.ndarray = 4.0e4,
                 measurement_sd: np.ndarray | None = None):
        self.q = np.broadcast_to(np.asarray(force_rate, dtype=float), (N_FORCES,)).copy()
        # Per scaled row (N): yaw rows from the yaw-acceleration noise, wheel rows from
        # the wheel-acceleration noise, accelerometer rows from 0.05 m/s² × mass.
        self.r = (np.array([800.0, 60.0, 150.0, 1500.0, 300.0, 600.0, 600.0, 2000.0, 2000.0])
                  if measurement_sd is None else np.asarray(measurement_sd, dtype=float))
        self.x = np.zeros(N_FORCES)
        self.P = np.eye(N_FORCES) * 1e10
        self.residual = np.zeros(N_FORCES)

    @property
    def estimate(self) -> np.ndarray:
        return self.x

    def reset(self, forces: np.ndarray | None = None) -> None:
        self.x = np.zeros(N_FORCES) if forces is None else np.array(forces, dtype=float)
        self.P = np.eye(N_FORCES) * 1e10

    def update(self, H: np.ndarray, z: np.ndarray, dt: float) -> np.ndarray:
        self.P = self.P + np.diag(self.q * self.q * dt)
        innovation = z - H @ self.x
        S = H @ self.P @ H.T + np.diag(self.r * self.r)
        K = np.linalg.solve(S, H @ self.P).T
        self.x = self.x + K @ innovation
        self.P = (np.eye(N_FORCES) - K @ H) @ self.P
        self.residual = innovation[list(SQUARE_ROWS)]
        return self.x


# --------------------------------------------------------------------------- on SquareSystem
def implicit_super_twisting_scalar(s: float, z: float, k1: float, k3: float, dt: float
                                   ) -> tuple[float, float]:
    """``implicit_super_twisting`` for one row: (s⁺, σ). With q = s − dt·z: on the
    surface (s⁺ = 0, σ = q/(dt²k3)) if |q| ≤ dt²k3, else s⁺ = sign(q)·w² with w the
    positive root of w² + dt·k1·w + dt²k3 − |q| = 0."""
    q = s - dt * z
    c = dt * dt * k3
    if abs(q) <= c:
        return 0.0, q / c
    bq = dt * k1
    w = 0.5 * (-bq + math.sqrt(bq * bq + 4.0 * (abs(q) - c)))
    sg = 1.0 if q > 0.0 else -1.0
    return sg * w * w, sg


def square_residual(sq: SquareSystem, b: Sequence[float], F: Sequence[float],
                    scale: Sequence[float]) -> list[float]:
    """s = y − W·F = D⁻¹(b − A_sq·F): the residual in newtons, ``SQUARE_ROWS`` order."""
    return [(bk - ak) / sk for bk, ak, sk in zip(b, sq.apply(F), scale, strict=True)]


class SquareSuperTwistingObserver:
    """``SuperTwistingObserver`` on ``SquareSystem``: ``update(sq, b, dt)`` with b the
    eight right-hand sides in ``SQUARE_ROWS`` order (unscaled, as ``right_hand_side``
    gives them); state and results are lists in uF order."""

    def __init__(self, scale: Sequence[float], k1: float = 3.0e3, k3: float = 2.0e5):
        self.scale = [float(v) for v in scale]  # row divisors, SQUARE_ROWS order
        self.k1 = k1  # N^½ / s
        self.k3 = k3  # N / s²
        self.reset()

    @property
    def estimate(self) -> list[float]:
        return self.x

    def reset(self, forces: Sequence[float] | None = None) -> None:
        self.x = [0.0] * N_FORCES if forces is None else [float(v) for v in forces]
        self.z = [0.0] * N_FORCES
        self.residual = [0.0] * N_FORCES

    def update(self, sq: SquareSystem, b: Sequence[float], dt: float) -> list[float]:
        # As SuperTwistingObserver.update: one implicit super-twisting loop per scaled
        # row, the rows' rates v mapped back to the forces through W⁻¹ = A_sq⁻¹·D.
        s = square_residual(sq, b, self.x, self.scale)
        self.residual = s
        s_next, sigma = implicit_super_twisting_rows(s, self.z, self.k1, self.k3, dt)
        dk3 = dt * self.k3
        self.z = [zk + dk3 * sk for zk, sk in zip(self.z, sigma, strict=True)]
        rates = [sc * ((sk - nk) / dt) for sc, sk, nk in zip(self.scale, s, s_next, strict=True)]  # D·v
        dx = sq.solve(rates)
        self.x = [xi + dt * di for xi, di in zip(self.x, dx, strict=True)]
        return self.x


def implicit_super_twisting_rows(s: Sequence[float], z: Sequence[float], k1: float, k3: float, dt: float
                                 ) -> tuple[list[float], list[float]]:
    """``implicit_super_twisting_scalar`` on every row: (s⁺, σ) as lists, the constants
    dt²k3, dt·k1 and (dt·k1)² computed once (the same operations otherwise)."""
    c = dt * dt * k3
    bq = dt * k1
    bb = bq * bq
    s_next, sigma = [], []
    for sk, zk in zip(s, z, strict=True):
        q = sk - dt * zk
        if abs(q) <= c:
            s_next.append(0.0)
            sigma.append(q / c)
        else:
            w = 0.5 * (-bq + math.sqrt(bb + 4.0 * (abs(q) - c)))
            sg = 1.0 if q > 0.0 else -1.0
            s_next.append(sg * w * w)
            sigma.append(sg)
    return s_next, sigma


def implicit_sign_square(sq: SquareSystem, s: Sequence[float], k2: Sequence[float], dt: float,
                         scale: Sequence[float]) -> list[float]:
    """``implicit_sign`` on ``SquareSystem``: sat(M⁻¹s) with M = dt·W Wᵀ·K2.

    (W Wᵀ)⁻¹ = W⁻ᵀ W⁻¹ = D·A_sq⁻ᵀ·A_sq⁻¹·D, so M⁻¹s = K2⁻¹·D·A_sq⁻ᵀ·A_sq⁻¹·(D s)/dt:
    one solve with A_sq and one with its transpose."""
    u = sq.solve([sk * si for sk, si in zip(scale, s, strict=True)])
    g = sq.solve_transposed(u)
    return [min(max(sk * gk / (dt * kk), -1.0), 1.0) for sk, gk, kk in zip(scale, g, k2, strict=True)]


class SquareVariableGainSMO:
    """``VariableGainSMO`` on ``SquareSystem`` (see ``SquareSuperTwistingObserver``)."""

    def __init__(self, scale: Sequence[float], k_min: float = 2.0e5, k_rel: float = 25.0,
                 tau: float = 0.02):
        self.scale = [float(v) for v in scale]
        self.k_min = k_min
        self.k_rel = k_rel
        self.tau = tau
        self.reset()

    def reset(self, forces: Sequence[float] | None = None) -> None:
        self.x = [0.0] * N_FORCES if forces is None else [float(v) for v in forces]
        self.estimate = list(self.x)
        self.residual = [0.0] * N_FORCES

    def update(self, sq: SquareSystem, b: Sequence[float], dt: float) -> list[float]:
        s = square_residual(sq, b, self.x, self.scale)
        self.residual = s
        k2 = [self.k_min + self.k_rel * abs(si) for si in s]
        sigma = implicit_sign_square(sq, s, k2, dt, self.scale)
        # x' = Wᵀ K2 σ (eq. 25) with Wᵀ = A_sqᵀ·D⁻¹.
        dx = sq.apply_transposed([kk * si / sk for kk, si, sk in zip(k2, sigma, self.scale, strict=True)])
        self.x = [xi + dt * di for xi, di in zip(self.x, dx, strict=True)]
        a = dt / (self.tau + dt)
        self.estimate = [e + a * (xi - e) for e, xi in zip(self.estimate, self.x, strict=True)]
        return self.estimate
