"""The simulated truck: a 4x2 tractor and a tridem semi-trailer, described in full.

This is the simulator's own description, richer than what the estimator is told
(``to_config`` writes the estimator's view, INTERFACE.md section 3). Geometry is given
per unit relative to a reference point on the centre line at ground level: the tractor's
front axle and the trailer's king pin; ``x`` is positive forward (ISO 8855).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tyrewatch.sim.tyre import TyreParams

G = 9.81
P_ATM = 101_325.0  # Pa
AIR_DENSITY = 1.2  # kg/m³


@dataclass(frozen=True)
class AxleSpec:
    """One axle: unsprung mass, suspension per side, tyres and brakes."""

    name: str  # front, rear, trailer1, trailer2, trailer3 (the config's names)
    unit: int  # 0 tractor, 1 trailer
    x: float  # m, from the unit's reference point (front axle / king pin), forward +
    unsprung_mass: float  # kg
    roll_inertia: float  # kg m², about the axle's own roll axis
    track: float  # m, between the left and right wheel-end contact centres
    spring_track: float  # m, between the left and right air springs
    bellow_area: float  # m², effective area of the air spring(s) of one side
    spring_rate: float  # N/m, one side's air-spring rate at ride height (sets its volume)
    damper_bump: float  # N s/m per side, compression
    damper_rebound: float  # N s/m per side, extension
    tyre_vertical_stiffness: float  # N/m per wheel end (both tyres of a twin)
    tyre_vertical_damping: float  # N s/m per wheel end
    twin: bool  # twin tyres on each wheel end
    wheel_inertia: float  # kg m² per wheel end (tyres, rims, drum)
    brake_gain: float  # N m per kPa of brake application pressure, per wheel end
    steered: bool = False
    driven: bool = False


@dataclass(frozen=True)
class UnitSpec:
    """One sprung body (tractor or trailer chassis with its load)."""

    sprung_mass: float  # kg
    sprung_x: float  # m, sprung CoG from the reference point
    sprung_height: float  # m, sprung CoG above the ground at ride height
    ixx: float  # kg m², sprung mass about its own CoG
    iyy: float
    izz: float
    sensor_x: float  # m, yaw-rate/acceleration sensor from the reference point
    sensor_y: float
    sensor_height: float  # m above ground
    hitch_x: float  # m, fifth wheel (tractor) / king pin (trailer, = 0)
    spring_mount_height: float  # m, where the air springs push on the chassis
    drag_area: float  # m², Cd·A of this unit's share of the aerodynamic drag
    drag_height: float  # m, height of the drag's line of action


@dataclass(frozen=True)
class Truck:
    """Everything the simulator needs about the vehicle."""

    name: str
    tractor: UnitSpec
    trailer: UnitSpec
    axles: tuple[AxleSpec, ...]
    tyre_single: TyreParams = field(default_factory=TyreParams)
    wheel_radius: float = 0.5  # m, also the roll-centre height (see docs/simulator.md)
    rolling_resistance: float = 0.0055
    fifth_wheel_height: float = 1.2  # m
    hitch_stiffness: float = 3.0e7  # N/m, fifth-wheel compliance, horizontal
    hitch_damping: float = 2.0e5  # N s/m
    hitch_vertical_stiffness: float = 2.0e7  # N/m
    hitch_vertical_damping: float = 2.0e5
    fifth_wheel_roll_stiffness: float = 2.5e6  # N m/rad, roll moment carried by the plate
    fifth_wheel_roll_damping: float = 3.0e4
    steering_ratio: float = 20.0
    engine_reference_torque: float = 2500.0  # N m (SPN 544)
    engine_max_torque: float = 2400.0  # N m
    engine_time_constant: float = 0.15  # s
    driveline_inertia: float = 3.5  # kg m², engine side of the gearbox
    final_drive_ratio: float = 3.0
    driveline_efficiency: float = 0.95
    gear_ratios: tuple[float, ...] = (
        14.94, 11.73, 9.04, 7.09, 5.54, 4.35, 3.44, 2.70, 2.08, 1.63, 1.27, 1.00,
    )
    brake_time_constant: float = 0.12  # s, tractor brake chambers
    trailer_brake_time_constant: float = 0.20  # s, longer pneumatic lines
    air_spring_polytropic: float = 1.3

    # Derived quantities -----------------------------------------------------------
    def unit(self, i: int) -> UnitSpec:
        return self.tractor if i == 0 else self.trailer

    def unit_axles(self, i: int) -> list[AxleSpec]:
        return [a for a in self.axles if a.unit == i]

    def unit_mass(self, i: int) -> float:
        """Whole unit: sprung mass plus its axles."""
        return self.unit(i).sprung_mass + sum(a.unsprung_mass for a in self.unit_axles(i))

    def unit_cog(self, i: int) -> tuple[float, float]:
        """(x from the reference point, height) of the whole unit's centre of gravity."""
        u = self.unit(i)
        m = self.unit_mass(i)
        x = u.sprung_mass * u.sprung_x + sum(a.unsprung_mass * a.x for a in self.unit_axles(i))
        z = u.sprung_mass * u.sprung_height + sum(
            a.unsprung_mass * self.wheel_radius for a in self.unit_axles(i)
        )
        return x / m, z / m

    def unit_yaw_inertia(self, i: int) -> float:
        """Whole unit about its own CoG; an axle's own yaw inertia is taken as its roll inertia."""
        u = self.unit(i)
        xc, _ = self.unit_cog(i)
        inertia = u.izz + u.sprung_mass * (u.sprung_x - xc) ** 2
        for a in self.unit_axles(i):
            inertia += a.roll_inertia + a.unsprung_mass * (a.x - xc) ** 2
        return inertia

    def tyre(self, axle: AxleSpec) -> TyreParams:
        return self.tyre_single.twin() if axle.twin else self.tyre_single

    def static_loads(self) -> dict[str, float]:
        """Static spring load per side of every axle and the king-pin load, N.

        The trailer's tridem shares its load equally (the air springs of a trailer
        suspension are connected pneumatically); each unit's sprung body is then in
        vertical and pitch equilibrium at ride height.
        """
        tr = self.trailer
        t_axles = self.unit_axles(1)
        x_mean = float(np.mean([a.x for a in t_axles]))
        w2 = tr.sprung_mass * G
        # Moments about the king pin (x = 0): n·F_axle·x_mean = W·x_cog.
        f_axle_trailer = w2 * tr.sprung_x / (len(t_axles) * x_mean)
        f_kingpin = w2 - len(t_axles) * f_axle_trailer
        tc = self.tractor
        front, rear = self.unit_axles(0)
        w1 = tc.sprung_mass * G
        # Moments about the front axle, with the king-pin load at the fifth wheel.
        f_rear = (w1 * tc.sprung_x + f_kingpin * tc.hitch_x) / rear.x
        f_front = w1 + f_kingpin - f_rear
        loads = {"kingpin": f_kingpin, front.name: f_front / 2, rear.name: f_rear / 2}
        for a in t_axles:
            loads[a.name] = f_axle_trailer / 2
        return loads

    def static_wheel_loads(self) -> np.ndarray:
        """Static tyre load of each of the ten wheel ends (left, right per axle), N."""
        springs = self.static_loads()
        out = []
        for a in self.axles:
            per_side = springs[a.name] + a.unsprung_mass * G / 2
            out += [per_side, per_side]
        return np.array(out)

    def total_mass(self) -> float:
        return self.unit_mass(0) + self.unit_mass(1)

    def with_payload(self, payload: float, payload_height: float = 2.1) -> Truck:
        """The same truck with ``payload`` kg loaded on the trailer (replaces any load)."""
        return replace(self, trailer=_trailer_body(payload, payload_height))


def _trailer_body(payload: float, payload_height: float) -> UnitSpec:
    """Trailer chassis (5.6 t at 1.3 m) plus a payload centred 5.4 m behind the king pin.

    Inertias: chassis as a slender 13.6 m frame, payload as a uniform 13.2 × 2.45 × h box
    whose height follows its density (2.6 m when full at 24 t).
    """
    m_c, x_c, z_c = 5600.0, -5.9, 1.3
    x_p = -5.4
    m = m_c + payload
    x = (m_c * x_c + payload * x_p) / m
    z = (m_c * z_c + payload * payload_height) / m
    h_load = 2.6 * min(1.0, payload / 24000.0) + 0.2
    ixx = m_c * (0.8**2 + 0.5**2) / 12 + payload * (2.45**2 + h_load**2) / 12
    iyy = m_c * 13.6**2 / 12 + payload * (13.2**2 + h_load**2) / 12
    izz = m_c * 13.6**2 / 12 + payload * (13.2**2 + 2.45**2) / 12
    ixx += m_c * (z_c - z) ** 2 + payload * (payload_height - z) ** 2
    iyy += m_c * ((x_c - x) ** 2 + (z_c - z) ** 2) + payload * ((x_p - x) ** 2 + (payload_height - z) ** 2)
    izz += m_c * (x_c - x) ** 2 + payload * (x_p - x) ** 2
    return UnitSpec(
        sprung_mass=m, sprung_x=x, sprung_height=z, ixx=ixx, iyy=iyy, izz=izz,
        sensor_x=-4.0, sensor_y=0.0, sensor_height=1.25, hitch_x=0.0,
        spring_mount_height=0.85, drag_area=1.5, drag_height=2.6,
    )


def default_truck(payload: float = 22450.0) -> Truck:
    """The bundled truck: 8 t 4x2 tractor, tridem semi-trailer (38 t gross when loaded).

    Figures are typical of a European 4x2 tractor with a 315/80 R22.5 steer axle and a
    twin-tyred drive axle, and a 13.6 m curtain-sider on three air-suspended axles.
    """
    tractor = UnitSpec(
        sprung_mass=6200.0, sprung_x=-0.8742, sprung_height=1.15,
        ixx=3500.0, iyy=18000.0, izz=22000.0,
        sensor_x=-0.8, sensor_y=0.0, sensor_height=0.85,
        hitch_x=-3.5, spring_mount_height=0.75, drag_area=4.0, drag_height=1.9,
    )
    common: dict[str, Any] = dict(tyre_vertical_damping=1500.0)
    axles = (
        AxleSpec("front", 0, 0.0, 700.0, 300.0, 2.05, 1.0, 0.050, 4.0e5, 1.2e4, 2.4e4,
                 9.5e5, twin=False, wheel_inertia=10.0, brake_gain=20.0, steered=True,
                 **common),
        AxleSpec("rear", 0, -3.8, 1100.0, 600.0, 1.84, 1.2, 0.090, 8.0e5, 1.8e4, 3.6e4,
                 1.8e6, twin=True, wheel_inertia=26.0, brake_gain=20.0, driven=True,
                 **common),
        AxleSpec("trailer1", 1, -6.39, 650.0, 250.0, 2.04, 1.3, 0.090, 9.0e5, 2.5e4, 5.0e4,
                 1.0e6, twin=False, wheel_inertia=20.0, brake_gain=20.0, **common),
        AxleSpec("trailer2", 1, -7.70, 650.0, 250.0, 2.04, 1.3, 0.090, 9.0e5, 2.5e4, 5.0e4,
                 1.0e6, twin=False, wheel_inertia=20.0, brake_gain=20.0, **common),
        AxleSpec("trailer3", 1, -9.01, 650.0, 250.0, 2.04, 1.3, 0.090, 9.0e5, 2.5e4, 5.0e4,
                 1.0e6, twin=False, wheel_inertia=20.0, brake_gain=20.0, **common),
    )
    return Truck(name="tractor-tridem", tractor=tractor, trailer=_trailer_body(payload, 2.1),
                 axles=axles)
