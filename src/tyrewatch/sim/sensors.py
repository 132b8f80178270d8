"""Sensors and the J1939 bus: what the truck's ECUs would put on the wire.

Every parameter group is sampled at its own cycle with a random phase, carries the
sensor's noise (and, for the inertial sensors, a fixed bias), is quantised by the DBC's
own scaling and packed by cantools; its timestamp is the sample time plus a transmit
latency and ±0.5 ms of jitter, rounded to the microsecond (what candump records).
The accelerometers and gyros sit on the sprung bodies: they feel lever arms, roll
and pitch (g·sin φ), exactly as INTERFACE.md section 1 says the real ones do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cantools
import numpy as np

from tyrewatch.resources import dbc_path
from tyrewatch.sim.run import DT, SimResult
from tyrewatch.sim.vehicle import G

EPOCH_NS = 1_767_225_600_000_000_000  # 2026-01-01T00:00:00Z: logs start here, deterministic
LATENCY = 0.3e-3  # s, sampling to bus
JITTER = 0.5e-3  # s, ± uniform

# Standard deviation of each sensor's noise (and of the fixed bias where given).
NOISE = {
    "steer": 0.002,  # rad at the steering wheel
    "gyro": 0.002, "gyro_bias": 0.001,  # rad/s
    "acc": 0.05, "acc_bias": 0.03,  # m/s²
    "wheel": 0.03,  # km/h
    "torque": 0.3,  # % of reference torque
    "rpm": 1.0,
    "brake": 2.0,  # kPa
    "bellow": 1.5,  # kPa
    "articulation": 0.002,  # rad
}


@dataclass(frozen=True)
class Frame:
    timestamp_ns: int
    arbitration_id: int
    data: bytes


@lru_cache(maxsize=1)
def database() -> cantools.database.Database:
    db = cantools.database.load_file(str(dbc_path()))
    if not isinstance(db, cantools.database.Database):  # a .cdd gives a diagnostics database
        raise ValueError(f"{dbc_path()}: not a CAN database")
    return db


def _specific_force(res: SimResult, unit: int, p: tuple[float, float, float]) -> tuple[np.ndarray, ...]:
    """(f_x, f_y, ω_z) in the body axes of an accelerometer/gyro at body point ``p``
    (from the sprung CoG), at every recorded step."""
    px, py, pz = p
    ax, ay, az = res["acc_x"][:, unit], res["acc_y"][:, unit], res["zdd"][:, unit]
    wx, wy, wz = res["phid"][:, unit], res["thd"][:, unit], res["r"][:, unit]
    dx, dy, dz = res["phidd"][:, unit], res["thdd"][:, unit], res["rdot"][:, unit]
    phi, th = res["phi"][:, unit], res["th"][:, unit]
    # a_P = a_cog + α×p + ω×(ω×p), in the unit's yaw frame.
    wp = wx * px + wy * py + wz * pz
    w2 = wx * wx + wy * wy + wz * wz
    fx = ax + (dy * pz - dz * py) + wx * wp - px * w2
    fy = ay + (dz * px - dx * pz) + wy * wp - py * w2
    fz = az + (dx * py - dy * px) + wz * wp - pz * w2 + G
    # Into body axes (pitch θ nose down, roll φ left side up): R = Ry(θ)·Rx(φ).
    cph, sph, cth, sth = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th)
    fbx = fx * cth - fz * sth
    fby = fx * sth * sph + fy * cph + fz * cth * sph
    gyro_z = wx * cph * sth - wy * sph + wz * cth * cph
    return fbx, fby, gyro_z


def _sensor_point(res: SimResult, unit: int) -> tuple[float, float, float]:
    u = res.truck.unit(unit)
    return (u.sensor_x - u.sprung_x, u.sensor_y, u.sensor_height - u.sprung_height)


def physical_signals(res: SimResult, rng: np.random.Generator, articulation_sensor: bool = True,
                     noise_sd: dict[str, float] | None = None,
                     ) -> dict[str, tuple[float, dict[str, np.ndarray | None]]]:
    """Every input parameter group: (cycle s, {signal: physical value at every step, or
    None for a field this truck leaves not available}). ``noise_sd`` replaces ``NOISE``."""
    sd = NOISE if noise_sd is None else noise_sd
    tk = res.truck
    n: int = res.data.shape[0]

    def noise(key: str) -> np.ndarray:
        return rng.normal(0.0, sd[key], n)

    def bias(key: str) -> float:
        return float(rng.normal(0.0, sd[key]))

    kmh = res["omega"] * tk.wheel_radius * 3.6
    wheel = kmh + rng.normal(0.0, sd["wheel"], kmh.shape)
    fbx1, fby1, gz1 = _specific_force(res, 0, _sensor_point(res, 0))
    fbx2, fby2, gz2 = _specific_force(res, 1, _sensor_point(res, 1))
    gear = res["gear"].astype(int)
    ratios = np.asarray(tk.gear_ratios)[gear]
    drive = [2, 3]
    rpm = res["omega"][:, drive].mean(axis=1) * ratios * tk.final_drive_ratio * 60 / (2 * math.pi)
    brake = res["brake_p"] + rng.normal(0.0, sd["brake"], res["brake_p"].shape)
    bellow = res["p_bellow"] / 1000.0 + rng.normal(0.0, sd["bellow"], res["p_bellow"].shape)
    psi = res["psi"]
    theta = np.arctan2(np.sin(psi[:, 1] - psi[:, 0]), np.cos(psi[:, 1] - psi[:, 0]))
    ref = tk.engine_reference_torque
    return {
        "VDC2": (0.010, {
            "SteerWheelAngle": res["steer_wheel"] + noise("steer"),
            "SteerWheelTurnCounter": None, "SteerWheelAngleSensorType": None,
            "YawRate": gz1 + bias("gyro_bias") + noise("gyro"),
            "LateralAcceleration": fby1 + bias("acc_bias") + noise("acc"),
            "LongitudinalAcceleration": fbx1 + bias("acc_bias") + noise("acc"),
        }),
        "HRW": (0.020, {
            "FrontAxleLeftWheelSpeed": wheel[:, 0], "FrontAxleRightWheelSpeed": wheel[:, 1],
            "RearAxleLeftWheelSpeed": wheel[:, 2], "RearAxleRightWheelSpeed": wheel[:, 3],
        }),
        "EEC1": (0.010, {
            "EngineTorqueMode": None, "ActlEngPrcntTorqueHighResolution": None,
            "DriversDemandEngPercentTorque": 100.0 * res["engine_demand"] / ref,
            "ActualEnginePercentTorque": 100.0 * res["engine_torque"] / ref + noise("torque"),
            "EngineSpeed": rpm + noise("rpm"),
            "SrcAddrssOfCntrllngDvcForEngCtrl": None, "EngineStarterMode": None,
            "EngineDemandPercentTorque": None,
        }),
        "ETC2": (0.100, {
            "TransmissionSelectedGear": gear + 1.0, "TransmissionActualGearRatio": ratios,
            "TransmissionCurrentGear": gear + 1.0,
            "TransmissionRequestedRange": None, "TransmissionCurrentRange": None,
        }),
        "EBC3": (0.020, {
            "BrkApplPressFrontAxleLeftWheel": brake[:, 0],
            "BrkApplPressFrontAxleRightWheel": brake[:, 1],
            "BrkApplPressRearAxle1LeftWheel": brake[:, 2],
            "BrkApplPressRearAxle1RightWheel": brake[:, 3],
            "BrkApplPressRearAxle2LeftWheel": None, "BrkApplPressRearAxle2RightWheel": None,
            "BrkApplPressRearAxle3LeftWheel": None, "BrkApplPressRearAxle3RightWheel": None,
        }),
        "ASC4": (0.020, {
            "BellowPressFrontAxleLeft": bellow[:, 0], "BellowPressFrontAxleRight": bellow[:, 1],
            "BellowPressRearAxleLeft": bellow[:, 2], "BellowPressRearAxleRight": bellow[:, 3],
        }),
        "CCVS1": (0.100, {"WheelBasedVehicleSpeed": wheel[:, :2].mean(axis=1)}),
        "TRLR_DYN": (0.010, {
            "TrailerYawRate": gz2 + bias("gyro_bias") + noise("gyro"),
            "TrailerLateralAcceleration": fby2 + bias("acc_bias") + noise("acc"),
            "TrailerLongitudinalAcceleration": fbx2 + bias("acc_bias") + noise("acc"),
            "ArticulationAngle": theta + noise("articulation") if articulation_sensor else None,
        }),
        "TRLR_WS": (0.020, {
            "Axle1LeftWheelSpeed": wheel[:, 4], "Axle1RightWheelSpeed": wheel[:, 5],
            "Axle2LeftWheelSpeed": wheel[:, 6], "Axle2RightWheelSpeed": wheel[:, 7],
        }),
        "TRLR_SUSP1": (0.020, {
            "Axle1LeftBellowPressure": bellow[:, 4], "Axle1RightBellowPressure": bellow[:, 5],
            "Axle2LeftBellowPressure": bellow[:, 6], "Axle2RightBellowPressure": bellow[:, 7],
        }),
        "TRLR_SUSP2": (0.020, {
            "Axle3LeftBellowPressure": bellow[:, 8], "Axle3RightBellowPressure": bellow[:, 9],
            # One pressure sensor on the trailer's brake control line.
            "TrailerBrakePressure": res["brake_p"][:, 4:].mean(axis=1) + noise("brake"),
            "Reserved": None,
        }),
    }


def _not_available(length: int) -> int:
    return (1 << length) - 1


def _max_valid_raw(length: int) -> int:
    """Largest raw value that is a number in J1939 (above it: error and n/a ranges)."""
    if length >= 16:
        return 0xFAFF if length == 16 else (0xFAFF << (length - 16)) | 0xFF
    if length == 8:
        return 0xFA
    return (1 << length) - 3 if length >= 2 else 1  # 2-bit/4-bit: 10/11 = error/n/a


def encode_frames(res: SimResult, rng: np.random.Generator, articulation_sensor: bool = True,
                  noise_sd: dict[str, float] | None = None) -> list[Frame]:
    """All input frames of the recording, sorted by timestamp."""
    db = database()
    n = res.data.shape[0]
    duration = n * DT
    groups = physical_signals(res, rng, articulation_sensor, noise_sd)
    frames: list[Frame] = []
    for name, (period, signals) in groups.items():
        msg = db.get_message_by_name(name)
        phase = float(rng.uniform(0.0, period))
        t_k = phase + period * np.arange(int((duration - phase) / period) + 1)
        t_k = t_k[t_k < duration - DT]
        idx = np.minimum(np.rint(t_k / DT).astype(int), n - 1)
        stamps = t_k + LATENCY + rng.uniform(-JITTER, JITTER, t_k.size)
        stamps_ns = EPOCH_NS + np.rint(stamps * 1e6).astype(np.int64) * 1000
        raws: dict[str, np.ndarray] = {}
        for sig in msg.signals:
            values = signals.get(sig.name)
            if values is None:
                raws[sig.name] = np.full(t_k.size, _not_available(sig.length), dtype=np.int64)
                continue
            raw = np.rint((values[idx] - sig.offset) / sig.scale)
            raws[sig.name] = np.clip(raw, 0, _max_valid_raw(sig.length)).astype(np.int64)
        for j in range(t_k.size):
            # padding=True: bits no signal covers are sent as 1s, as J1939 wants.
            data = msg.encode({k: int(v[j]) for k, v in raws.items()}, scaling=False,
                              padding=True, strict=False)
            frames.append(Frame(int(stamps_ns[j]), msg.frame_id, bytes(data)))
    frames.sort(key=lambda f: (f.timestamp_ns, f.arbitration_id))
    return frames
