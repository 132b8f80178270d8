"""Multibody dynamics of the tractor + semi-trailer, stepped at a fixed 1 ms.

Bodies and freedoms (docs/simulator.md derives every line):
- two sprung bodies (tractor, trailer), each with x, y, yaw, heave, roll and pitch,
  coupled at the fifth wheel by a stiff spring-damper in x, y, z (the plate's
  compliance) and a roll spring (the plate carries roll moment);
- five axles, each with heave and roll on its own tyres, moving horizontally with
  its body (linked at the roll centre, at hub height);
- ten wheel ends with their own spin, brake and (drive axle) differential and driveline;
- Magic-Formula tyres with combined slip and first-order relaxation of the slips.

Integration is semi-implicit (symplectic) Euler: velocities from the forces at the
current state, then positions from the new velocities; it keeps the lightly damped
wheel-hop and hitch modes (up to ~250 rad/s) stable at 1 ms without a second force
evaluation per step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tyrewatch.sim.road import RoadProfile
from tyrewatch.sim.tyre import forces as tyre_forces
from tyrewatch.sim.vehicle import AIR_DENSITY, P_ATM, G, Truck

N_AXLES = 5
N_WHEELS = 10


@dataclass
class Controls:
    """What the driver and the vehicle's controllers command this step."""

    steer_wheel_angle: float = 0.0  # rad, at the steering wheel (left +)
    engine_torque: float = 0.0  # N m, actual engine output (after the engine's lag)
    brake_pressure: np.ndarray | None = None  # kPa per wheel end (10)
    gear: int = 11  # index into Truck.gear_ratios


class TruckModel:
    """State and one-step dynamics of the simulated truck."""

    def __init__(self, truck: Truck, road: RoadProfile | None = None, speed: float = 0.0):
        self.truck = truck
        self.road = road if road is not None else RoadProfile.flat()
        tk = truck
        ax = tk.axles
        assert len(ax) == N_AXLES
        rw = tk.wheel_radius
        self.rw = rw

        # --- per-axle constants ------------------------------------------------------
        self.axle_unit = np.array([a.unit for a in ax])
        self.Ma = np.array([a.unsprung_mass for a in ax])
        self.Ia = np.array([a.roll_inertia for a in ax])
        # --- per-wheel-end constants (order: axle 0 left, axle 0 right, axle 1 left, ...)
        side = np.tile([1.0, -1.0], N_AXLES)
        self.side = side
        self.w_axle = np.repeat(np.arange(N_AXLES), 2)
        self.w_unit = self.axle_unit[self.w_axle]
        units = [tk.tractor, tk.trailer]
        sx = np.array([u.sprung_x for u in units])
        hs = np.array([u.sprung_height for u in units])
        self.hs = hs
        self.x_w = np.array([a.x for a in ax])[self.w_axle] - sx[self.w_unit]  # from sprung CoG
        self.y_w = side * np.array([a.track / 2 for a in ax])[self.w_axle]
        self.ys_w = side * np.array([a.spring_track / 2 for a in ax])[self.w_axle]
        self.d_rc = hs[self.w_unit] - rw  # sprung CoG above the roll centre (hub height)
        self.d_m = hs[self.w_unit] - np.array([u.spring_mount_height for u in units])[self.w_unit]
        self.steered = np.array([a.steered for a in ax])[self.w_axle]
        self.n_tyres = np.array([2.0 if a.twin else 1.0 for a in ax])[self.w_axle]
        self.kt = np.array([a.tyre_vertical_stiffness for a in ax])[self.w_axle]
        self.ct = np.array([a.tyre_vertical_damping for a in ax])[self.w_axle]
        self.Iw = np.array([a.wheel_inertia for a in ax])[self.w_axle]
        self.brake_gain = np.array([a.brake_gain for a in ax])[self.w_axle]
        self.area = np.array([a.bellow_area for a in ax])[self.w_axle]
        self.c_bump = np.array([a.damper_bump for a in ax])[self.w_axle]
        self.c_reb = np.array([a.damper_rebound for a in ax])[self.w_axle]
        self.tyre = tk.tyre_single
        self.sigma_x = self.tyre.sigma_x
        self.sigma_y = self.tyre.sigma_y

        # Static equilibrium at ride height: spring preloads, tyre deflections.
        loads = tk.static_loads()
        self.f_kingpin0 = loads["kingpin"]
        spring0 = np.array([loads[a.name] for a in ax])[self.w_axle]
        self.spring0 = spring0
        self.p0_abs = spring0 / self.area + P_ATM
        k = np.array([a.spring_rate for a in ax])[self.w_axle]
        n = tk.air_spring_polytropic
        self.n_poly = n
        # Air volume that gives the wanted rate at ride height: k = n·p_abs·A²/V.
        self.V0 = n * self.p0_abs * self.area**2 / k
        self.fz0 = spring0 + self.Ma[self.w_axle] * G / 2
        self.pen0 = self.fz0 / self.kt

        # Body constants (index 0 tractor, 1 trailer).
        self.ms = np.array([u.sprung_mass for u in units])
        self.Ixx = np.array([u.ixx for u in units])
        self.Iyy = np.array([u.iyy for u in units])
        self.Izz = np.array([u.izz for u in units])
        self.hitch_px = np.array([tk.tractor.hitch_x - sx[0], tk.trailer.hitch_x - sx[1]])
        self.hitch_pz = tk.fifth_wheel_height - hs
        self.drag_area = np.array([u.drag_area for u in units])
        self.drag_pz = np.array([u.drag_height for u in units]) - hs
        # Selection matrices that sum wheel-end quantities per unit / per axle.
        self.S_unit = np.zeros((2, N_WHEELS))
        self.S_unit[self.w_unit, np.arange(N_WHEELS)] = 1.0
        self.S_axle = np.zeros((N_AXLES, N_WHEELS))
        self.S_axle[self.w_axle, np.arange(N_WHEELS)] = 1.0
        self.drive_idx = np.array([2 * i + j for i, a in enumerate(ax) if a.driven for j in (0, 1)])

        self.t = 0.0
        self._init_state(speed)

    # ------------------------------------------------------------------ state
    # Body state rows (each a pair: tractor, trailer). Kept as one array so that one
    # gather spreads it over the wheel ends and one expression advances it.
    _ROWS = ("X", "Y", "psi", "z", "phi", "th", "u", "v", "r", "zd", "phid", "thd")
    _VEL = 6  # first velocity row; position row i has its rate in row i + 6 (psi: r)

    def _init_state(self, speed: float) -> None:
        tk = self.truck
        B = np.zeros((12, 2))
        # The trailer's king pin sits on the fifth wheel, straight behind.
        B[0] = [0.0, self.hitch_px[0] - self.hitch_px[1]]
        B[6] = speed
        self.B = B
        self.A = np.zeros((4, N_AXLES))  # axle heave, roll, heave rate, roll rate
        self.omega = np.full(N_WHEELS, speed / self.rw)
        self.kappa_r = np.zeros(N_WHEELS)  # relaxed slips
        self.alpha_r = np.zeros(N_WHEELS)
        # Accelerations of the last step: the axles' horizontal inertia is applied with
        # one step of lag (their mass is < 10 % of the unit's, so this is stable).
        # acc_x, acc_y, ṙ, φ̈ of each axle's unit: indices into the flattened (6, 2) rows.
        self._acc_idx = (np.array([0, 1, 2, 4])[:, None] * 2 + self.axle_unit[None, :])
        self.acc_prev = np.zeros((4, N_AXLES))
        self._inv_mass = 1.0 / np.array((self.ms, self.ms, self.Izz, self.ms, self.Ixx, self.Iyy))
        self._inv_axle = 1.0 / np.array((self.Ma, self.Ia))
        self._cosd = np.ones(N_WHEELS)
        self._sind = np.zeros(N_WHEELS)
        self._steer_idx = np.flatnonzero(self.steered)
        self._hs_hub = self.hs[self.w_unit] - self.rw
        self._hs_w = self.hs[self.w_unit]
        self._inv_iw = 1.0 / self.Iw
        self._rr_rw = tk.rolling_resistance * self.rw
        self._ST = self.S_unit.T.copy()
        self._SAT = self.S_axle.T.copy()
        self._SAU = self.S_unit[:, ::2].T.copy()  # axle → unit
        self._x_a = self.x_w[::2].copy()
        self._drc_a = self.d_rc[::2].copy()
        # A smooth road costs nothing per step.
        self._flat = not (np.any(self.road.left) or np.any(self.road.right))
        self.zroad_prev = self._road_height()
        # Any: arrays of different shapes, and tuples (hitch_world), that readers index.
        self.out: dict[str, Any] = {}
        self._evaluate(Controls(brake_pressure=np.zeros(N_WHEELS)), dt=0.0)

    def __getattr__(self, name: str) -> np.ndarray:
        # Named views of the body state (model.u, model.phi, ...), for readers.
        rows = type(self)._ROWS
        if name in rows:
            return self.__dict__["B"][rows.index(name)]
        raise AttributeError(name)

    @property
    def za(self) -> np.ndarray:
        return self.A[0]

    @property
    def pha(self) -> np.ndarray:
        return self.A[1]

    def _wheel_world_x(self) -> np.ndarray:
        B = self.B
        wu = self.w_unit
        psi = B[2, wu]
        return B[0, wu] + np.cos(psi) * self.x_w - np.sin(psi) * self.y_w

    def _road_height(self) -> np.ndarray:
        if self._flat:
            return np.zeros(N_WHEELS)
        return self.road.height(self._wheel_world_x(), self.side)

    # ------------------------------------------------------------------ dynamics
    def step(self, dt: float, c: Controls) -> None:
        """Advance the state by ``dt`` seconds under the controls ``c``."""
        self._evaluate(c, dt)
        self.t += dt

    def _evaluate(self, c: Controls, dt: float) -> None:
        tk = self.truck
        rw = self.rw
        B, A = self.B, self.A
        Bw = B[:, self.w_unit]
        Aw = A[:, self.w_axle]
        uw, vw, rw_, phidw, thdw, phad_w = Bw[6], Bw[7], Bw[8], Bw[10], Bw[11], Aw[3]
        phiw, thw = Bw[4], Bw[5]
        x_w, y_w, ys_w = self.x_w, self.y_w, self.ys_w

        # ---- wheel-end kinematics in each unit's yaw frame
        vx_c = uw - rw_ * y_w - self._hs_hub * thdw
        vy_c = vw + rw_ * x_w + self.d_rc * phidw + rw * phad_w
        delta = c.steer_wheel_angle / tk.steering_ratio
        cosd, sind = self._cosd, self._sind
        cosd[self._steer_idx] = math.cos(delta)
        sind[self._steer_idx] = math.sin(delta)
        vx_w = vx_c * cosd + vy_c * sind
        vy_w = vy_c * cosd - vx_c * sind
        vabs = np.abs(vx_w)
        vden = np.maximum(vabs, 1.0)  # slips stay finite at walking pace
        kappa = (self.omega * rw - vx_w) / vden
        alpha = -np.arctan(vy_w / vden)
        if dt > 0.0:
            # First-order transient slip (relaxation lengths), capped for stability.
            rate = (vabs + 0.5) * dt
            self.kappa_r += np.minimum(rate / self.sigma_x, 1.0) * (kappa - self.kappa_r)
            self.alpha_r += np.minimum(rate / self.sigma_y, 1.0) * (alpha - self.alpha_r)

        # ---- vertical: tyre loads and suspension forces
        zroad = self._road_height()
        zroad_d = (zroad - self.zroad_prev) / dt if dt > 0.0 else 0.0 * zroad
        self.zroad_prev = zroad
        # Rows (displacement, rate) together: axle heave/roll, body heave/roll/pitch.
        az, aph = Aw[0::2], Aw[1::2]
        pen, pend = self.pen0 - az[0] - y_w * aph[0] + zroad, zroad_d - az[1] - y_w * aph[1]
        fz = np.maximum(self.kt * pen + self.ct * pend, 0.0)
        fz *= pen > 0.0
        comp, compd = az + ys_w * aph - Bw[3::6] - ys_w * Bw[4::6] + x_w * Bw[5::6]
        vol = np.maximum(self.V0 - self.area * comp, 0.2 * self.V0)
        p_gauge = self.p0_abs * (self.V0 / vol) ** self.n_poly - P_ATM
        f_bellow = self.area * p_gauge
        f_damp = np.where(compd > 0.0, self.c_bump, self.c_reb) * compd
        fs = f_bellow + f_damp

        # ---- tyre forces
        fx_w, fy_w, mz_w = tyre_forces(fz, self.kappa_r, self.alpha_r, self.tyre,
                                       n_tyres=self.n_tyres)
        fx_b = fx_w * cosd - fy_w * sind
        fy_b = fx_w * sind + fy_w * cosd

        # ---- wheel spin: brakes and rolling resistance oppose the spin
        bp = c.brake_pressure if c.brake_pressure is not None else 0.0
        spin = np.tanh(self.omega * 2.0)
        t_brake = self.brake_gain * bp * spin
        t_net = -t_brake - rw * fx_w - self._rr_rw * fz * spin
        omega_dot = t_net * self._inv_iw
        ratio = tk.gear_ratios[c.gear] * tk.final_drive_ratio
        t_drive = c.engine_torque * ratio * tk.driveline_efficiency
        # Open differential: equal torque to both sides; the driveline's inertia acts on
        # their mean speed only.
        dl, dr = self.drive_idx
        iw_l, iw_r = self.Iw[dl], self.Iw[dr]
        tn_l, tn_r = float(t_net[dl]), float(t_net[dr])
        mean_dot = (t_drive + tn_l + tn_r) / (iw_l + iw_r + tk.driveline_inertia * ratio**2)
        diff_dot = (tn_l - tn_r) / (iw_l + iw_r)
        omega_dot[dl] = mean_dot + diff_dot
        omega_dot[dr] = mean_dot - diff_dot

        # ---- sums per unit and per axle, one product each
        per_wheel = np.array((
            fx_b, fy_b, fs,
            (ys_w + phiw * self.d_m) * fs + self.d_rc * fy_b,  # roll moment
            -self._hs_w * fx_b - (x_w - thw * self.d_m) * fs,  # pitch moment
            x_w * fy_b - y_w * fx_b + mz_w,  # yaw moment
        ))
        (Fx, Fy, Fz, Mx, My, Mz) = (per_wheel @ self._ST).tolist()
        fz_a, fs_a, m_a = np.array((fz, fs, y_w * fz - ys_w * fs + rw * fy_b)) @ self._SAT

        # Axle horizontal inertia (lagged one step), reaching the body at the roll centre.
        au = self.axle_unit
        ap = self.acc_prev
        r_a = B[8, au]
        finx = -self.Ma * (ap[0] - r_a * r_a * self._x_a)
        finy = -self.Ma * (ap[1] + ap[2] * self._x_a + self._drc_a * ap[3])
        (iFx, iFy, iMx, iMy, iMz) = (np.array((
            finx, finy, self._drc_a * finy, -self._drc_a * finx, self._x_a * finy,
        )) @ self._SAU).tolist()

        # ---- the fifth wheel (scalars): force of the tractor on the trailer
        (X1, X2), (Y1, Y2), (ps1, ps2), (z1, z2), (ph1, ph2), (th1, th2), (u1, u2), (v1, v2), \
            (r1, r2), (zd1, zd2), (phd1, phd2), (thd1, thd2) = B.tolist()
        px1, px2 = self.hitch_px.tolist()
        pz1, pz2 = self.hitch_pz.tolist()
        c1, s1, c2, s2 = math.cos(ps1), math.sin(ps1), math.cos(ps2), math.sin(ps2)
        hx1, hy1 = px1 + th1 * pz1, -ph1 * pz1  # hitch points, rolled and pitched
        hx2, hy2 = px2 + th2 * pz2, -ph2 * pz2
        dX = (X1 + c1 * hx1 - s1 * hy1) - (X2 + c2 * hx2 - s2 * hy2)
        dY = (Y1 + s1 * hx1 + c1 * hy1) - (Y2 + s2 * hx2 + c2 * hy2)
        dZ = (z1 - th1 * px1) - (z2 - th2 * px2)  # from ride height: both at the plate
        vx1, vy1 = u1 + thd1 * pz1, v1 + r1 * px1 - phd1 * pz1
        vx2, vy2 = u2 + thd2 * pz2, v2 + r2 * px2 - phd2 * pz2
        dVX = (c1 * vx1 - s1 * vy1) - (c2 * vx2 - s2 * vy2)
        dVY = (s1 * vx1 + c1 * vy1) - (s2 * vx2 + c2 * vy2)
        dVZ = (zd1 - thd1 * px1) - (zd2 - thd2 * px2)
        kh, ch = tk.hitch_stiffness, tk.hitch_damping
        fhX = kh * dX + ch * dVX
        fhY = kh * dY + ch * dVY
        fhZ = self.f_kingpin0 + tk.hitch_vertical_stiffness * dZ + tk.hitch_vertical_damping * dVZ
        f1x, f1y = -(c1 * fhX + s1 * fhY), -(-s1 * fhX + c1 * fhY)  # on the tractor
        f2x, f2y = c2 * fhX + s2 * fhY, -s2 * fhX + c2 * fhY  # on the trailer
        cdp = math.cos(ps2 - ps1)
        m5 = (tk.fifth_wheel_roll_stiffness * (ph2 * cdp - ph1)
              + tk.fifth_wheel_roll_damping * (phd2 * cdp - phd1))
        da1, da2 = self.drag_area.tolist()
        dz1, dz2 = self.drag_pz.tolist()
        drag1 = 0.5 * AIR_DENSITY * da1 * u1 * abs(u1)
        drag2 = 0.5 * AIR_DENSITY * da2 * u2 * abs(u2)
        ms1, ms2 = self.ms.tolist()

        # ---- Newton-Euler of the sprung bodies, about each CoG (small roll and pitch:
        # the spring mounts and the king pin move sideways with roll: the m·g·h·φ term)
        fx1 = Fx[0] + iFx[0] + f1x - drag1
        fx2 = Fx[1] + iFx[1] + f2x - drag2
        fy1 = Fy[0] + iFy[0] + f1y
        fy2 = Fy[1] + iFy[1] + f2y
        fzb1 = Fz[0] - fhZ - ms1 * G
        fzb2 = Fz[1] + fhZ - ms2 * G
        mx1 = Mx[0] + iMx[0] + hy1 * -fhZ - pz1 * f1y + m5
        mx2 = Mx[1] + iMx[1] + hy2 * fhZ - pz2 * f2y - m5 * cdp
        my1 = My[0] + iMy[0] + pz1 * f1x - hx1 * -fhZ - dz1 * drag1
        my2 = My[1] + iMy[1] + pz2 * f2x - hx2 * fhZ - dz2 * drag2
        mz1 = Mz[0] + iMz[0] + hx1 * f1y - hy1 * f1x
        mz2 = Mz[1] + iMz[1] + hx2 * f2y - hy2 * f2x
        # Rows: acc_x, acc_y (inertial, = u̇ − vr, v̇ + ur), ṙ, z̈, φ̈, θ̈.
        acc = np.array((
            (fx1, fx2, fy1, fy2, mz1, mz2, fzb1, fzb2, mx1, mx2, my1, my2),
        )).reshape(6, 2) * self._inv_mass
        aacc = np.array(((fz_a - fs_a - self.Ma * G), m_a)) * self._inv_axle

        self.out = {
            "fz": fz, "fx_w": fx_w, "fy_w": fy_w, "fs": fs, "f_bellow": f_bellow,
            "f_damp": f_damp, "p_bellow": p_gauge, "kappa": kappa, "alpha": alpha,
            "hitch_world": (fhX, fhY, fhZ), "acc": acc, "delta": delta,
            "t_brake": t_brake, "t_drive_axle": t_drive,
        }
        if dt <= 0.0:
            return

        # ---- semi-implicit Euler: velocities first, positions from the new velocities
        self.acc_prev = acc.ravel()[self._acc_idx]
        Bn = np.empty_like(B)
        rates = acc.copy()
        rates[0] += B[7] * B[8]  # u̇ = acc_x + v r
        rates[1] -= B[6] * B[8]  # v̇ = acc_y − u r
        Bn[6:] = B[6:] + dt * rates
        Bn[2:6] = B[2:6] + dt * Bn[8:]
        cp, sp = np.cos(B[2]), np.sin(B[2])
        un, vn = Bn[6], Bn[7]
        Bn[0] = B[0] + dt * (un * cp - vn * sp)
        Bn[1] = B[1] + dt * (un * sp + vn * cp)
        self.B = Bn
        An = np.empty_like(A)
        An[2:] = A[2:] + dt * aacc
        An[:2] = A[:2] + dt * An[2:]
        self.A = An
        self.omega = self.omega + dt * omega_dot

    # ------------------------------------------------------------------ diagnostics
    def articulation(self) -> float:
        """θ = ψ_trailer − ψ_tractor, wrapped to (−π, π]."""
        d = self.psi[1] - self.psi[0]
        return math.atan2(math.sin(d), math.cos(d))

    def energy(self, gear: int = 11) -> float:
        """Total mechanical energy (J): kinetic, gravity, tyre, air-spring, hitch springs.

        Used by the tests to show that free coasting never creates energy.
        """
        tk = self.truck
        ratio = tk.gear_ratios[gear] * tk.final_drive_ratio
        ke = 0.5 * np.sum(self.ms * (self.u**2 + self.v**2 + self.zd**2))
        ke += 0.5 * np.sum(self.Ixx * self.phid**2 + self.Iyy * self.thd**2 + self.Izz * self.r**2)
        ua, va = self.u[self.axle_unit], self.v[self.axle_unit]
        ke += 0.5 * np.sum(self.Ma * (ua**2 + va**2 + self.A[2] ** 2) + self.Ia * self.A[3] ** 2)
        ke += 0.5 * np.sum(self.Iw * self.omega**2)
        di = self.drive_idx
        ke += 0.5 * tk.driveline_inertia * (ratio * self.omega[di].mean()) ** 2
        pe = np.sum(self.ms * G * self.z) + np.sum(self.Ma * G * self.za)
        wa = self.w_axle
        pen = self.pen0 + self.zroad_prev - (self.za[wa] + self.y_w * self.pha[wa])
        pe += np.sum(np.where(pen > 0, 0.5 * self.kt * pen**2, 0.0))
        wu = self.w_unit
        comp = (self.za[wa] + self.ys_w * self.pha[wa]) - (
            self.z[wu] + self.ys_w * self.phi[wu] - self.x_w * self.th[wu])
        n = self.n_poly
        vol = self.V0 - self.area * comp
        pe += np.sum(self.p0_abs * self.V0**n / (n - 1) * (vol ** (1 - n) - self.V0 ** (1 - n))
                     - P_ATM * self.area * comp)
        cpsi, spsi = np.cos(self.psi), np.sin(self.psi)
        px, pz = self.hitch_px, self.hitch_pz
        hx_b = px + self.th * pz
        hy_b = -self.phi * pz
        hX = self.X + cpsi * hx_b - spsi * hy_b
        hY = self.Y + spsi * hx_b + cpsi * hy_b
        hZ = self.z - self.th * px
        dz = hZ[0] - hZ[1]
        pe += 0.5 * tk.hitch_stiffness * ((hX[0] - hX[1]) ** 2 + (hY[0] - hY[1]) ** 2)
        pe += 0.5 * tk.hitch_vertical_stiffness * dz**2 + self.f_kingpin0 * dz
        dphi = self.phi[1] * math.cos(self.psi[1] - self.psi[0]) - self.phi[0]
        pe += 0.5 * tk.fifth_wheel_roll_stiffness * dphi**2
        return float(ke + pe)
