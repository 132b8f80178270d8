"""The recording a simulation writes: bus timing, identifiers, encoding, files."""

from __future__ import annotations

import ast
import base64
import json
import tomllib
from collections import defaultdict
from pathlib import Path

import can
import cantools
import numpy as np
import pytest
from mcap.reader import make_reader

from tyrewatch.resources import data_dir, dbc_path
from tyrewatch.sim.output import ESTIMATE_NAMES, read_truth_csv
from tyrewatch.sim.run import DT, simulate
from tyrewatch.sim.scenarios import SCENARIOS
from tyrewatch.sim.sensors import EPOCH_NS, LATENCY, encode_frames
from tyrewatch.sim.vehicle import default_truck

# Transcribed from INTERFACE.md section 1 (cycle in s, the bundled scenarios' rates for
# EBC3 and ASC4) and from J1939-71's default priorities; the sender's source address is
# the one the bundled truck's ECUs use.
EXPECTED = {
    "VDC2": (61449, 0.010, 6, 0x0B),
    "HRW": (65134, 0.020, 2, 0x0B),
    "EEC1": (61444, 0.010, 3, 0x00),
    "ETC2": (61445, 0.100, 6, 0x03),
    "EBC3": (65197, 0.020, 6, 0x0B),
    "ASC4": (65112, 0.020, 6, 0x2F),
    "CCVS1": (65265, 0.100, 6, 0x00),
    "TRLR_DYN": (65296, 0.010, 6, 0xA1),
    "TRLR_WS": (65297, 0.020, 6, 0xA1),
    "TRLR_SUSP1": (65298, 0.020, 6, 0xA1),
    "TRLR_SUSP2": (65299, 0.020, 6, 0xA1),
}
BY_PGN = {v[0]: k for k, v in EXPECTED.items()}


def _frames(folder: Path) -> list[can.Message]:
    return list(can.LogReader(str(folder / "drive.log")))


def _pgn(arbitration_id: int) -> int:
    return cantools.j1939.pgn_from_frame_id(arbitration_id)


@pytest.fixture(scope="module")
def dlc(simulated) -> Path:
    return simulated("dlc")


def test_every_group_at_its_nominal_rate(dlc):
    stamps = defaultdict(list)
    for m in _frames(dlc):
        stamps[_pgn(m.arbitration_id)].append(m.timestamp)
    assert set(stamps) == set(BY_PGN), "exactly the input groups of INTERFACE.md section 1"
    for pgn, ts in stamps.items():
        name = BY_PGN[pgn]
        period = EXPECTED[name][1]
        t = np.array(ts)
        mean = (t[-1] - t[0]) / (len(t) - 1)
        assert abs(mean / period - 1) < 0.05, name
        # ±0.5 ms of jitter around the cycle, never a lost or doubled frame.
        d = np.diff(t)
        assert d.min() > period - 1.2e-3 and d.max() < period + 1.2e-3, name
        assert abs(len(t) - 25.0 / period) <= 1, name


def test_identifiers_carry_pgn_priority_and_source(dlc):
    for m in _frames(dlc):
        assert m.is_extended_id and m.dlc == 8 and not m.is_remote_frame
        prio, _, _, _, _, sa = cantools.j1939.frame_id_unpack(m.arbitration_id)
        name = BY_PGN[_pgn(m.arbitration_id)]
        assert (prio, sa) == EXPECTED[name][2:], name


@pytest.fixture(scope="module")
def noiseless():
    """A short run encoded with every noise and bias set to zero."""
    res = simulate(SCENARIOS["dlc"], duration=8.0)
    zero = defaultdict(float)
    frames = encode_frames(res, np.random.default_rng(5), noise_sd=zero)
    return res, frames


def test_every_field_decodes_to_the_simulated_value_within_one_step(noiseless):
    """cantools decodes each field back to the physical value the sensor model produced
    within one resolution step (the frame's sample instant is known to ±0.5 ms, i.e.
    one of two simulation steps, so both are tried)."""
    from tyrewatch.sim.sensors import physical_signals

    res, frames = noiseless
    db = cantools.database.load_file(str(dbc_path()))
    truth = physical_signals(res, np.random.default_rng(0), noise_sd=defaultdict(float))
    checked = 0
    for f in frames:
        msg = db.get_message_by_frame_id(f.arbitration_id)
        decoded = msg.decode(f.data, decode_choices=False)
        raw = msg.decode(f.data, scaling=False)
        t = (f.timestamp_ns - EPOCH_NS) / 1e9 - LATENCY
        candidates = {min(max(round((t + dt) / DT), 0), res.data.shape[0] - 1) for dt in (-5e-4, 5e-4)}
        for sig in msg.signals:
            values = truth[msg.name][1].get(sig.name)
            if values is None:
                assert raw[sig.name] == (1 << sig.length) - 1, (msg.name, sig.name)
                continue
            err = min(abs(decoded[sig.name] - values[k]) for k in candidates)
            assert err <= abs(sig.scale) * 1.0001, (msg.name, sig.name, err)
            checked += 1
    assert checked > 15000  # every value-carrying field of ~5000 frames


def test_sensors_see_lever_arms_and_roll(noiseless):
    """The tractor's accelerometer reads u·r + g·sin φ in a steady turn, not u·r."""
    res, _ = noiseless
    from tyrewatch.sim.sensors import physical_signals

    sig = physical_signals(res, np.random.default_rng(0), noise_sd=defaultdict(float))
    ay = sig["VDC2"][1]["LateralAcceleration"]
    k = int(np.argmax(np.abs(res["acc_y"][:, 0])))
    phi = res["phi"][k, 0]
    expected = res["acc_y"][k, 0] + 9.81 * np.sin(phi)
    # The sensor is 7 cm ahead of and 0.3 m below the sprung CoG: x·ṙ and z·φ̈ add
    # a few percent at the peak of a lane change.
    assert abs(phi) > 0.01
    assert abs(ay[k] - expected) < 0.08 * abs(expected)
    assert abs(ay[k]) > abs(res["acc_y"][k, 0]) * 1.05


def test_noisy_signals_track_the_truth(dlc):
    """With noise on, decoded wheel speeds and yaw rate follow truth.csv within noise."""
    db = cantools.database.load_file(str(dbc_path()))
    truth = read_truth_csv(dlc / "truth.csv")
    t_truth = truth["time_ns"] / 1e9
    yaw, speed = [], []
    for m in _frames(dlc):
        msg = db.get_message_by_frame_id(m.arbitration_id)
        if msg.name == "VDC2":
            yaw.append((m.timestamp, msg.decode(m.data)["YawRate"]))
        elif msg.name == "HRW":
            d = msg.decode(m.data)
            speed.append((m.timestamp, (d["RearAxleLeftWheelSpeed"] + d["RearAxleRightWheelSpeed"]) / 7.2))
    for series, column, tol in ((yaw, "yaw_rate_tractor", 0.012), (speed, "speed", 0.1)):
        t, v = np.array(series).T
        ref = np.interp(t - LATENCY, t_truth, truth[column])
        # Gyro: 2 mrad/s noise and up to ~3 mrad/s bias (3σ); wheels: slip and noise.
        assert np.sqrt(np.mean((v - ref) ** 2)) < tol, column


def test_unused_fields_are_not_available(simulated):
    folder = simulated("dlc", "--duration", "2", "--no-articulation-sensor")
    seen = set()
    for m in _frames(folder):
        name = BY_PGN[_pgn(m.arbitration_id)]
        d = bytes(m.data)
        if name == "VDC2":
            assert d[2] == 0xFF  # turn counter and sensor type
        elif name == "EEC1":
            assert d[0] == 0xFF and d[5] == 0xFF and d[6] == 0xFF and d[7] == 0xFF
        elif name == "ETC2":
            assert d[4:8] == b"\xff" * 4
        elif name == "EBC3":
            assert d[4:8] == b"\xff" * 4  # the tractor has one rear axle
        elif name == "CCVS1":
            assert d[0] == 0xFF and d[3:8] == b"\xff" * 5
        elif name == "TRLR_DYN":
            assert d[6:8] == b"\xff\xff"  # no articulation sensor fitted
        elif name == "TRLR_SUSP2":
            assert d[6:8] == b"\xff\xff"
        seen.add(name)
    assert seen == set(EXPECTED)


def test_mcap_holds_the_same_frames_as_the_candump_log(dlc):
    frames = _frames(dlc)
    with (dlc / "drive.mcap").open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == len(frames)
        schemas = {s.id: s for s in summary.schemas.values()}
        channel = next(iter(summary.channels.values()))
        assert channel.topic == "/can/frames" and channel.message_encoding == "json"
        assert schemas[channel.schema_id].encoding == "jsonschema"
        json.loads(schemas[channel.schema_id].data)
        messages = [(m.log_time, json.loads(m.data)) for _, _, m in reader.iter_messages()]
        meta = {r.name: r.metadata for r in reader.iter_metadata()}
    assert set(meta["tyrewatch"]) == {"version", "config", "command_line"}
    assert meta["tyrewatch"]["config"] == (dlc / "vehicle.toml").read_text()
    for frame, (log_time, body) in zip(frames, messages, strict=True):
        assert body["timestamp"] == log_time == round(frame.timestamp * 1e6) * 1000
        assert body["id"] == frame.arbitration_id and body["extended"] is True
        assert base64.b64decode(body["data"]) == bytes(frame.data)
        assert body["dlc"] == 8 and body["direction"] == "rx"


INTERFACE_KEYS = {
    "tractor": {"mass", "yaw_inertia", "cog_to_front_axle", "cog_to_rear_axle", "cog_to_hitch",
                "steering_ratio", "cog_height", "sensor_position", "rolling_resistance",
                "wheel_radius", "front_wheel_inertia", "rear_wheel_inertia", "driveline_inertia",
                "engine_reference_torque", "final_drive_ratio", "driveline_efficiency"},
    "trailer": {"mass", "yaw_inertia", "hitch_to_cog", "cog_to_axle_group", "cog_height",
                "sensor_position", "rolling_resistance", "wheel_radius", "wheel_inertia"},
    "axle": {"name", "unit", "position", "mass", "roll_inertia", "track", "spring_track",
             "bellow_area", "brake_gain"},
}
# tyrewatch's optional [[axle]] keys (config.AXLE_DAMPER_LIMITS, docs/vertical.md): the
# simulator gives its trucks' dampers so that the estimator's damper term is on.
DAMPER_KEYS = {"spring_rate", "damper_bump", "damper_rebound"}


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_bundled_config_is_what_the_simulator_drives(scenario):
    from tyrewatch.sim.bundle import bundled_configs

    text = (data_dir("config") / f"{scenario}.toml").read_text()
    assert text == bundled_configs()[scenario], "run python -m tyrewatch.sim.bundle"
    cfg = tomllib.loads(text)
    assert set(cfg) == {"tractor", "trailer", "axle"}
    # The INTERFACE.md keys, and tyrewatch's optional drag areas: the simulator's own.
    truck = default_truck(SCENARIOS[scenario].payload)
    assert set(cfg["tractor"]) == INTERFACE_KEYS["tractor"] | {"drag_area"}
    assert set(cfg["trailer"]) == INTERFACE_KEYS["trailer"] | {"drag_area"}
    assert (cfg["tractor"]["drag_area"], cfg["trailer"]["drag_area"]) == (
        truck.tractor.drag_area, truck.trailer.drag_area)
    assert [a["name"] for a in cfg["axle"]] == ["front", "rear", "trailer1", "trailer2", "trailer3"]
    for axle, spec in zip(cfg["axle"], truck.axles, strict=True):
        assert set(axle) == INTERFACE_KEYS["axle"] | DAMPER_KEYS
        assert [axle[k] for k in sorted(DAMPER_KEYS)] == [getattr(spec, k) for k in sorted(DAMPER_KEYS)]
    tr = cfg["tractor"]
    wheelbase = tr["cog_to_front_axle"] + tr["cog_to_rear_axle"]
    positions = {a["name"]: a["position"] for a in cfg["axle"]}
    assert positions["front"] == pytest.approx(tr["cog_to_front_axle"])
    assert positions["front"] - positions["rear"] == pytest.approx(wheelbase)
    assert np.mean([positions[f"trailer{i}"] for i in (1, 2, 3)]) == pytest.approx(
        -cfg["trailer"]["cog_to_axle_group"], abs=1e-3)


def test_a_simulated_folder_is_current_only_for_the_present_truck(dlc, tmp_path):
    """The benches reuse simulated folders (``sim.bundle.is_current``): one whose
    vehicle.toml the simulator would no longer write, or without its drive, is simulated
    again instead of giving a past truck's figures."""
    import shutil

    from tyrewatch.sim.bundle import is_current

    assert is_current(dlc, "dlc")
    assert not is_current(dlc, "brake_turn")  # another scenario's truck (its payload)
    copy = tmp_path / "dlc"
    shutil.copytree(dlc, copy)
    text = (copy / "vehicle.toml").read_text()
    (copy / "vehicle.toml").write_text("\n".join(line for line in text.splitlines()
                                                 if not line.startswith("damper_")) + "\n")
    assert not is_current(copy, "dlc")  # simulated before the damper keys
    (copy / "vehicle.toml").write_text(text)
    assert is_current(copy, "dlc")
    (copy / "drive.log").unlink()
    assert not is_current(copy, "dlc")
    assert not is_current(tmp_path / "nothing", "dlc")


def test_vehicle_toml_is_the_bundled_config(dlc):
    assert (dlc / "vehicle.toml").read_text() == (data_dir("config") / "dlc.toml").read_text()


def test_truth_csv_has_every_estimate_every_10_ms(dlc):
    truth = read_truth_csv(dlc / "truth.csv")
    assert list(truth)[: 1 + len(ESTIMATE_NAMES)] == ["time_ns", *ESTIMATE_NAMES]
    assert np.all(np.diff(truth["time_ns"]) == 10_000_000)
    assert len(truth["time_ns"]) == 2500
    for name in ESTIMATE_NAMES:
        assert np.all(np.isfinite(truth[name])), name
    static = np.array([truth[f"fz_{a}_left"][0] for a in ("front", "rear", "trailer1")])
    assert np.all(static > 20_000)


def test_same_seed_same_bytes_other_seed_other_bytes(simulated, tmp_path):
    a = simulated("sine_sweep", "--duration", "3", "--seed", "7")
    from tyrewatch.cli import main

    b = tmp_path / "again"
    assert main(["simulate", "sine_sweep", "--duration", "3", "--seed", "7", "--out", str(b), "--quiet"]) == 0
    assert (a / "drive.log").read_bytes() == (b / "drive.log").read_bytes()
    assert (a / "truth.csv").read_bytes() == (b / "truth.csv").read_bytes()
    c = simulated("sine_sweep", "--duration", "3", "--seed", "8")
    assert (a / "drive.log").read_bytes() != (c / "drive.log").read_bytes()


def test_simulator_imports_nothing_from_the_estimator():
    """The ground truth must not share code with what it judges (MODEL.md section 6)."""
    allowed = {"tyrewatch", "tyrewatch.resources", "tyrewatch.mcaplog"}
    sim = Path(__file__).resolve().parents[2] / "src" / "tyrewatch" / "sim"
    for path in sim.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                if name.startswith("tyrewatch"):
                    assert name.startswith("tyrewatch.sim") or name in allowed, (path.name, name)


def test_can_utils_reads_the_candump_log(dlc, tmp_path):
    """can-utils' own parser (log2asc, the one canplayer uses) accepts drive.log and
    gives back the same frames, read again by python-can's ASC reader."""
    import shutil
    import subprocess

    log2asc = shutil.which("log2asc")
    assert log2asc, "can-utils is not installed (.ci/run installs it)"
    asc = tmp_path / "drive.asc"
    with asc.open("w") as out:
        subprocess.run([log2asc, "-I", str(dlc / "drive.log"), "can0"], stdout=out, check=True)
    frames = _frames(dlc)
    back = list(can.ASCReader(str(asc)))
    assert len(back) == len(frames)
    t0 = frames[0].timestamp
    for a, b in zip(frames, back, strict=True):
        assert (a.arbitration_id, bytes(a.data), a.is_extended_id) == (b.arbitration_id, bytes(b.data), True)
        assert abs((a.timestamp - t0) - (b.timestamp - back[0].timestamp)) < 2e-6
