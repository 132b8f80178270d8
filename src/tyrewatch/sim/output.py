"""What ``tyrewatch simulate`` writes: drive.log, drive.mcap, truth.csv, vehicle.toml."""

from __future__ import annotations

import io
import math
from pathlib import Path

import can
import numpy as np

from tyrewatch import __version__
from tyrewatch.mcaplog import McapLog, create_private
from tyrewatch.sim.run import DT, SimResult
from tyrewatch.sim.scenarios import Scenario
from tyrewatch.sim.sensors import EPOCH_NS, Frame
from tyrewatch.sim.vehicle import Truck

TRUTH_PERIOD = 0.010  # s, one row per estimator cycle

# The estimate names of INTERFACE.md section 2, in its order.
ESTIMATE_NAMES = (
    "fx_front", "fx_rear", "fx_trailer", "fx_hitch",
    "fy_front", "fy_rear", "fy_trailer", "fy_hitch",
    "fz_front_left", "fz_front_right", "fz_rear_left", "fz_rear_right",
    "fz_trailer1_left", "fz_trailer1_right", "fz_trailer2_left", "fz_trailer2_right",
    "fz_trailer3_left", "fz_trailer3_right", "ltr_tractor", "ltr_trailer",
)
AXLE_NAMES = ("front", "rear", "trailer1", "trailer2", "trailer3")


def truth_table(res: SimResult) -> dict[str, np.ndarray]:
    """Ground truth every 10 ms: the estimate names, then debugging columns (SI units)."""
    step = round(TRUTH_PERIOD / DT)
    k = np.arange(0, res.data.shape[0], step)
    t = res["t"][k]
    fz, fx, fy = res["fz"][k], res["fx_w"][k], res["fy_w"][k]
    psi1 = res["psi"][k, 0]
    fhX, fhY, fhZ = (res["hitch"][k, i] for i in range(3))
    out: dict[str, np.ndarray] = {
        "time_ns": EPOCH_NS + np.rint(t * 1e9).astype(np.int64),
        "fx_front": fx[:, 0:2].sum(1), "fx_rear": fx[:, 2:4].sum(1),
        "fx_trailer": fx[:, 4:].sum(1),
        # Force of the tractor on the trailer, in tractor axes.
        "fx_hitch": np.cos(psi1) * fhX + np.sin(psi1) * fhY,
        "fy_front": fy[:, 0:2].sum(1), "fy_rear": fy[:, 2:4].sum(1),
        "fy_trailer": fy[:, 4:].sum(1),
        "fy_hitch": -np.sin(psi1) * fhX + np.cos(psi1) * fhY,
    }
    for i, name in enumerate(AXLE_NAMES):
        out[f"fz_{name}_left"] = fz[:, 2 * i]
        out[f"fz_{name}_right"] = fz[:, 2 * i + 1]
    left, right = fz[:, 0::2], fz[:, 1::2]
    for unit, sl in (("tractor", slice(0, 2)), ("trailer", slice(2, 5))):
        total = (left[:, sl] + right[:, sl]).sum(1)
        out[f"ltr_{unit}"] = (right[:, sl].sum(1) - left[:, sl].sum(1)) / np.maximum(total, 1.0)
    psi = res["psi"][k]
    # Debugging columns: the true inputs and states behind the estimates.
    out |= {
        "speed": res["u"][k, 0], "lateral_velocity": res["v"][k, 0],
        "yaw_rate_tractor": res["r"][k, 0], "yaw_rate_trailer": res["r"][k, 1],
        "articulation": np.arctan2(np.sin(psi[:, 1] - psi[:, 0]), np.cos(psi[:, 1] - psi[:, 0])),
        "steer_wheel_angle": res["steer_wheel"][k], "road_wheel_angle": res["delta"][k],
        "ax_tractor": res["acc_x"][k, 0], "ay_tractor": res["acc_y"][k, 0],
        "ax_trailer": res["acc_x"][k, 1], "ay_trailer": res["acc_y"][k, 1],
        "roll_tractor": res["phi"][k, 0], "roll_trailer": res["phi"][k, 1],
        "pitch_tractor": res["th"][k, 0], "pitch_trailer": res["th"][k, 1],
        "kingpin_load": fhZ,
    }
    alpha, kappa = res["alpha"][k], res["kappa"][k]
    for i, name in enumerate(AXLE_NAMES):
        out[f"slip_angle_{name}"] = alpha[:, 2 * i: 2 * i + 2].mean(1)
        out[f"slip_ratio_{name}"] = kappa[:, 2 * i: 2 * i + 2].mean(1)
        out[f"damper_force_{name}"] = res["f_damp"][k, 2 * i: 2 * i + 2].sum(1)
    tb = res["t_brake"][k]
    tk = res.truck
    out |= {
        "engine_torque": res["engine_torque"][k],
        "wheel_torque_front": -tb[:, 0:2].sum(1),
        "wheel_torque_rear": res["t_drive_axle"][k] - tb[:, 2:4].sum(1),
        "wheel_torque_trailer": -tb[:, 4:].sum(1),
        "gear_ratio": np.asarray(tk.gear_ratios)[res["gear"][k].astype(int)],
        "x": res["X"][k, 0], "y": res["Y"][k, 0], "path_error": res["path_error"][k],
    }
    return out


def write_truth_csv(table: dict[str, np.ndarray], path: Path) -> None:
    names = list(table)
    cols = [table[n] for n in names]
    with io.TextIOWrapper(create_private(path), encoding="ascii", newline="\n") as f:
        f.write(",".join(names) + "\n")
        for row in zip(*cols, strict=True):
            f.write(str(int(row[0])) + "," + ",".join(f"{x:.7g}" for x in row[1:]) + "\n")


def read_truth_csv(path: Path) -> dict[str, np.ndarray]:
    """truth.csv back as columns (``time_ns`` as int64, the rest float64)."""
    with path.open(encoding="ascii") as f:
        names = f.readline().strip().split(",")
        rows = [line.rstrip("\n").split(",") for line in f]
    out: dict[str, np.ndarray] = {"time_ns": np.array([int(r[0]) for r in rows], dtype=np.int64)}
    values = np.array([r[1:] for r in rows], dtype=np.float64).reshape(len(rows), len(names) - 1)
    for i, name in enumerate(names[1:]):
        out[name] = values[:, i]
    return out


def write_candump(frames: list[Frame], path: Path, channel: str = "can0") -> None:
    """candump -L format, written by python-can's own writer (to a file created as the
    daemon's logs are: 0640 or stricter whatever the umask)."""
    with io.TextIOWrapper(create_private(path), encoding="ascii", newline="\n") as f, \
            can.CanutilsLogWriter(f, channel=channel) as writer:
        for frame in frames:
            writer.on_message_received(can.Message(
                timestamp=frame.timestamp_ns / 1e9, arbitration_id=frame.arbitration_id,
                is_extended_id=True, data=frame.data, channel=channel, is_rx=True))


def write_mcap(frames: list[Frame], path: Path, config_text: str, command: str) -> None:
    with create_private(path) as stream:
        log = McapLog(stream)
        log.metadata("tyrewatch", {"version": __version__, "config": config_text,
                                   "command_line": command})
        for f in frames:
            log.write_frame(f.timestamp_ns, f.arbitration_id, True, f.data, "rx")
        log.finish()


def _f(x: float, nd: int = 4) -> str:
    s = f"{x:.{nd}f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def vehicle_toml(truck: Truck, title: str) -> str:
    """The estimator's view of ``truck`` in the config format of INTERFACE.md section 3.

    Every figure is derived from the simulator's own description, so the file is exactly
    what an engineer would measure on this truck (whole-unit masses and inertias about
    the whole unit's centre of gravity).
    """
    tk = truck
    xc1, zc1 = tk.unit_cog(0)
    xc2, zc2 = tk.unit_cog(1)
    front, rear = tk.unit_axles(0)
    t_axles = tk.unit_axles(1)
    group = float(np.mean([a.x for a in t_axles]))
    tr, tl = tk.tractor, tk.trailer
    lines = [
        f"# {title}",
        "# Written by `tyrewatch simulate` from the simulator's truck; see docs/simulator.md.",
        "",
        "[tractor]",
        f"mass = {_f(tk.unit_mass(0), 1)}                # kg, whole tractor with its axles",
        f"yaw_inertia = {_f(tk.unit_yaw_inertia(0), 1)}       # kg m², about the tractor's CoG",
        f"cog_to_front_axle = {_f(front.x - xc1)}     # m (lf)",
        f"cog_to_rear_axle = {_f(xc1 - rear.x)}      # m (lr)",
        f"cog_to_hitch = {_f(xc1 - tr.hitch_x)}          # m, fifth wheel behind the CoG (lh)",
        f"steering_ratio = {_f(tk.steering_ratio)}",
        f"cog_height = {_f(zc1)}            # m",
        f"sensor_position = [{_f(tr.sensor_x - xc1)}, {_f(tr.sensor_y)}, {_f(tr.sensor_height)}]"
        "  # m: x ahead of the CoG, y left, z above ground",
        f"rolling_resistance = {_f(tk.rolling_resistance)}",
        f"wheel_radius = {_f(tk.wheel_radius)}",
        f"front_wheel_inertia = {_f(2 * front.wheel_inertia, 1)}    # kg m², both front wheels",
        f"rear_wheel_inertia = {_f(2 * rear.wheel_inertia, 1)}     # kg m², the drive axle's wheels",
        f"driveline_inertia = {_f(tk.driveline_inertia, 2)}",
        f"engine_reference_torque = {_f(tk.engine_reference_torque, 1)}",
        f"final_drive_ratio = {_f(tk.final_drive_ratio, 3)}",
        f"driveline_efficiency = {_f(tk.driveline_efficiency, 3)}",
        f"drag_area = {_f(tr.drag_area, 2)}             # m², Cd·A of the tractor's share of the drag",
        "",
        "[trailer]",
        f"mass = {_f(tk.unit_mass(1), 1)}",
        f"yaw_inertia = {_f(tk.unit_yaw_inertia(1), 1)}",
        f"hitch_to_cog = {_f(tl.hitch_x - xc2)}          # m (lft)",
        f"cog_to_axle_group = {_f(xc2 - group)}     # m (lrt)",
        f"cog_height = {_f(zc2)}",
        f"sensor_position = [{_f(tl.sensor_x - xc2)}, {_f(tl.sensor_y)}, {_f(tl.sensor_height)}]",
        f"rolling_resistance = {_f(tk.rolling_resistance)}",
        f"wheel_radius = {_f(tk.wheel_radius)}",
        f"wheel_inertia = {_f(sum(2 * a.wheel_inertia for a in t_axles), 1)}     # kg m², all trailer wheels",
        f"drag_area = {_f(tl.drag_area, 2)}",
    ]
    for a in tk.axles:
        xc = xc1 if a.unit == 0 else xc2
        lines += [
            "",
            "[[axle]]",
            f'name = "{a.name}"',
            f'unit = "{"tractor" if a.unit == 0 else "trailer"}"',
            f"position = {_f(a.x - xc)}",
            f"mass = {_f(a.unsprung_mass, 1)}",
            f"roll_inertia = {_f(a.roll_inertia, 1)}",
            f"track = {_f(a.track)}",
            f"spring_track = {_f(a.spring_track)}",
            f"bellow_area = {_f(a.bellow_area)}",
            f"brake_gain = {_f(a.brake_gain, 3)}",
            f"spring_rate = {_f(a.spring_rate, 1)}",
            f"damper_bump = {_f(a.damper_bump, 1)}",
            f"damper_rebound = {_f(a.damper_rebound, 1)}",
        ]
    return "\n".join(lines) + "\n"


def scenario_vehicle_toml(scenario: Scenario, truck: Truck) -> str:
    """The vehicle.toml of a scenario's truck (also the bundled config/<scenario>.toml)."""
    return vehicle_toml(truck, f"tyrewatch {scenario.name}: {scenario.description}; "
                               f"trailer payload {scenario.payload:.0f} kg")


def check_finite(table: dict[str, np.ndarray]) -> None:
    bad = [k for k, v in table.items() if not np.all(np.isfinite(v))]
    if bad:
        raise FloatingPointError(f"simulation diverged: non-finite {', '.join(bad)}")


def summary(res: SimResult, table: dict[str, np.ndarray], n_frames: int) -> list[str]:
    """A few lines a person reads after a run."""
    static = res.truck.static_wheel_loads()
    fz = np.column_stack([table[f"fz_{a}_{s}"] for a in AXLE_NAMES for s in ("left", "right")])
    rel = fz / static
    return [
        f"scenario {res.scenario.name}: {res.scenario.description}",
        f"  {res.duration:.1f} s at {res.speed * 3.6:.0f} km/h start, gear {res.gear + 1}, "
        f"seed {res.seed}; {n_frames} frames",
        f"  peak |ay| tractor {np.max(np.abs(table['ay_tractor'])) / 9.81:.2f} g, "
        f"trailer {np.max(np.abs(table['ay_trailer'])) / 9.81:.2f} g; "
        f"peak |LTR| tractor {np.max(np.abs(table['ltr_tractor'])):.2f}, "
        f"trailer {np.max(np.abs(table['ltr_trailer'])):.2f}",
        f"  wheel loads {rel.min() * 100:.0f}-{rel.max() * 100:.0f} % of static; "
        f"peak |fy_front| {np.max(np.abs(table['fy_front'])) / 1000:.1f} kN, "
        f"peak |fx_hitch| {np.max(np.abs(table['fx_hitch'])) / 1000:.1f} kN; "
        f"max path error {np.max(np.abs(table['path_error'])):.2f} m",
        f"  final speed {table['speed'][-1] * 3.6:.1f} km/h, "
        f"heading change {math.degrees(float(res['psi'][-1, 0] - res['psi'][0, 0])):.0f}°",
    ]
