"""Vertical force on every wheel end, load-transfer ratios and the rollover warning.

MODEL.md §4 (the paper's axle roll model, eqs. 16-17), written in ISO 8855 axes
(x forward, y left, z up, roll positive left side up). Pure numerics: numbers in,
numbers out, SI units (N, m, kg, Pa gauge, s); no I/O and nothing from ``tyrewatch.sim``.
docs/vertical.md derives every line and gives the measured accuracy.

Per axle (free body of the axle with its wheels; roll centre = axle CoG at hub height r):

    heave  Fz,l + Fz,r = Fs,l + Fs,r + Ma·g + Ma·a_hop                      (eq. 16)
    roll   ℓ(Fz,l − Fz,r) = ℓs(Fs,l − Fs,r) − r·Fy + Ia·φ̈a                  (eq. 17, ISO)

with Fs the suspension force of each side (air spring + damper), ℓ = track/2,
ℓs = spring_track/2 and Fy the axle's lateral tyre force in its unit's axes. The paper
prints eq. 17 with ``+ Fy·r``: that is its y-to-the-right convention (δ positive to the
right, MODEL.md §1). Under ISO a positive (leftward) Fy in a left turn must load the
RIGHT wheels, so the sign of r·Fy is minus.

What the bellow pressure does not see, and what is done about it:
- the damper force: from the rate of the air spring's stroke, which its pressure gives
  (polytropic gas law; ``normalised_stroke``, ``damper_force_from_pressure_rate``),
  filtered between the 20 ms samples by ``BellowPressureFilter``; needs each axle's
  damper-to-spring ratio c/k, from the optional [[axle]] keys ``spring_rate``,
  ``damper_bump`` and ``damper_rebound`` (``AxleGeometry.damper_time_constant``; None =
  no compensation). Faded out on a rough
  road, where it does harm (``VerticalForces``);
- the axle's hop and roll accelerations (a_hop, φ̈a): not measured; optional inputs,
  zero by default. They are what limits the wheel loads on a rough road
  (docs/vertical.md).

The trailer's group force Fty is split over its axles by their slip angles
(``split_trailer_by_slip``), not equally as in the paper.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

G = 9.81  # m/s²
P_ATM = 101_325.0  # Pa, to turn the gauge pressures of ASC4 / TRLR_SUSP into absolute ones
POLYTROPIC = 1.3  # air spring's polytropic exponent at the body's frequencies (1.0 isothermal, 1.4 adiabatic)

AXLE_NAMES = ("front", "rear", "trailer1", "trailer2", "trailer3")  # INTERFACE.md §3 order
N_AXLES = 5
#: Bellow-pressure innovation RMS (Pa) above which an axle counts as on a rough road and
#: its damper term starts to fade out (gone at 10 kPa: VerticalForces.rough_threshold); 4
#: and 7 σ of the sensor noise. The bundled smooth-road runs stay below 4 kPa,
#: straight_rough is above 15.
ROUGH_ROAD_PA = 6.0e3
N_WHEELS = 10  # wheel ends, ordered (axle 0 left, axle 0 right, axle 1 left, ...)

NONE, CAUTION, WARNING = 0, 1, 2  # TFE_STATUS rollover field

# Trailer split: an axle's cornering stiffness per newton of its vertical load, 1/rad.
# The same value the yaw-plane model uses for the tridem's scrub moment (core.py).
CORNERING_COEFFICIENT = 5.5
# Largest lateral force an axle can take, as a fraction of its load (the split clips to it).
FRICTION_LIMIT = 0.8


# ----------------------------------------------------------------------------- geometry
def _unit_name(unit: Any) -> str:
    if unit in ("tractor", 0):
        return "tractor"
    if unit in ("trailer", 1):
        return "trailer"
    raise ValueError(f"axle unit must be 'tractor' or 'trailer', not {unit!r}")


@dataclass(frozen=True)
class AxleGeometry:
    """One axle as the roll model needs it (INTERFACE.md §3 [[axle]] plus the wheel radius).

    ``wheel_radius`` is the roll-centre height: the config has no roll-centre key and the
    bundled trucks have their roll centres at hub height. ``damper_time_constant`` =
    (bump, rebound) damper coefficient per side divided by the air spring's rate per side
    at ride height, s, from the optional [[axle]] keys (``from_axle``); None switches the
    damper compensation off for this axle.
    """

    name: str
    # "tractor" | "trailer" (0 and 1 are accepted and made those: the annotation says so,
    # because a mypyc-compiled dataclass enforces it at construction).
    unit: str | int
    position: float  # m ahead (+) / behind (−) of its unit's CoG
    mass: float  # kg, unsprung
    roll_inertia: float  # kg m², about its roll axis
    track: float  # m, 2ℓ
    spring_track: float  # m, 2ℓs
    bellow_area: float  # m², effective area of one side's suspension
    wheel_radius: float  # m, roll-centre height r
    damper_time_constant: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "unit", _unit_name(self.unit))
        for key in ("track", "spring_track", "bellow_area", "wheel_radius"):
            if not getattr(self, key) > 0.0:
                raise ValueError(f"axle {self.name}: {key} must be positive")
        if self.damper_time_constant is not None:
            bump, rebound = (float(x) for x in self.damper_time_constant)
            if bump < 0.0 or rebound < 0.0:
                raise ValueError(f"axle {self.name}: damper time constants must be >= 0")
            object.__setattr__(self, "damper_time_constant", (bump, rebound))

    @classmethod
    def from_axle(cls, axle: Any, wheel_radius: float,
                  damper_time_constant: tuple[float, float] | None = None) -> AxleGeometry:
        """From any object with the [[axle]] attributes (name, unit, position, mass,
        roll_inertia, track, spring_track, bellow_area); ``wheel_radius`` from its unit's
        table. If the object also has ``damper_bump``, ``damper_rebound`` and
        ``spring_rate`` (N s/m, N s/m, N/m per side) and no time constant is given, the
        time constants are taken from them."""
        if damper_time_constant is None:
            bump, reb, k = (getattr(axle, n, None) for n in ("damper_bump", "damper_rebound", "spring_rate"))
            if bump is not None and reb is not None and k:
                damper_time_constant = (float(bump) / float(k), float(reb) / float(k))
        return cls(
            name=str(getattr(axle, "name", "")), unit=_unit_name(axle.unit),
            position=float(axle.position), mass=float(axle.mass),
            roll_inertia=float(axle.roll_inertia), track=float(axle.track),
            spring_track=float(axle.spring_track),
            bellow_area=float(axle.bellow_area), wheel_radius=float(wheel_radius),
            damper_time_constant=damper_time_constant,
        )


class AxleArrays:
    """The five axles (INTERFACE.md order) as arrays, with the roll model's coefficients.

    Eqs. 16-17 are linear, so all ten wheel loads are one affine map of the ten
    suspension forces and the five axle lateral forces:
    ``Fz = K_s·Fs + K_y·Fy + ½·Ma·g`` (built from the named functions below, checked
    against them by the tests).
    """

    def __init__(self, axles: Sequence[AxleGeometry]):
        axles = tuple(axles)
        if len(axles) != N_AXLES:
            raise ValueError(f"expected {N_AXLES} axles (front, rear, trailer1..3), got {len(axles)}")
        units = [a.unit for a in axles]
        if units != ["tractor", "tractor", "trailer", "trailer", "trailer"]:
            raise ValueError(f"axle units must be tractor, tractor, trailer x3 in order, got {units}")
        self.axles = axles
        f = np.array
        self.mass = f([a.mass for a in axles])
        self.roll_inertia = f([a.roll_inertia for a in axles])
        self.half_track = f([a.track / 2 for a in axles])
        self.half_spring_track = f([a.spring_track / 2 for a in axles])
        self.roll_centre = f([a.wheel_radius for a in axles])
        self.position = f([a.position for a in axles])
        self.area = np.repeat([a.bellow_area for a in axles], 2)  # per wheel end
        self.unit = np.array([0 if a.unit == "tractor" else 1 for a in axles])
        self.trailer = np.flatnonzero(self.unit == 1)
        tau = [a.damper_time_constant or (0.0, 0.0) for a in axles]
        self.tau_bump = np.repeat([t[0] for t in tau], 2)
        self.tau_rebound = np.repeat([t[1] for t in tau], 2)
        self.has_damper = any(a.damper_time_constant is not None for a in axles)
        # Fz,l = ½[(1 + ℓs/ℓ)Fs,l + (1 − ℓs/ℓ)Fs,r − (r/ℓ)Fy + Ma g], Fz,r mirrored.
        ratio = self.half_spring_track / self.half_track
        ks = np.zeros((N_WHEELS, N_WHEELS))
        ky = np.zeros((N_WHEELS, N_AXLES))
        for i in range(N_AXLES):
            lw, rw = 2 * i, 2 * i + 1
            ks[lw, lw] = ks[rw, rw] = 0.5 * (1.0 + ratio[i])
            ks[lw, rw] = ks[rw, lw] = 0.5 * (1.0 - ratio[i])
            ky[lw, i] = -0.5 * self.roll_centre[i] / self.half_track[i]
            ky[rw, i] = +0.5 * self.roll_centre[i] / self.half_track[i]
        self.ks_t = ks.T.copy()  # row vectors times the transposes: fs @ ks_t
        self.ky_t = ky.T.copy()
        self.fz_unsprung = np.repeat(0.5 * self.mass * G, 2)
        # Per axle (K_s,ll = K_s,rr, K_s,lr = K_s,rl, K_y,l, K_y,r, ½Ma·g) for the scalar form.
        self.wheel_coefficients = [
            (float(ks[2 * i, 2 * i]), float(ks[2 * i, 2 * i + 1]), float(ky[2 * i, i]),
             float(ky[2 * i + 1, i]), float(self.fz_unsprung[2 * i])) for i in range(N_AXLES)]
        self.area_list = self.area.tolist()
        self.tau_bump_list = self.tau_bump.tolist()
        self.tau_rebound_list = self.tau_rebound.tolist()
        self.unit_list = self.unit.tolist()
        self.side = np.tile([1.0, -1.0], N_AXLES)
        self.unit_of_wheel = np.repeat(self.unit, 2)
        # Plain lists for the per-cycle scalar code (numpy costs ~1 µs a call on 3 elements).
        self.trailer_list = self.trailer.tolist()
        self.trailer_positions = self.position[self.trailer].tolist()
        self.mass_list = self.mass.tolist()
        self.unit_axles = ([i for i in range(N_AXLES) if self.unit[i] == 0],
                           [i for i in range(N_AXLES) if self.unit[i] == 1])

    @classmethod
    def from_config(cls, axles: Iterable[Any], wheel_radius_tractor: float,
                    wheel_radius_trailer: float,
                    damper_time_constants: Sequence[tuple[float, float] | None] | None = None,
                    ) -> AxleArrays:
        """From the config's [[axle]] objects and the two units' wheel radii."""
        axles = list(axles)
        taus = list(damper_time_constants) if damper_time_constants is not None else [None] * len(axles)
        return cls([
            AxleGeometry.from_axle(a, wheel_radius_tractor if _unit_name(a.unit) == "tractor"
                                   else wheel_radius_trailer, tau)
            for a, tau in zip(axles, taus, strict=True)
        ])


# ----------------------------------------------------------------------------- equations
def suspension_force(p_gauge: Any, bellow_area: Any) -> Any:
    """Air-spring force of one side, N: gauge pressure (Pa) × effective area (m²).

    MODEL.md §4, "Fs = bellow gauge pressure × effective area". This is the air spring
    only: the damper's force is not in the pressure (``damper_force_from_pressure_rate``).
    """
    return p_gauge * bellow_area


def damper_force_from_pressure_rate(p_rate: Any, p_gauge: Any, p_ride: Any, bellow_area: Any,
                                    tau_bump: Any, tau_rebound: Any,
                                    polytropic: float = POLYTROPIC) -> Any:
    """Damper force of one side, N (positive pushes the axle down like the spring does).

    The air spring is polytropic, p_abs·V^n = const with V = V0 − A·c (c = compression),
    so ṗ = n·p_abs·A·ċ/V and, with the spring rate at ride height k0 = n·p0·A²/V0,

        ċ = (A/k0)·ṗ·(p0/p_abs)^(1 + 1/n),     F_damper = c_d·ċ = τ·A·ṗ·(p0/p_abs)^(1 + 1/n)

    with τ = c_d/k0 (``tau_bump`` when compressing, ṗ > 0; ``tau_rebound`` otherwise) and
    p0 the absolute pressure at ride height (``p_ride`` is its gauge value). The factor
    (p0/p_abs)^(1+1/n) matters: an unloaded side at half its ride pressure has a spring
    twice as soft, so the same ṗ means twice the stroke rate.
    Pressures are gauge, Pa; ``p_rate`` in Pa/s.
    """
    p_abs = np.maximum(p_gauge + P_ATM, 0.1 * P_ATM)
    factor = ((p_ride + P_ATM) / p_abs) ** (1.0 + 1.0 / polytropic)
    tau = np.where(p_rate > 0.0, tau_bump, tau_rebound)
    return tau * bellow_area * p_rate * factor


def axle_load_sum(fs_left: Any, fs_right: Any, mass: Any, a_hop: Any = 0.0) -> Any:
    """Fz,l + Fz,r, N: the axle's heave balance (paper eq. 16, same sign in ISO).

    Ma·z̈a = Fz,l + Fz,r − Fs,l − Fs,r − Ma·g, z up: the tyres carry the suspension
    forces, the axle's weight and its hop inertia (``a_hop`` = z̈a, m/s², not measured).
    """
    return fs_left + fs_right + mass * (G + a_hop)


def axle_load_difference(fs_left: Any, fs_right: Any, fy_axle: Any, half_track: Any,
                         half_spring_track: Any, roll_centre: Any, roll_inertia: Any = 0.0,
                         roll_acc: Any = 0.0) -> Any:
    """Fz,l − Fz,r, N: the axle's roll balance about its roll centre (paper eq. 17, ISO signs).

    Ia·φ̈a = ℓ(Fz,l − Fz,r) − ℓs(Fs,l − Fs,r) + r·Fy, roll positive left side up. The lateral
    force acts at the ground, r below the roll centre: a leftward Fy (> 0, left turn)
    rolls the axle to the right and loads the right wheels. The paper's eq. 17 has
    ``+ Fy·r`` on the side of Fz,r·ℓ, i.e. ℓ(Fz,l − Fz,r) = … + r·Fy: right for y to the
    right, wrong in ISO axes. ``roll_acc`` = φ̈a (rad/s², not measured).
    """
    return (half_spring_track * (fs_left - fs_right) - roll_centre * fy_axle
            + roll_inertia * roll_acc) / half_track


def left_right(total: Any, difference: Any) -> tuple[Any, Any]:
    """(Fz,l, Fz,r) from their sum and difference."""
    return 0.5 * (total + difference), 0.5 * (total - difference)


def front_axle_lateral_force(fx_front: Any, fy_front: Any, delta: Any) -> Any:
    """Lateral force of the steered axle in tractor axes, N: Ffx·sinδ + Ffy·cosδ.

    ``fx_front``, ``fy_front`` in the steered wheel's axes (TFE_LAT/TFE_LON), δ the road-wheel
    angle, positive to the left (MODEL.md §1).
    """
    if isinstance(delta, float):
        return fx_front * math.sin(delta) + fy_front * math.cos(delta)
    return fx_front * np.sin(delta) + fy_front * np.cos(delta)


def load_transfer_ratio(fz_left: Any, fz_right: Any) -> float:
    """(ΣFz,right − ΣFz,left) / ΣFz over the given wheel ends (INTERFACE.md §2 ``ltr_*``).

    Positive when the right side carries more (a left turn); ±1 when one side is lifted.
    NaN if the total is not positive.
    """
    left = float(np.sum(fz_left))
    right = float(np.sum(fz_right))
    total = left + right
    return (right - left) / total if total > 0.0 else math.nan


# ----------------------------------------------------------------------------- trailer split
def split_trailer_equal(fy_trailer: float, n_axles: int = 3) -> np.ndarray:
    """The paper's split: Fty / n on every axle of the group."""
    return np.full(n_axles, fy_trailer / n_axles)


def split_trailer_by_load(fy_trailer: float, axle_loads: Any) -> np.ndarray:
    """Fty in proportion to the axles' vertical loads (equal slip angles, C ∝ load)."""
    w = np.maximum(np.asarray(axle_loads, dtype=float), 0.0)
    total = w.sum()
    if not total > 0.0:
        return split_trailer_equal(fy_trailer, w.size)
    return fy_trailer * w / total


def split_trailer_by_slip(fy_trailer: float, axle_loads: Any, positions: Any, yaw_rate: float,
                          speed: float, cornering_coefficient: float = CORNERING_COEFFICIENT,
                          friction_limit: float = FRICTION_LIMIT, min_speed: float = 1.0,
                          ) -> np.ndarray:
    """Fty over the group's axles by their slip angles: ``split_by_slip`` as an array."""
    return np.array(split_by_slip(fy_trailer, axle_loads, positions, yaw_rate, speed,
                                  cornering_coefficient, friction_limit, min_speed))


def split_by_slip(fy_trailer: float, axle_loads: Any, positions: Any, yaw_rate: float,
                  speed: float, cornering_coefficient: float = CORNERING_COEFFICIENT,
                  friction_limit: float = FRICTION_LIMIT, min_speed: float = 1.0,
                  ) -> list[float]:
    """Fty over the group's axles by their slip angles (linear tyres, stiffness ∝ load).

    A rigid trailer yawing at r2 gives axle i (at x_i from the CoG, + ahead) the slip angle
    α_i = −(v + x_i·r2)/u = α0 − x_i·r2/u. With F_i = C_i·α_i, C_i = coefficient × load_i,
    and ΣF_i = Fty fixing the unknown α0 (so the trailer's lateral velocity v is not needed):

        F_i = (C_i/ΣC)·Fty + C_i·(r2/u)·(x̄ − x_i),     x̄ = ΣC_i·x_i / ΣC

    In a left turn (r2 > 0) the rear axle (smallest x) takes more than its share: the
    tridem scrubs. Only the second term needs the absolute cornering stiffness. Each
    axle is clipped to ±friction_limit × its load and what the clip removed goes to the
    axles with room left, in proportion to load (a tight, slow turn would otherwise ask
    the end axles for more than friction allows). ``speed`` below ``min_speed`` (m/s) is
    taken as ``min_speed``.
    """
    # Plain floats (three axles), negative loads as zero; a conditional rather than max():
    # the same value (NaN and −0.0 included) at a fraction of the call's cost.
    w = [0.0 if wi < 0.0 else wi for wi in map(float, axle_loads)]
    x = list(map(float, positions))
    w_sum = sum(w)
    if not w_sum > 0.0:  # also NaN loads
        return [fy_trailer / len(w)] * len(w)  # split_trailer_equal
    u = math.copysign(max(abs(speed), min_speed), speed)
    q = cornering_coefficient * yaw_rate / u  # C_i·r2/u = q·load_i
    if not math.isfinite(q):
        q = 0.0
    x_bar = sum(wi * xi for wi, xi in zip(w, x, strict=True)) / w_sum
    f = [wi / w_sum * fy_trailer + q * wi * (x_bar - xi) for wi, xi in zip(w, x, strict=True)]
    limit = [friction_limit * wi for wi in w]
    tol = 1e-9 * (1.0 + abs(fy_trailer))
    if all(-li <= fi <= li for fi, li in zip(f, limit, strict=True)) and abs(fy_trailer - sum(f)) <= tol:
        return f  # nothing to clip: what the loop below returns after its first pass
    rest = 0.0
    for _ in range(len(w)):  # clip, hand what was cut to the axles that have room, repeat
        f = [min(max(fi, -li), li) for fi, li in zip(f, limit, strict=True)]
        rest = fy_trailer - sum(f)
        room = [wi if (rest > 0.0 and fi < li) or (rest < 0.0 and fi > -li) else 0.0
                for fi, wi, li in zip(f, w, limit, strict=True)]
        room_sum = sum(room)
        if abs(rest) <= 1e-9 * (1.0 + abs(fy_trailer)) or room_sum == 0.0:
            break
        f = [fi + rest * ri / room_sum for fi, ri in zip(f, room, strict=True)]
    else:
        rest = fy_trailer - sum(f)
    if abs(rest) > 1e-9 * (1.0 + abs(fy_trailer)):  # more than friction allows: by load
        f = [fi + rest * wi / w_sum for fi, wi in zip(f, w, strict=True)]
    return f


# ----------------------------------------------------------------------------- all ten wheels
def wheel_vertical_forces(axles: AxleArrays, fs: Any, fy_axle: Any, a_hop: Any = None,
                          roll_acc: Any = None) -> np.ndarray:
    """Vertical road force on the ten wheel ends, N (order front l/r, rear l/r, trailer1..3 l/r).

    ``fs``: the ten suspension forces (air spring + damper, N, same order); ``fy_axle``: the
    five axles' lateral forces in their unit's axes (front: ``front_axle_lateral_force``;
    trailer axles: a split of Fty); ``a_hop``/``roll_acc``: five axle heave (m/s²) and roll
    (rad/s²) accelerations if known. Eqs. 16-17 per axle, as one matrix product; both
    arguments may carry leading dimensions (..., 10) and (..., 5).
    """
    fs = np.asarray(fs, dtype=float)
    fy_axle = np.asarray(fy_axle, dtype=float)
    bad_axle = ~np.isfinite(fs[..., 0::2]) | ~np.isfinite(fs[..., 1::2]) | ~np.isfinite(fy_axle)
    missing = np.repeat(bad_axle, 2, axis=-1)
    if np.any(missing):
        # An axle without pressures (its group stale) must not turn the others' loads
        # into NaN through the matrix product (NaN × 0 is NaN): zero it, then mark it.
        fz = (np.where(missing, 0.0, fs) @ axles.ks_t
              + np.where(np.isfinite(fy_axle), fy_axle, 0.0) @ axles.ky_t + axles.fz_unsprung)
        fz = np.where(missing, np.nan, fz)
    else:
        fz = fs @ axles.ks_t + fy_axle @ axles.ky_t + axles.fz_unsprung
    if a_hop is not None:
        fz = fz + np.repeat(0.5 * axles.mass * np.asarray(a_hop), 2, axis=-1)
    if roll_acc is not None:
        m = axles.roll_inertia * np.asarray(roll_acc) / axles.half_track
        fz = fz + 0.5 * np.repeat(m, 2, axis=-1) * axles.side
    return fz


def wheel_vertical_forces_list(axles: AxleArrays, fs: Sequence[float], fy_axle: Sequence[float]
                               ) -> list[float]:
    """``wheel_vertical_forces`` for one cycle in plain floats (no hop or roll inputs):
    per axle Fz,l = K_s,ll·Fs,l + K_s,lr·Fs,r + K_y,l·Fy + ½Ma·g and Fz,r mirrored, the
    same coefficients as the matrix form; an axle with a non-finite input gets NaN."""
    isfinite = math.isfinite
    out = []
    for i, (kd, ko, kyl, kyr, unsprung) in enumerate(axles.wheel_coefficients):
        fl, fr, fy = fs[2 * i], fs[2 * i + 1], fy_axle[i]
        if isfinite(fl) and isfinite(fr) and isfinite(fy):
            out += [(kd * fl + ko * fr) + kyl * fy + unsprung, (ko * fl + kd * fr) + kyr * fy + unsprung]
        else:
            out += [math.nan, math.nan]
    return out


def axle_loads_from_suspension(axles: AxleArrays, fs: Any) -> np.ndarray:
    """Fz,l + Fz,r of each of the five axles (eq. 16 without a_hop), N."""
    fs = np.asarray(fs)
    return fs[..., 0::2] + fs[..., 1::2] + axles.mass * G


def unit_load_transfer_ratios(axles: AxleArrays, fz: Any) -> tuple[float, float]:
    """(ltr_tractor, ltr_trailer) of ten wheel loads.

    Every trailer axle has the same ℓ and r here, so ltr_trailer does not depend on how
    Fty is split: Σ(Fz,r − Fz,l) = Σ(−ℓs·ΔFs + r·Fy_i)/ℓ = (−ℓs·ΣΔFs + r·Fty)/ℓ.
    """
    return unit_ltr_of_list(axles, np.asarray(fz, dtype=float).tolist())


def unit_ltr_of_list(axles: AxleArrays, v: Sequence[float]) -> tuple[float, float]:
    """``unit_load_transfer_ratios`` of ten wheel loads given as plain floats."""
    out = []
    for axle_idx in axles.unit_axles:
        left = right = 0.0
        for i in axle_idx:
            left += v[2 * i]
            right += v[2 * i + 1]
        total = left + right
        out.append((right - left) / total if total > 0.0 else math.nan)
    return out[0], out[1]


# ----------------------------------------------------------------------------- bellow filter
def _kalman_gain(period: float, q: float, r: float, iterations: int = 500) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state gain of a constant-acceleration (white-jerk) Kalman filter sampled at
    ``period``: states (value, rate, acceleration), process noise density q, measurement
    variance r. Returns (K, P) after the measurement update."""
    T = period
    phi = np.array([[1.0, T, T * T / 2], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    Q = q * np.array([[T**5 / 20, T**4 / 8, T**3 / 6], [T**4 / 8, T**3 / 3, T**2 / 2],
                      [T**3 / 6, T**2 / 2, T]])
    P = np.diag([r, 1e12, 1e16])
    K = np.zeros(3)
    for _ in range(iterations):
        Pp = phi @ P @ phi.T + Q
        K = Pp[:, 0] / (Pp[0, 0] + r)
        P = Pp - np.outer(K, Pp[0])
    return K, P


def normalised_stroke(p_gauge: Any, p_ride: Any, polytropic: float = POLYTROPIC) -> Any:
    """The air spring's compression from its pressure, scaled by k0/A, Pa.

    p_abs·V^n = const and V = V0 − A·c give c = (V0/A)·(1 − (p0/p_abs)^(1/n)); with
    V0 = n·p0·A²/k0 that is (A/k0)·s with s = n·p0·(1 − (p0/p_abs)^(1/n)), where p0 is
    the absolute ride-height pressure (``p_ride`` gauge). ds/dp = (p0/p_abs)^(1+1/n): s
    is the pressure change a linear spring of rate k0 would show, so the damper force is
    τ·A·ṡ (``damper_force_from_pressure_rate``) and pressure noise σ becomes
    (p0/p_abs)^(1+1/n)·σ of stroke noise: large on an unloaded side.
    """
    p0 = p_ride + P_ATM
    return polytropic * p0 * (1.0 - (p0 / np.maximum(p_gauge + P_ATM, 0.1 * P_ATM)) ** (1.0 / polytropic))


def pressure_from_stroke(s: Any, p_ride: Any, polytropic: float = POLYTROPIC) -> Any:
    """Inverse of ``normalised_stroke``: gauge pressure, Pa."""
    p0 = p_ride + P_ATM
    return p0 * np.maximum(1.0 - s / (polytropic * p0), 1e-3) ** (-polytropic) - P_ATM


# Bandwidth ω (rad/s) of the stroke filter of each axle's wheel ends (front, rear,
# trailer ×3) at ride-height pressure and 1.5 kPa of noise; the process noise is q = r·ω⁶
# (r: the stroke's measurement variance). Chosen by measurement on the bundled scenarios over three noise
# seeds (docs/vertical.md; bench/vertical_accuracy.py --tune).
BANDWIDTH = (15.0, 11.0, 9.0, 9.0, 9.0)

_OMEGA_GRID = np.exp(np.linspace(math.log(0.2), math.log(200.0), 121))


@lru_cache(maxsize=8)
def _gain_table(period: float, iterations: int = 500) -> tuple[tuple[float, float, float], ...]:
    """Steady-state gains of the constant-acceleration filter on ``_OMEGA_GRID`` (they
    depend on q/r = ω⁶ only): ``_kalman_gain``'s Riccati iteration run for the whole grid
    at once (one filter at a time took seconds at every start of the daemon)."""
    T = period
    phi = np.array([[1.0, T, T * T / 2], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    q = _OMEGA_GRID**6
    Q = q[:, None, None] * np.array([[T**5 / 20, T**4 / 8, T**3 / 6], [T**4 / 8, T**3 / 3, T**2 / 2],
                                     [T**3 / 6, T**2 / 2, T]])
    P = np.broadcast_to(np.diag([1.0, 1e12, 1e16]), Q.shape).copy()
    K = np.zeros((len(q), 3))
    for _ in range(iterations):
        Pp = phi @ P @ phi.T + Q
        K = Pp[:, :, 0] / (Pp[:, 0, 0] + 1.0)[:, None]
        P = Pp - K[:, :, None] * Pp[:, None, 0, :]
    return tuple((k[0], k[1], k[2]) for k in K.tolist())


class BellowPressureFilter:
    """The ten bellow pressures and their strokes' rates between samples.

    ASC4 and TRLR_SUSP1/2 arrive every 20 ms with 1.5 kPa of noise; the damper force
    needs each air spring's stroke rate. Every wheel end's pressure is mapped to its
    normalised stroke s (``normalised_stroke``: linear in the compression), which goes
    through a constant-acceleration (white-jerk) Kalman filter updated when a frame
    arrives and extrapolated to the estimator's cycle by ``evaluate``. The pressure's
    noise maps to stroke noise (p0/p)^(1+1/n) times larger, so the filter's bandwidth is
    lowered as ω·((p0/p)^(1+1/n))^(-1/3) (its steady-state gain for that noise level):
    an unloaded side is smoothed more, a loaded one tracks faster. A gap longer than
    ``max_gap`` restarts that axle's filters; ``p_ride`` (p0) follows each axle's mean
    pressure with the time constant ``ride_tau`` (the levelling valves keep ride height).
    """

    def __init__(self, period: float = 0.020, noise: float = 1.5e3,
                 bandwidth: Sequence[float] = BANDWIDTH, max_gap: float = 0.1,
                 ride_tau: float = 10.0, max_age: float = 0.05):
        self.table = _gain_table(float(period))
        self.log_grid = (math.log(_OMEGA_GRID[0]), math.log(_OMEGA_GRID[1]) - math.log(_OMEGA_GRID[0]))
        self.bandwidth = [float(w) for w in bandwidth]
        self.s = [[0.0, 0.0, 0.0] for _ in range(N_WHEELS)]  # normalised stroke, its rate, acc
        self.t = [-math.inf] * N_AXLES
        self.p_ride = [math.nan] * N_AXLES
        self.max_gap = max_gap
        self.max_age = max_age
        self.ride_tau = ride_tau
        # The gains depend on q/r = ω⁶ only: more sensor noise than the 1.5 kPa the
        # bandwidths were chosen for lowers them as noise^(-1/3).
        self.noise_scale = (noise / 1.5e3) ** (-1.0 / 3.0)
        # Mean square of the innovations (in pressure, Pa²) per axle, over ``rough_tau``:
        # about noise² on a smooth road, far more when the wheels hop on a rough one.
        self.rough_tau = 0.5
        self.innovation_ms = [noise * noise] * N_AXLES
        self._last_cell = len(self.table) - 2
        # Per grid cell its left end and the differences to the right end (g1 − g0 as the
        # interpolation writes it, computed once).
        self._cells = [(*g0, g1[0] - g0[0], g1[1] - g0[1], g1[2] - g0[2])
                       for g0, g1 in zip(self.table[:-1], self.table[1:], strict=True)]

    def _gain(self, omega: float) -> tuple[float, float, float]:
        """The steady-state gains at bandwidth ω: linear in log ω between the grid's points,
        held beyond its ends. (Conditionals rather than min/max: called per bellow sample.)"""
        x = (math.log(omega) - self.log_grid[0]) / self.log_grid[1]
        i = int(x)
        i = 0 if i < 0 else self._last_cell if i > self._last_cell else i
        a = x - i
        a = 0.0 if a < 0.0 else 1.0 if a > 1.0 else a
        g0, g1, g2, d0, d1, d2 = self._cells[i]
        return (g0 + a * d0, g1 + a * d1, g2 + a * d2)

    def update(self, t: float, axles: Sequence[int] | slice, p_gauge: Any) -> None:
        """New samples at time ``t`` (s) for ``axles`` (indices into front, rear, trailer1..3);
        ``p_gauge``: their pressures in wheel-end order (left, right, left, right...), Pa.
        An axle with a non-finite pressure keeps its state."""
        idx = range(N_AXLES)[axles] if isinstance(axles, slice) else axles
        p = p_gauge.tolist() if isinstance(p_gauge, np.ndarray) else list(p_gauge)
        n = POLYTROPIC
        inv_n, slope_exp = 1.0 / n, 1.0 + 1.0 / n
        floor = 0.1 * P_ATM
        gain = self._gain
        for k, i in enumerate(idx):
            pl, pr = float(p[2 * k]), float(p[2 * k + 1])
            if not (math.isfinite(pl) and math.isfinite(pr)):
                continue
            dt = t - self.t[i]
            fresh = not dt <= self.max_gap  # first sample, or after a gap: restart
            dt = max(dt, 0.0)
            mean = 0.5 * (pl + pr)
            if not math.isfinite(self.p_ride[i]):
                self.p_ride[i] = mean
            elif not fresh:
                self.p_ride[i] += min(dt / self.ride_tau, 1.0) * (mean - self.p_ride[i])
            p0 = self.p_ride[i] + P_ATM
            half_dt = 0.5 * dt
            a = min(dt / self.rough_tau, 1.0) * 0.5  # two sides per axle
            bandwidth = self.bandwidth[i] * self.noise_scale
            for side, pg in ((0, pl), (1, pr)):
                pa = pg + P_ATM
                ratio = p0 / (floor if pa < floor else pa)
                z = n * p0 * (1.0 - ratio ** inv_n)  # normalised_stroke
                st = self.s[2 * i + side]
                if fresh:
                    st[0], st[1], st[2] = z, 0.0, 0.0
                    continue
                s0, s1, s2 = st
                v = s0 + dt * (s1 + half_dt * s2)
                r = s1 + dt * s2
                e = z - v
                slope = ratio ** slope_exp  # ds/dp
                k0, k1, k2 = gain(bandwidth * slope ** (-1.0 / 3.0))
                st[0], st[1], st[2] = v + k0 * e, r + k1 * e, s2 + k2 * e
                ep = e / slope
                self.innovation_ms[i] += a * (ep * ep - self.innovation_ms[i])
            self.t[i] = t

    def roughness(self) -> list[float]:
        """RMS innovation of each axle's two pressures, Pa (≈ the sensor noise when smooth)."""
        return [math.sqrt(x) for x in self.innovation_ms]

    def pressures(self, t: float) -> list[float]:
        """``evaluate``'s pressures alone, as plain floats (without dampers nothing needs
        the rates)."""
        n = POLYTROPIC
        nan = math.nan
        max_gap, max_age = self.max_gap, self.max_age
        out: list[float] = []
        for i in range(N_AXLES):
            age = t - self.t[i]
            if not age <= max_gap:
                out += [nan, nan]
                continue
            h = 0.0 if age < 0.0 else age  # min(max(age, 0), max_age) without the calls
            h = max_age if h > max_age else h
            half_h = 0.5 * h
            p0 = self.p_ride[i] + P_ATM
            np0 = n * p0
            (l0, l1, l2), (r0, r1, r2) = self.s[2 * i], self.s[2 * i + 1]
            xl = 1.0 - (l0 + h * (l1 + half_h * l2)) / np0  # the strokes extrapolated by h
            xr = 1.0 - (r0 + h * (r1 + half_h * r2)) / np0
            # pressure_from_stroke, left and right
            out += (p0 * (1e-3 if xl < 1e-3 else xl) ** (-n) - P_ATM,
                    p0 * (1e-3 if xr < 1e-3 else xr) ** (-n) - P_ATM)
        return out

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pressures, pressure rates, ride pressures), each per wheel end (10), at ``t``.

        Extrapolated over the sample's age (at most ``max_age``); NaN for an axle with no
        sample yet or whose last sample is older than ``max_gap``. The pressure rate is the
        stroke rate mapped back, ṗ = ṡ·(p_abs/p0)^(1+1/n).
        """
        p, dp, ride = self.evaluate_lists(t)
        return np.array(p), np.array(dp), np.array(ride)

    def evaluate_lists(self, t: float) -> tuple[list[float], list[float], list[float]]:
        """``evaluate`` in plain floats."""
        n = POLYTROPIC
        p: list[float] = []
        dp: list[float] = []
        ride: list[float] = []
        for i in range(N_AXLES):
            age = t - self.t[i]
            pr = self.p_ride[i]
            ride += [pr, pr]
            if not age <= self.max_gap:
                p += [math.nan, math.nan]
                dp += [math.nan, math.nan]
                continue
            h = min(max(age, 0.0), self.max_age)
            p0 = pr + P_ATM
            for side in (0, 1):
                s0, s1, s2 = self.s[2 * i + side]
                sv = s0 + h * (s1 + 0.5 * h * s2)
                pa = p0 * max(1.0 - sv / (n * p0), 1e-3) ** (-n)  # pressure_from_stroke
                p.append(pa - P_ATM)
                dp.append((s1 + h * s2) * (pa / p0) ** (1.0 + 1.0 / n))
        return p, dp, ride


# ----------------------------------------------------------------------------- rollover
class RolloverMonitor:
    """Rollover caution / warning from the units' |LTR|, with hysteresis and a hold time.

    The level rises at once when max |LTR| reaches ``caution`` (0.6) or ``warning`` (0.8).
    Each level is released only once max |LTR| has stayed below its threshold minus
    ``release`` (0.05) for ``hold`` seconds (1.0 s) without a break, so a signal hovering
    at a threshold switches once and stays, and a warning stays on at least ``hold``. Missing LTRs (None
    or NaN) leave the level where it is. Returns 0 none, 1 caution, 2 warning.

    Choosing the values (docs/vertical.md): LTR = ±1 is a whole side of a unit lifting
    off; the warning leaves margin for the estimate's error (≤ 0.05 on the bundled runs)
    and for a dynamic overshoot of the trailer beyond its LTR of the moment; the release
    margin must exceed the LTR's noise (≈ 0.01) and the hold time should be long
    enough for a driver to notice and shorter than the gap between two swings of a lane
    change (≈ 2 s at 60 km/h).
    """

    level: int
    _active: list[bool]
    _last_in_band: list[float]

    def __init__(self, caution: float = 0.6, warning: float = 0.8, release: float = 0.05,
                 hold: float = 1.0):
        if not 0.0 < caution < warning:
            raise ValueError("need 0 < caution < warning")
        if not 0.0 <= release < caution:
            raise ValueError("need 0 <= release < caution")
        self.thresholds = (caution, warning)
        self.release = release
        self.hold = hold
        self.reset()

    def update(self, t: float, *ltr: float | None) -> int:
        """The level at time ``t`` (s) given the LTR of each unit (any number, None = missing)."""
        values = [abs(x) for x in ltr if x is not None and math.isfinite(x)]
        if not values:
            return self.level
        worst = max(values)
        for k, threshold in enumerate(self.thresholds):
            if worst >= threshold:
                self._active[k] = True
            if not self._active[k]:
                continue
            if worst >= threshold - self.release:
                self._last_in_band[k] = t
            elif t - self._last_in_band[k] >= self.hold:
                self._active[k] = False
        self.level = WARNING if self._active[1] else CAUTION if self._active[0] else NONE
        return self.level

    def reset(self) -> None:
        self.level = NONE
        self._active = [False, False]  # caution, warning
        self._last_in_band = [-math.inf, -math.inf]


# ----------------------------------------------------------------------------- one cycle
@dataclass(frozen=True)
class VerticalEstimate:
    """One cycle's vertical output."""

    fz: np.ndarray  # (10,) N, INTERFACE.md order
    ltr: tuple[float, float]  # (tractor, trailer)
    rollover: int  # 0 none, 1 caution, 2 warning
    fy_axle: np.ndarray  # (5,) N, the lateral forces used, unit axes
    damper: np.ndarray  # (10,) N, the damper forces added to the air springs
    rough: tuple[bool, ...] = (False,) * N_AXLES  # per axle: wheel hop seen, its fz miss the hop


class VerticalForces:
    """Bellow frames in, the ten wheel loads, both LTRs and the rollover level out.

    ``on_bellows(t, axles, p_gauge)`` for each ASC4 (axles 0, 1), TRLR_SUSP1 (2, 3) and
    TRLR_SUSP2 (4) frame as it arrives; ``step(...)`` once per estimator cycle with the
    observer's forces. ``split``: "slip" (default), "load" or "equal" (the paper's).
    On a rough road (wheel hop in the pressures, ``VerticalEstimate.rough``) the damper
    term is faded out: there its phase error at 10-12 Hz does more harm than good, and
    the wheel loads miss the hop inertia anyway (the estimator reports the roughness per axle
    in its diagnostics: docs/vertical.md).
    """

    def __init__(self, axles: AxleArrays, split: str = "slip", damper: bool = True,
                 filter_: BellowPressureFilter | None = None, monitor: RolloverMonitor | None = None,
                 cornering_coefficient: float = CORNERING_COEFFICIENT):
        if split not in ("slip", "load", "equal"):
            raise ValueError(f"unknown trailer split {split!r}")
        self.axles = axles
        self.split = split
        self.damper = damper and axles.has_damper
        self.filter = filter_ if filter_ is not None else BellowPressureFilter()
        self.monitor = monitor if monitor is not None else RolloverMonitor()
        self.cornering_coefficient = cornering_coefficient
        self.rough_threshold = (ROUGH_ROAD_PA, 10.0e3)

    def on_bellows(self, t: float, axles: Sequence[int] | slice, p_gauge: Any) -> None:
        self.filter.update(t, axles, p_gauge)

    def step(self, t: float, fx_front: float, fy_front: float, delta: float, fy_rear: float,
             fy_trailer: float, yaw_rate_trailer: float = 0.0, speed: float = math.nan,
             ) -> VerticalEstimate:
        """Forces as the observer gives them: front in the steered wheel's axes with the
        road-wheel angle δ (rad, left +), rear in tractor axes, the trailer group's sum in
        trailer axes; the trailer's yaw rate (rad/s) and forward speed (m/s) for the split."""
        ax = self.axles
        p, dp, p_ride = self.filter.evaluate(t)
        fs = suspension_force(p, ax.area)
        roughness = self.filter.roughness()
        rough = [x > self.rough_threshold[0] for x in roughness]
        if self.damper:
            damp = damper_force_from_pressure_rate(dp, p, p_ride, ax.area, ax.tau_bump, ax.tau_rebound)
            fade = self._damper_fade(roughness)
            if fade is not None:
                damp = damp * np.repeat(fade, 2)
            fs = fs + damp
        else:
            damp = np.zeros(N_WHEELS)
        tr = ax.trailer_list
        if self.split == "equal":
            trailer = split_trailer_equal(fy_trailer, len(tr)).tolist()
        else:
            f = fs.tolist()
            loads = [f[2 * i] + f[2 * i + 1] + ax.mass_list[i] * G for i in tr]  # eq. 16
            if self.split == "load":
                trailer = split_trailer_by_load(fy_trailer, loads).tolist()
            else:
                trailer = split_trailer_by_slip(fy_trailer, loads, ax.trailer_positions, yaw_rate_trailer,
                                                speed, self.cornering_coefficient).tolist()
        fy = np.array([front_axle_lateral_force(fx_front, fy_front, delta), fy_rear, *trailer])
        # A tyre cannot pull the road: on a rough road the damper term's phase error can
        # take an unloaded wheel below zero (docs/vertical.md), and TFE_FZ has no sign.
        fz = np.maximum(wheel_vertical_forces(ax, fs, fy), 0.0)
        ltr = unit_load_transfer_ratios(ax, fz)
        level = self.monitor.update(t, *ltr)
        return VerticalEstimate(fz, ltr, level, fy, damp, tuple(rough))

    def wheel_loads(self, t: float, fx_front: float, fy_front: float, delta: float, fy_rear: float,
                    fy_trailer: float, yaw_rate_trailer: float = 0.0, speed: float = math.nan,
                    roughness: Sequence[float] | None = None,
                    ) -> tuple[list[float], tuple[float, float], int]:
        """What the estimator needs of :meth:`step`, in plain floats: (the ten fz, both
        LTRs, the rollover level). The same equations; with another split than "slip" it
        is ``step`` itself. ``roughness``: ``filter.roughness()`` if the caller has it for
        this cycle already (no bellow sample since)."""
        if self.split != "slip":
            v = self.step(t, fx_front, fy_front, delta, fy_rear, fy_trailer, yaw_rate_trailer, speed)
            return v.fz.tolist(), v.ltr, v.rollover
        ax = self.axles
        if self.damper:
            fs = self._spring_and_damper_forces(
                t, self.filter.roughness() if roughness is None else roughness)
        else:
            fs = [p * a for p, a in zip(self.filter.pressures(t), ax.area_list, strict=True)]
        loads = [fs[2 * i] + fs[2 * i + 1] + ax.mass_list[i] * G for i in ax.trailer_list]  # eq. 16
        trailer = split_by_slip(fy_trailer, loads, ax.trailer_positions, yaw_rate_trailer, speed,
                                self.cornering_coefficient)
        fy = [front_axle_lateral_force(fx_front, fy_front, delta), fy_rear, *trailer]
        fz, ltr = wheel_loads_and_ltr(ax, fs, fy)
        return fz, ltr, self.monitor.update(t, *ltr)

    def _damper_fade(self, roughness: Sequence[float]) -> list[float] | None:
        """Per axle, the share of the damper term kept on a rough road (docs/vertical.md):
        1 below ``rough_threshold``'s lower end, 0 above its upper end; None when no axle
        is above the lower end (the whole term is kept)."""
        lo, hi = self.rough_threshold
        if not any(x > lo for x in roughness):
            return None
        return [min(max((hi - x) / (hi - lo), 0.0), 1.0) for x in roughness]

    def _spring_and_damper_forces(self, t: float, roughness: Sequence[float]) -> list[float]:
        """``step``'s suspension forces with the damper term (``suspension_force`` +
        ``damper_force_from_pressure_rate``, faded out on a rough road), in plain floats:
        the same operations in the same order."""
        ax = self.axles
        p, dp, p_ride = self.filter.evaluate_lists(t)
        fade = self._damper_fade(roughness)
        exponent = 1.0 + 1.0 / POLYTROPIC
        floor = 0.1 * P_ATM
        fs = []
        for k, (pk, rate, ride, area, bump, rebound) in enumerate(zip(
                p, dp, p_ride, ax.area_list, ax.tau_bump_list,
                ax.tau_rebound_list, strict=True)):
            p_abs = pk + P_ATM
            p_abs = floor if p_abs < floor else p_abs  # NaN stays NaN, as np.maximum
            damp = (bump if rate > 0.0 else rebound) * area * rate * ((ride + P_ATM) / p_abs) ** exponent
            if fade is not None:
                damp = damp * fade[k // 2]
            fs.append(pk * area + damp)
        return fs


def wheel_loads_and_ltr(axles: AxleArrays, fs: Sequence[float], fy_axle: Sequence[float]
                        ) -> tuple[list[float], tuple[float, float]]:
    """``wheel_vertical_forces_list`` clipped at zero as ``VerticalForces.step`` does (NaN
    stays NaN), and ``unit_ltr_of_list`` of the result, in one pass over the axles (the
    same sums in the same order)."""
    isfinite = math.isfinite
    fz: list[float] = []
    sums = [0.0, 0.0, 0.0, 0.0]  # left, right of the tractor; left, right of the trailer
    for (kd, ko, kyl, kyr, unsprung), u, fl, fr, fy in zip(
            axles.wheel_coefficients, axles.unit_list, fs[0::2], fs[1::2], fy_axle, strict=True):
        if isfinite(fl) and isfinite(fr) and isfinite(fy):
            zl = (kd * fl + ko * fr) + kyl * fy + unsprung
            zr = (ko * fl + kd * fr) + kyr * fy + unsprung
            zl = 0.0 if zl < 0.0 else zl  # a tyre cannot pull the road
            zr = 0.0 if zr < 0.0 else zr
        else:
            zl = zr = math.nan
        fz += (zl, zr)
        sums[2 * u] += zl
        sums[2 * u + 1] += zr
    ltr = []
    for left, right in ((sums[0], sums[1]), (sums[2], sums[3])):
        total = left + right
        ltr.append((right - left) / total if total > 0.0 else math.nan)
    return fz, (ltr[0], ltr[1])
