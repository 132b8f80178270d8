"""The yaw-plane model of the tractor + semi-trailer in ISO 8855 axes (MODEL.md §1).

Unknown forces, in this order everywhere (the paper's uF):

    uF = [Ffx, Frx, Ftx, Ffy, Fry, Fty, Xh, Yh]

Ffx/Ffy in the steered front wheels' axes (both wheels together), Frx/Fry the drive
axle in tractor axes, Ftx/Fty every trailer axle together in trailer axes, Xh/Yh the
force of the tractor on the trailer at the fifth wheel in tractor axes.

The nine equations, each written as one row of ``A(δ, θ) · uF = b`` in force or moment
units (docs/model.md derives them; the paper's eqs. 1-7 have δ positive to the right
and take the tractor's yaw about the hitch, which silently assumes no lateral
acceleration there — both are corrected here):

    1  tractor yaw about its CoG  Iz1·ṙ1 = lf(Ffx sinδ + Ffy cosδ) − lr·Fry + lh·Yh
    2  front wheels               If·ω̇f = Tf − rw·Ffx − Mrr,f   (brakes, Mrr × ``spin``)
    3  drive axle                 Ir·ω̇r = Tr − rw·Frx − Mrr,r,  Ir = Iw,r + Ie·(ig·i0)²
    4  trailer yaw about its CoG  Iz2·ṙ2 = lft(−Xh sinθ + Yh cosθ) − lrt·Fty
    5  trailer wheels             It·ω̇t = Tt − rw·Ftx − Mrr,t
    6  tractor x                  M1·ax1 + D1 = Ffx cosδ − Ffy sinδ + Frx − Xh
    7  tractor y                  M1·ay1 = Ffx sinδ + Ffy cosδ + Fry − Yh
    8  trailer x (trailer axes)   M2·axt + D2 = Ftx + Xh cosθ + Yh sinθ
    9  trailer y (trailer axes)   M2·ayt = Fty − Xh sinθ + Yh cosθ

with ax, ay the acceleration of each unit's centre of gravity (not what its
accelerometer reads: see ``cog_acceleration``), Mrr = f·Fz·rw the rolling-resistance
moment, D = ½ρ·CdA·u|u| each unit's aerodynamic drag (``aero_drag``), θ = ψ_trailer −
ψ_tractor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

G = 9.81
AIR_DENSITY = 1.2  # kg/m³, as the simulator's (sea level, 20 °C); a user's CdA absorbs the rest
FORCE_NAMES = ("Ffx", "Frx", "Ftx", "Ffy", "Fry", "Fty", "Xh", "Yh")
ROW_NAMES = ("yaw_tractor", "wheel_front", "wheel_rear", "yaw_trailer", "wheel_trailer",
             "x_tractor", "y_tractor", "x_trailer", "y_trailer")
# The square system of the observer (MODEL.md §3): for each unknown, in uF order, the
# equation whose coefficient on it is the diagonal — Ffx←front wheel, Frx←drive axle,
# Ftx←trailer wheels, Ffy←tractor yaw, Fry←tractor y, Fty←trailer yaw, Xh←the hitch's x
# row, Yh←trailer y. The hitch's x row (position ``HITCH_X``) is not one equation but the
# blend w·(8) − (1 − w)·(6) of the two units' x balances (``hitch_x_row``): each gives
# Xh, from accelerometers whose errors are weighed by the two masses, so the lighter
# tractor's is the better one (docs/model.md § 2). With w = 1 it is the trailer's x
# equation alone, as before 2026-12-25.
SQUARE_ROWS = (1, 2, 4, 0, 6, 3, 7, 8)
HITCH_X = 6  # the position in SQUARE_ROWS of the hitch's x row
X_TRACTOR, X_TRAILER = 5, 7  # the two x balances' indices among the nine equations


@dataclass(frozen=True)
class RigidParams:
    """What the yaw-plane model needs of the vehicle (INTERFACE.md section 3)."""

    m1: float
    iz1: float
    lf: float
    lr: float
    lh: float
    m2: float
    iz2: float
    lft: float
    lrt: float
    rw: float
    rwt: float
    i_front: float
    i_rear: float
    i_driveline: float
    i_trailer: float
    final_drive: float
    efficiency: float
    rr1: float
    rr2: float
    engine_reference_torque: float
    steering_ratio: float
    drag1: float = 0.0  # m², the tractor's CdA (optional config key; 0: no drag)
    drag2: float = 0.0  # m², the trailer's

    @classmethod
    def from_config(cls, tractor: Any, trailer: Any) -> RigidParams:
        """From objects (or mappings) with the [tractor] and [trailer] keys."""
        t = _get(tractor)
        s = _get(trailer)
        return cls(
            m1=t("mass"), iz1=t("yaw_inertia"), lf=t("cog_to_front_axle"),
            lr=t("cog_to_rear_axle"), lh=t("cog_to_hitch"), m2=s("mass"),
            iz2=s("yaw_inertia"), lft=s("hitch_to_cog"), lrt=s("cog_to_axle_group"),
            rw=t("wheel_radius"), rwt=s("wheel_radius"), i_front=t("front_wheel_inertia"),
            i_rear=t("rear_wheel_inertia"), i_driveline=t("driveline_inertia"),
            i_trailer=s("wheel_inertia"), final_drive=t("final_drive_ratio"),
            efficiency=t("driveline_efficiency"), rr1=t("rolling_resistance"),
            rr2=s("rolling_resistance"), engine_reference_torque=t("engine_reference_torque"),
            steering_ratio=t("steering_ratio"),
            drag1=t("drag_area", 0.0), drag2=s("drag_area", 0.0),
        )

    def drive_axle_inertia(self, gear_ratio: float) -> float:
        """Inertia the drive axle's wheel equation sees: wheels + driveline through the gear."""
        return self.i_rear + self.i_driveline * (gear_ratio * self.final_drive) ** 2


_REQUIRED = object()


def _get(obj: Any):
    def get(k: str, default: Any = _REQUIRED) -> float:
        if isinstance(obj, dict):
            v = obj[k] if default is _REQUIRED else obj.get(k, default)
        else:
            v = getattr(obj, k) if default is _REQUIRED else getattr(obj, k, default)
        return float(v)
    return get


def aero_drag(drag_area: float, speed: float) -> float:
    """D = ½ρ·CdA·u|u|, N: a unit's aerodynamic drag in still air (its rows 6 and 8).

    Left out, it is carried by the hitch force: the tractor's (4 m² in the simulator)
    is 1.2 kN at 80 km/h, and the hitch's x row takes Xh mostly from the tractor's x
    balance."""
    return 0.5 * AIR_DENSITY * drag_area * speed * abs(speed)


def hitch_x_weight(p: RigidParams, w: float | None = None) -> float:
    """w of the hitch's x row, the share of the trailer's x balance (``SQUARE_ROWS``):
    ``w`` when the config sets it, else M1²/(M1² + M2²), the inverse-variance weight of the
    two units' x balances when their accelerometers' errors (the same m/s² on each: noise,
    pitch on a rough road) dominate, since each is multiplied by its unit's mass. 0.07 for
    the loaded trailer's 30 t behind 8 t, 0.14 for the part load's 19.6 t."""
    if w is not None:
        return float(w)
    return p.m1 * p.m1 / (p.m1 * p.m1 + p.m2 * p.m2)


def hitch_x_row(rows: Any, w: float) -> Any:
    """w·(8) − (1 − w)·(6): the hitch's x row from the nine rows of A or of b (arrays
    or, for b, a sequence of floats)."""
    return w * rows[X_TRAILER] - (1.0 - w) * rows[X_TRACTOR]


def square_rows(rows: np.ndarray, w: float) -> np.ndarray:
    """The eight rows of the square system (``SQUARE_ROWS``, with the hitch's x row at
    ``HITCH_X``) from the nine rows of A (9 × 8) or b (9)."""
    out = rows[list(SQUARE_ROWS)].astype(float)
    out[HITCH_X] = hitch_x_row(rows, w)
    return out


def square_rhs(b: Sequence[float], w: float) -> list[float]:
    """``square_rows`` of b as floats (the per-cycle path)."""
    out = [b[k] for k in SQUARE_ROWS]
    out[HITCH_X] = hitch_x_row(b, w)
    return out


def system_matrix(delta: float, theta: float, p: RigidParams, trail: float = 0.0) -> np.ndarray:
    """A(δ, θ): the 9 × 8 coefficients of uF in equations 1-9 (module docstring).

    ``trail`` (m) is the tyres' pneumatic trail: each lateral force also turns the unit
    by its aligning moment −t·Fy, which moves the force's effective point back by t.
    """
    cd, sd = math.cos(delta), math.sin(delta)
    ct, st = math.cos(theta), math.sin(theta)
    lf, lr, lh, lft, lrt = p.lf, p.lr, p.lh, p.lft, p.lrt
    t = trail
    return np.array([
        # Ffx      Frx   Ftx    Ffy      Fry   Fty    Xh         Yh
        [lf * sd, 0.0, 0.0, lf * cd - t, -lr - t, 0.0, 0.0, lh],  # 1 tractor yaw
        [p.rw, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # 2 front wheels
        [0.0, p.rw, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # 3 drive axle
        [0.0, 0.0, 0.0, 0.0, 0.0, -lrt - t, -lft * st, lft * ct],  # 4 trailer yaw
        [0.0, 0.0, p.rwt, 0.0, 0.0, 0.0, 0.0, 0.0],  # 5 trailer wheels
        [cd, 1.0, 0.0, -sd, 0.0, 0.0, -1.0, 0.0],  # 6 tractor x
        [sd, 0.0, 0.0, cd, 1.0, 0.0, 0.0, -1.0],  # 7 tractor y
        [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, ct, st],  # 8 trailer x
        [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, -st, ct],  # 9 trailer y
    ])


@dataclass(frozen=True)
class KnownTerms:
    """The measured or derived quantities on the right-hand side of equations 1-9."""

    r1_dot: float  # rad/s², tractor yaw acceleration (from the differentiator)
    r2_dot: float
    wf_dot: float  # rad/s², wheel accelerations (axle means)
    wr_dot: float
    wt_dot: float
    torque_front: float  # N m, both front wheels: −brake
    torque_rear: float  # N m, drive axle: engine through the driveline − brakes
    torque_trailer: float  # N m, all trailer wheels: −brakes
    ax1: float  # m/s², CoG accelerations in each unit's own axes
    ay1: float
    axt: float
    ayt: float
    fz_tractor_front: float  # N, vertical loads for the rolling-resistance moments
    fz_tractor_rear: float
    fz_trailer: float
    gear_ratio: float
    trailer_scrub_moment: float = 0.0  # N m, yaw moment of the tridem's spread (see below)
    speed_tractor: float = 0.0  # m/s, each unit's speed for its aerodynamic drag
    speed_trailer: float = 0.0
    spin_front: float = 1.0  # ``spin`` of each group's wheels, for the rolling resistance
    spin_rear: float = 1.0
    spin_trailer: float = 1.0


def right_hand_side(k: KnownTerms, p: RigidParams) -> np.ndarray:
    """b: the nine right-hand sides of equations 1-9 (module docstring)."""
    i_rear = p.drive_axle_inertia(k.gear_ratio)
    return np.array([
        p.iz1 * k.r1_dot,
        k.torque_front - p.i_front * k.wf_dot - p.rr1 * k.fz_tractor_front * p.rw * k.spin_front,
        k.torque_rear - i_rear * k.wr_dot - p.rr1 * k.fz_tractor_rear * p.rw * k.spin_rear,
        p.iz2 * k.r2_dot - k.trailer_scrub_moment,
        k.torque_trailer - p.i_trailer * k.wt_dot - p.rr2 * k.fz_trailer * p.rwt * k.spin_trailer,
        p.m1 * k.ax1 + aero_drag(p.drag1, k.speed_tractor),
        p.m1 * k.ay1,
        p.m2 * k.axt + aero_drag(p.drag2, k.speed_trailer),
        p.m2 * k.ayt,
    ])


def right_hand_side_floats(p: RigidParams, r1_dot: float, r2_dot: float, wf_dot: float, wr_dot: float,
                           wt_dot: float, torque_front: float, torque_rear: float, torque_trailer: float,
                           ax1: float, ay1: float, axt: float, ayt: float, fz_tractor_front: float,
                           fz_tractor_rear: float, fz_trailer: float, gear_ratio: float,
                           trailer_scrub_moment: float = 0.0, speed_tractor: float = 0.0,
                           speed_trailer: float = 0.0, spin_front: float = 1.0, spin_rear: float = 1.0,
                           spin_trailer: float = 1.0) -> list[float]:
    """``right_hand_side`` as a list of floats, the ``KnownTerms`` fields as arguments
    (the per-cycle path: no dataclass, no array)."""
    i_rear = p.drive_axle_inertia(gear_ratio)
    rho = 0.5 * AIR_DENSITY
    return [
        p.iz1 * r1_dot,
        torque_front - p.i_front * wf_dot - p.rr1 * fz_tractor_front * p.rw * spin_front,
        torque_rear - i_rear * wr_dot - p.rr1 * fz_tractor_rear * p.rw * spin_rear,
        p.iz2 * r2_dot - trailer_scrub_moment,
        torque_trailer - p.i_trailer * wt_dot - p.rr2 * fz_trailer * p.rwt * spin_trailer,
        p.m1 * ax1 + rho * p.drag1 * speed_tractor * abs(speed_tractor),
        p.m1 * ay1,
        p.m2 * axt + rho * p.drag2 * speed_trailer * abs(speed_trailer),
        p.m2 * ayt,
    ]


def paper_hitch_yaw_row(delta: float, p: RigidParams) -> tuple[np.ndarray, float]:
    """The paper's tractor yaw equation (eqs. 3-4): moments about the hitch with
    Iz = I_cog + M1·lh², which assumes no lateral acceleration at the hitch. Returned as
    (row of A, factor on ṙ1) for the benchmark that measures what that costs."""
    cd, sd = math.cos(delta), math.sin(delta)
    lfh = p.lf + p.lh
    row = np.array([lfh * sd, 0.0, 0.0, lfh * cd, -(p.lr - p.lh), 0.0, 0.0, 0.0])
    return row, p.iz1 + p.m1 * p.lh**2


HOLD_OMEGA = 0.5  # rad/s: below about this wheel speed (0.25 m/s) a brake holds rather than slides


def spin(omega: float) -> float:
    """tanh(ω/ω_h): the share of a brake's torque (gain × pressure, what its lining can
    give) and of the rolling resistance that a wheel spinning at ω rad/s feels, signed
    against the spin.

    A brake's torque is its capacity only while the lining slides over the disc; a wheel
    that has stopped is held by whatever torque the tyre's force asks, up to that
    capacity, and rolls no resistance. With the capacity in the wheel equations at a
    standstill, the wheels' forces read the brake pressure (12-45 kN per group in the
    stop of ``stop_go``) while the truth is ≈ 0, and the x-balance gate made the estimate
    *degraded* for 0.47 s at every stop. ω_h is the simulator's own regularisation of the
    same Coulomb friction (``sim.model``: tanh(2ω)); on a real truck it lies near the
    lowest speed its wheel-speed sensors resolve (1-2 km/h), a figure for instrumented
    trucks to confirm. An unknown speed (NaN) counts as spinning: the torque as before."""
    return math.tanh(omega / HOLD_OMEGA) if math.isfinite(omega) else 1.0


def wheel_torques(engine_torque_pct: float, gear_ratio: float, brake_front: float,
                  brake_rear: float, brake_trailer: float, p: RigidParams,
                  spins: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> tuple[float, float, float]:
    """(Tf, Tr, Tt) in N m from EEC1 torque and the brake torques (already summed per
    group, positive numbers): Tr = T_e·ig·i0·η − brakes (MODEL.md §1), each group's brake
    torque times its wheels' ``spin``."""
    te = engine_torque_pct / 100.0 * p.engine_reference_torque
    drive = te * gear_ratio * p.final_drive * p.efficiency if te > 0.0 else 0.0
    sf, sr, st = spins
    return -brake_front * sf, drive - brake_rear * sr, -brake_trailer * st


def cog_acceleration(f_x: float, f_y: float, r: float, r_dot: float, roll: float, pitch: float,
                     sensor: tuple[float, float, float], cog_height: float) -> tuple[float, float]:
    """(ax, ay) of a unit's centre of gravity from its accelerometer's specific force.

    The sensor sits at ``sensor`` = (x ahead of the CoG, y left, z above ground) on the
    sprung body: it reads the CoG's acceleration plus the lever-arm terms of a rotating
    body (a_P = a_G + ṙ×p + r×(r×p), in the plane: x: −ṙ·y − r²·x, y: ṙ·x − r²·y) and,
    once the body rolls by φ (left side up) and pitches by θ (nose down), gravity:
    +g·sin φ in y and −g·sin θ in x. Roll and pitch come from the caller.
    """
    x, y, _z = sensor
    ax = f_x + r_dot * y + r * r * x + G * math.sin(pitch)
    ay = f_y - r_dot * x + r * r * y - G * math.sin(roll)
    return ax, ay


def tridem_scrub_moment(r2: float, speed: float, axle_positions: np.ndarray, group_load: float,
                        cornering_coefficient: float) -> float:
    """Yaw moment of a multi-axle group's spread, N m (not in the paper's model).

    One equivalent axle at the group's centre misses that a yawing trailer drags its
    front and rear axles sideways in opposite directions: axle i at x_i from the group's
    centre gets the extra slip angle −x_i·r2/u, hence the moment −C·Σx_i²·r2/u about
    the centre, with C the cornering stiffness of one axle (≈ coefficient × its load).
    It opposes the trailer's yaw rate: ≈ 7 kN m at 0.1 rad/s and 60 km/h on a loaded tridem.
    """
    return scrub_moment(tridem_scrub_gain(axle_positions, group_load, cornering_coefficient), r2, speed)


def tridem_scrub_gain(axle_positions: np.ndarray, group_load: float, cornering_coefficient: float) -> float:
    """−C·Σx_i² of ``tridem_scrub_moment`` (N m²/rad): constant for a vehicle."""
    x = axle_positions - axle_positions.mean()
    c_axle = cornering_coefficient * group_load / len(axle_positions)
    return -c_axle * float(np.sum(x * x))


def scrub_moment(gain: float, r2: float, speed: float) -> float:
    """The scrub moment gain·r2/u (``tridem_scrub_moment``); zero below 2 m/s, where
    r2/u means nothing, or without a yaw rate or speed."""
    if not (math.isfinite(r2) and math.isfinite(speed)) or speed < 2.0:
        return 0.0
    return gain * r2 / speed


class SquareSystem:
    """The observer's eight equations (``SQUARE_ROWS``) with A's fixed sparsity used.

    Numbering: vectors of rows are in ``SQUARE_ROWS`` order (k = 0…7 ↔ equations 2, 3,
    5, 1, 7, 4, the hitch's x row, 9), vectors of unknowns in uF order; then the diagonal
    of the square matrix pairs row k with unknown k. Only cos/sin of δ and θ change from
    cycle to cycle, so ``set_angles`` is the whole per-cycle set-up and ``solve``
    eliminates the unknowns in closed form (the square system of docs/model.md, section 2):

    - the wheel equations give the longitudinal tyre forces alone: Ffx = r₀/rw,
      Frx = r₁/rw, Ftx = r₂/rwt;
    - the trailer's equations 4 and 9 give the hitch force's lateral component in
      trailer axes, Q = −Xh sinθ + Yh cosθ = (r₅ + (lrt + t) r₇)/(lft + lrt + t), and
      Fty = r₇ − Q;
    - the tractor's equations 1 and 7 give Ffy = α + β·Yh (and Fry) once Yh is known;
    - the hitch's x row w·(8) − (1 − w)·(6), with Ffy = α + β·Yh put in, and Q leave a
      2 × 2 system in Xh and Yh.

    Its determinant, rw²·rwt·(lft + lrt + t)·((lf + lr + t)·cosδ − t)·Δ with
    Δ = (w cosθ + 1 − w)·cosθ + (w sinθ + (1 − w)·β sinδ)·sinθ (1 at w = 1; ≥ 0.95 at
    |δ|, |θ| ≤ 30° for any w), vanishes only at |δ| ≈ 90°.
    ``tyrewatch.estimator.reference`` keeps the dense form (``square_rows`` of
    ``system_matrix`` and ``numpy.linalg.solve``) that the tests compare this with.
    """

    def __init__(self, p: RigidParams, trail: float = 0.0, w: float | None = None):
        self.lf, self.lh, self.lft, self.rw, self.rwt = p.lf, p.lh, p.lft, p.rw, p.rwt
        self.trail = trail
        self.w = hitch_x_weight(p, w)
        self.v = 1.0 - self.w  # the tractor's x balance's share
        self.lr_t = p.lr + trail  # rear tyres' lever arm with the aligning moment
        self.lrt_t = p.lrt + trail
        self.trailer_arm = p.lft + self.lrt_t  # lft + lrt + t
        self.tractor_arm = p.lf + self.lr_t  # lf + lr + t
        self.set_angles(0.0, 0.0)

    def set_angles(self, delta: float, theta: float) -> None:
        """The entries of A that depend on the road-wheel and articulation angles."""
        self.cd, self.sd = math.cos(delta), math.sin(delta)
        self.ct, self.st = math.cos(theta), math.sin(theta)
        self.lf_cd_t = self.lf * self.cd - self.trail  # A[0, Ffy]
        self.lf_sd = self.lf * self.sd  # A[0, Ffx]
        self.tractor_det = self.tractor_arm * self.cd - self.trail
        w, v = self.w, self.v
        self.beta = (self.lr_t - self.lh) / self.tractor_det  # ∂Ffy/∂Yh through rows 1 and 7
        self.x_xh = w * self.ct + v  # the hitch's x row's coefficients on Xh, Yh (with Ffy = α + βYh)
        self.x_yh = w * self.st + v * self.sd * self.beta
        self.hitch_det = self.x_xh * self.ct + self.x_yh * self.st  # Δ

    def apply(self, F: Sequence[float]) -> list[float]:
        """A_sq·F, the eight left-hand sides in ``SQUARE_ROWS`` order."""
        ffx, frx, ftx, ffy, fry, fty, xh, yh = F
        cd, sd, ct, st, lft = self.cd, self.sd, self.ct, self.st, self.lft
        w, v = self.w, self.v
        return [
            self.rw * ffx,  # 2 front wheels
            self.rw * frx,  # 3 drive axle
            self.rwt * ftx,  # 5 trailer wheels
            self.lf_sd * ffx + self.lf_cd_t * ffy - self.lr_t * fry + self.lh * yh,  # 1 tractor yaw
            sd * ffx + cd * ffy + fry - yh,  # 7 tractor y
            -self.lrt_t * fty - lft * st * xh + lft * ct * yh,  # 4 trailer yaw
            w * (ftx + ct * xh + st * yh) - v * (cd * ffx + frx - sd * ffy - xh),  # w·(8) − (1−w)·(6)
            fty - st * xh + ct * yh,  # 9 trailer y
        ]

    def tractor_x(self, F: Sequence[float]) -> float:
        """Equation 6's left-hand side."""
        return self.cd * F[0] + F[1] - self.sd * F[3] - F[6]

    def trailer_x(self, F: Sequence[float]) -> float:
        """Equation 8's left-hand side."""
        return F[2] + self.ct * F[6] + self.st * F[7]

    def solve(self, r: Sequence[float]) -> list[float]:
        """F with A_sq·F = r (r in ``SQUARE_ROWS`` order): the elimination above."""
        r0, r1, r2, r3, r4, r5, r6, r7 = r
        cd, sd, ct, st = self.cd, self.sd, self.ct, self.st
        ffx = r0 / self.rw
        frx = r1 / self.rw
        ftx = r2 / self.rwt
        q = (r5 + self.lrt_t * r7) / self.trailer_arm  # equations 4 and 9
        fty = r7 - q
        # Equations 1 and 7 with Yh = 0: Ffy = α + β·Yh.
        alpha = (r3 - self.lf_sd * ffx + self.lr_t * (r4 - sd * ffx)) / self.tractor_det
        x = r6 - self.w * ftx + self.v * (cd * ffx + frx - sd * alpha)  # the hitch's x row's known part
        xh = (ct * x - self.x_yh * q) / self.hitch_det
        yh = (self.x_xh * q + st * x) / self.hitch_det
        c1 = r3 - self.lf_sd * ffx - self.lh * yh  # equation 1 without the known terms
        c7 = r4 - sd * ffx + yh  # equation 7 likewise
        ffy = (c1 + self.lr_t * c7) / self.tractor_det
        fry = c7 - cd * ffy
        return [ffx, frx, ftx, ffy, fry, fty, xh, yh]

    def apply_transposed(self, u: Sequence[float]) -> list[float]:
        """A_sqᵀ·u (u in ``SQUARE_ROWS`` order, the result in uF order)."""
        u0, u1, u2, u3, u4, u5, u6, u7 = u
        cd, sd, ct, st, lft = self.cd, self.sd, self.ct, self.st, self.lft
        w, v = self.w, self.v
        return [
            self.rw * u0 + self.lf_sd * u3 + sd * u4 - v * cd * u6,
            self.rw * u1 - v * u6,
            self.rwt * u2 + w * u6,
            self.lf_cd_t * u3 + cd * u4 + v * sd * u6,
            -self.lr_t * u3 + u4,
            -self.lrt_t * u5 + u7,
            -lft * st * u5 + self.x_xh * u6 - st * u7,
            self.lh * u3 - u4 + lft * ct * u5 + w * st * u6 + ct * u7,
        ]

    def solve_transposed(self, wv: Sequence[float]) -> list[float]:
        """u with A_sqᵀ·u = wv (wv in uF order, u in ``SQUARE_ROWS`` order): the same
        elimination on the columns: the Ffy and Fry columns give u₃ = γ + ε·u₆ and u₄,
        the Fty column u₇ from u₅, then the Xh and Yh columns a 2 × 2 system in u₆ and
        (lft + lrt + t)·u₅."""
        w_ffx, w_frx, w_ftx, w_ffy, w_fry, w_fty, w_xh, w_yh = wv
        cd, sd, ct, st = self.cd, self.sd, self.ct, self.st
        w, v = self.w, self.v
        gamma = (w_ffy - cd * w_fry) / self.tractor_det
        eps = -v * sd / self.tractor_det
        arm = self.lh - self.lr_t
        ry = w_yh + w_fry - ct * w_fty - arm * gamma  # the Yh column without u₃'s known part
        rx = w_xh + st * w_fty
        c_y = w * st + arm * eps
        det = self.x_xh * ct + c_y * st
        u6 = (ct * rx + st * ry) / det
        u5 = (self.x_xh * ry - c_y * rx) / det / self.trailer_arm
        u3 = gamma + eps * u6
        u4 = w_fry + self.lr_t * u3
        u7 = w_fty + self.lrt_t * u5
        u0 = (w_ffx - self.lf_sd * u3 - sd * u4 + v * cd * u6) / self.rw
        u1 = (w_frx + v * u6) / self.rw
        u2 = (w_ftx - w * u6) / self.rwt
        return [u0, u1, u2, u3, u4, u5, u6, u7]
