"""The configuration file and ``tyrewatch check-config`` (INTERFACE.md section 3)."""

from __future__ import annotations

import copy
import math
import re
import subprocess
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tyrewatch.cli import main
from tyrewatch.config import (
    AxleConfig,
    BusConfig,
    Config,
    ConfigError,
    ConfigFileError,
    EstimatorConfig,
    load_config,
    parse_config,
)

ROOT = Path(__file__).parents[1]
# The simulator's trucks (example.toml is the annotated file for a user's own truck).
BUNDLED = sorted(p for p in (ROOT / "config").glob("*.toml") if p.name != "example.toml")
EXAMPLE = ROOT / "config" / "example.toml"
BASE = tomllib.loads((ROOT / "config" / "dlc.toml").read_text(encoding="utf-8"))


def check_config(path: Path | str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tyrewatch", "check-config", str(path)],
                          capture_output=True, text=True, timeout=60)


# --------------------------------------------------------------- a tiny TOML writer


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(v)


def to_toml(data: dict[str, Any]) -> str:
    lines = [f"{k} = {_value(v)}" for k, v in data.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict))]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_value(vv)}" for kk, vv in v.items()]
    for k, v in data.items():
        if isinstance(v, list) and v and isinstance(v[0], dict):
            for table in v:
                lines += ["", f"[[{k}]]"] + [f"{kk} = {_value(vv)}" for kk, vv in table.items()]
    return "\n".join(lines) + "\n"


def base() -> dict[str, Any]:
    data = copy.deepcopy(BASE)
    data["bus"] = {"interface": "virtual", "channel": "vcan0", "bitrate": 250000,
                   "transmit": False, "preferred_address": 0xA0, "name_identity": 7,
                   "sensor_node_address": 0xA1}
    data["estimator"] = {"rate_hz": 100}
    return data


def write(tmp_path: Path, data: dict[str, Any] | str, name: str = "vehicle.toml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else to_toml(data), encoding="utf-8")
    return path


def problems_of(data: dict[str, Any] | str) -> list[str]:
    with pytest.raises(ConfigError) as info:
        parse_config(data if isinstance(data, str) else to_toml(data), "x.toml")
    return [str(p) for p in info.value.problems]


# ---------------------------------------------------------------- good files


@pytest.mark.parametrize("path", BUNDLED, ids=lambda p: p.name)
def test_bundled_configs_load(path: Path):
    config = load_config(path)
    assert isinstance(config, Config)
    assert config.path == path
    assert config.source_text == path.read_text(encoding="utf-8")
    assert config.bus == BusConfig()  # the bundled files rely on the [bus] defaults
    assert config.estimator == EstimatorConfig() and config.estimator.rate_hz == 100
    assert [a.name for a in config.axles] == ["front", "rear", "trailer1", "trailer2", "trailer3"]
    assert config.tractor.sensor_position == (0.4, 0.0, 0.85)
    assert isinstance(config.tractor.sensor_position, tuple)
    assert config.axle("rear") is config.axles[1] and config.axle("trailer9") is None


@pytest.mark.parametrize("path", BUNDLED, ids=lambda p: p.name)
def test_check_config_accepts_bundled(path: Path):
    p = check_config(path)
    assert p.returncode == 0, p.stdout + p.stderr
    assert f"{path}: OK" in p.stdout
    assert p.stderr == ""


def test_defaults_and_explicit_bus(tmp_path: Path):
    config = load_config(write(tmp_path, base()))
    assert config.bus == BusConfig(interface="virtual", channel="vcan0", bitrate=250000,
                                   transmit=False, preferred_address=0xA0, name_identity=7,
                                   sensor_node_address=0xA1)
    assert BusConfig().sensor_node_address is None and BusConfig().preferred_address == 0xA0
    assert isinstance(config.estimator.rate_hz, float)
    # ints are accepted for floats
    data = base()
    data["tractor"]["mass"] = 8000
    assert load_config(write(tmp_path, data)).tractor.mass == 8000.0


def test_two_trailer_axles_are_fine(tmp_path: Path):
    data = base()
    data["axle"] = [*data["axle"][:3], dict(data["axle"][3], position=-2.7122)]
    data["axle"][2]["position"] = -1.4022  # mean -2.0572
    config = load_config(write(tmp_path, data))
    assert [a.name for a in config.trailer_axles] == ["trailer1", "trailer2"]
    loads = config.static_loads()
    assert loads.axle["trailer1"] == pytest.approx(loads.axle["trailer2"])
    assert "trailer3" not in loads.axle


def test_static_loads_balance_and_match_the_simulator():
    from tyrewatch.sim.scenarios import SCENARIOS
    from tyrewatch.sim.vehicle import default_truck

    config = load_config(ROOT / "config" / "dlc.toml")
    loads = config.static_loads()
    total = config.tractor.mass + config.trailer.mass
    assert sum(loads.axle.values()) == pytest.approx(total * 9.81)
    truck = default_truck(SCENARIOS["dlc"].payload)
    sim = truck.static_wheel_loads()
    ours = [loads.wheel[a.name] for a in config.axles for _ in (0, 1)]
    assert ours == pytest.approx(list(sim), abs=5.0)  # the file rounds to 0.1 mm


def test_axle_dataclass_fields_are_the_toml_keys():
    assert [f for f in AxleConfig.__dataclass_fields__] == list(BASE["axle"][0])


def test_damper_keys_are_optional_and_reach_the_vertical_forces(tmp_path: Path):
    """spring_rate, damper_bump and damper_rebound (tyrewatch's extension of [[axle]]):
    given, each axle's damper time constants are damper / spring rate; left out, the file
    is still valid and the damper term is off for that axle, and check-config says so."""
    from tyrewatch.pipeline import Pipeline

    est = Pipeline(load_config(write(tmp_path, base()))).estimator
    taus = [a.damper_time_constant for a in est.vertical.axles.axles]
    expected = [(a["damper_bump"] / a["spring_rate"], a["damper_rebound"] / a["spring_rate"])
                for a in BASE["axle"]]
    assert taus == expected
    assert taus[0] == pytest.approx((0.03, 0.06))  # the simulator's front axle, docs/vertical.md
    data = base()
    for a in data["axle"]:
        for key in ("spring_rate", "damper_bump", "damper_rebound"):
            del a[key]
    data["axle"][1].update(spring_rate=8.0e5, damper_bump=1.8e4, damper_rebound=3.6e4)
    config = load_config(write(tmp_path, data))
    assert config.axles[0].spring_rate is None
    taus = [a.damper_time_constant for a in Pipeline(config).estimator.vertical.axles.axles]
    assert taus == [None, (1.8e4 / 8.0e5, 3.6e4 / 8.0e5), None, None, None]
    out = check_config(write(tmp_path, data)).stdout
    assert "rear: 800 kN/m, 18/36 kN s/m" in out
    assert "not given for front, trailer1, trailer2, trailer3" in out
    for key in ("spring_rate", "damper_bump", "damper_rebound"):
        del data["axle"][1][key]
    out = check_config(write(tmp_path, data)).stdout
    assert "dampers    not given: the vertical forces leave the dampers' force out" in out


def test_drag_areas_and_hitch_weight_are_optional(tmp_path: Path):
    """drag_area of [tractor] and [trailer] (tyrewatch's extension): given, they reach
    the model's x rows; absent, 0 (no drag), and check-config says so. hitch_x_weight:
    absent, the masses' weight; given (0 allowed), that, and check-config lists it."""
    from tyrewatch.estimator import dynamics as dyn
    from tyrewatch.pipeline import Pipeline

    config = load_config(write(tmp_path, base()))
    est = Pipeline(config).estimator
    assert (est.p.rigid.drag1, est.p.rigid.drag2) == (4.0, 1.5)
    assert est.square.w == pytest.approx(dyn.hitch_x_weight(est.p.rigid))
    out = check_config(write(tmp_path, base())).stdout
    assert "drag       Cd·A tractor 4 m², trailer 1.5 m² (at 80 km/h: 1.19 and 0.44 kN)" in out
    data = base()
    del data["tractor"]["drag_area"], data["trailer"]["drag_area"]
    data["estimator"]["hitch_x_weight"] = 0
    config = load_config(write(tmp_path, data))
    assert (config.tractor.drag_area, config.trailer.drag_area) == (0.0, 0.0)
    est = Pipeline(config).estimator
    assert (est.p.rigid.drag1, est.p.rigid.drag2, est.square.w) == (0.0, 0.0, 0.0)
    out = check_config(write(tmp_path, data)).stdout
    assert "drag       not given: the hitch force carries the aerodynamic drag" in out
    assert "tuned: hitch_x_weight 0" in out


# ---------------------------------------------------------------- broken files


def _set(table: str, key: str, value: Any) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        d[table][key] = value
    return edit


def _del(table: str, key: str) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        del d[table][key]
    return edit


def _axle(i: int, key: str, value: Any) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        d["axle"][i - 1][key] = value
    return edit


def _del_axle(i: int, key: str) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        del d["axle"][i - 1][key]
    return edit


def _shift_trailer_axles(dx: float) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        for a in d["axle"][2:]:
            a["position"] += dx
    return edit


def _drop_axle(i: int) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        del d["axle"][i - 1]
    return edit


def _swap_front_rear(d: dict) -> None:
    d["axle"][0], d["axle"][1] = d["axle"][1], d["axle"][0]


def _duplicate_trailer1(d: dict) -> None:
    d["axle"][3] = dict(d["axle"][2])


def _no_trailer_axles(d: dict) -> None:
    d["axle"] = d["axle"][:2]


def _axle_as_table(d: dict) -> None:
    d["axle_table"] = d.pop("axle")[0]


def _short_wheelbase(d: dict) -> None:
    d["tractor"]["cog_to_front_axle"] = 0.9
    d["tractor"]["cog_to_rear_axle"] = 1.4
    d["tractor"]["cog_to_hitch"] = 1.2
    d["tractor"]["sensor_position"] = [0.2, 0.0, 0.85]
    d["axle"][0]["position"] = 0.9
    d["axle"][1]["position"] = -1.4


def _front_lifts(d: dict) -> None:
    # the trailer's CoG just behind the king pin, the fifth wheel far behind the rear axle
    d["tractor"]["cog_to_hitch"] = 4.0
    d["trailer"]["hitch_to_cog"] = 0.5
    d["trailer"]["cog_to_axle_group"] = 7.5
    d["trailer"]["sensor_position"] = [0.0, 0.0, 1.25]
    for a, x in zip(d["axle"][2:], (-6.19, -7.5, -8.81), strict=True):
        a["position"] = x


def _heavy_trailer_axles(d: dict) -> None:
    d["trailer"]["mass"] = 5000.0
    d["trailer"]["yaw_inertia"] = 70000.0
    for a in d["axle"][2:]:
        a["mass"] = 2000.0


def _crowded_trailer_axles(d: dict) -> None:
    for a, x in zip(d["axle"][2:], (-1.6, -2.0572, -2.5144), strict=True):
        a["position"] = x


def _rename(table: str, new: str) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        d[new] = d.pop(table)
    return edit


def _drop_table(table: str) -> Callable[[dict], None]:
    def edit(d: dict) -> None:
        del d[table]
    return edit


NAN, INF = float("nan"), float("inf")

# (id, edit, the key the message must name, a word of the message)
BROKEN: list[tuple[str, Callable[[dict], None], str, str]] = [
    # types
    ("bool-as-number", _set("tractor", "mass", True), "tractor.mass", "must be a number, not boolean"),
    ("string-as-number", _set("trailer", "mass", "30000"), "trailer.mass", "must be a number, not string"),
    ("nan", _set("tractor", "cog_height", NAN), "tractor.cog_height", "nan is not a finite number"),
    ("inf", _axle(2, "track", INF), "axle[2].track", "inf is not a finite number"),
    ("nan-in-vector", _set("trailer", "sensor_position", [1.0, NAN, 1.2]),
     "trailer.sensor_position[1]", "not a finite number"),
    ("vector-length", _set("tractor", "sensor_position", [0.4, 0.0]),
     "tractor.sensor_position", "array of 3 numbers"),
    ("float-as-integer", _set("bus", "bitrate", 500000.0), "bus.bitrate", "must be an integer"),
    ("int-as-bool", _set("bus", "transmit", 1), "bus.transmit", "must be true or false"),
    ("number-as-string", _axle(1, "name", 1), "axle[1].name", "must be a string"),
    ("bool-rate", _set("estimator", "rate_hz", False), "estimator.rate_hz", "boolean"),
    # missing
    ("missing-key", _del("tractor", "steering_ratio"), "tractor.steering_ratio", "missing"),
    ("missing-axle-key", lambda d: d["axle"][4].pop("brake_gain"),
     "axle[5].brake_gain", "missing"),
    ("missing-tractor", _drop_table("tractor"), "tractor", "missing"),
    ("missing-axles", _drop_table("axle"), "axle", "missing"),
    # unknown
    ("unknown-key", _set("tractor", "colour", "red"), "tractor.colour", "unknown key"),
    ("typo", lambda d: d["trailer"].update(cog_heigth=d["trailer"].pop("cog_height")),
     "trailer.cog_heigth", "did you mean 'cog_height'"),
    ("unknown-table", lambda d: d.update(cab={"seats": 2}), "cab", "unknown table"),
    ("unknown-top-key", lambda d: d.update(version=3), "version", "unknown key"),
    ("unknown-axle-key", _axle(3, "tyres", 2), "axle[3].tyres", "unknown key"),
    ("unknown-bus-key", _set("bus", "fd", True), "bus.fd", "unknown key"),
    ("axle-not-array", _axle_as_table, "axle_table", "unknown table"),
    ("table-not-table", lambda d: d.update(tractor=5), "tractor", "must be a table, not integer"),
    ("axle-item-not-table", lambda d: d.update(axle=[1, 2]), "axle[2]", "must be a table"),
    # ranges
    ("negative-mass", _set("tractor", "mass", -8000.0), "tractor.mass", "out of range"),
    ("tractor-too-heavy", _set("tractor", "mass", 80000.0), "tractor.mass", "3000..25000 kg"),
    ("trailer-mass-in-tonnes", _set("trailer", "mass", 30.0), "trailer.mass", "out of range"),
    ("zero-inertia", _set("tractor", "yaw_inertia", 0.0), "tractor.yaw_inertia", "out of range"),
    ("zero-wheel-inertia", _set("trailer", "wheel_inertia", 0.0), "trailer.wheel_inertia",
     "must be more than 0"),
    ("zero-driveline", _set("tractor", "driveline_inertia", 0), "tractor.driveline_inertia",
     "must be more than 0"),
    ("negative-roll-inertia", _axle(4, "roll_inertia", -1.0), "axle[4].roll_inertia", "more than 0"),
    ("cog-height", _set("trailer", "cog_height", 5.0), "trailer.cog_height", "0.5..3.5 m"),
    ("wheel-radius", _set("tractor", "wheel_radius", 1.5), "tractor.wheel_radius", "0.3..0.7 m"),
    ("track", _axle(1, "track", 3.0), "axle[1].track", "1.2..2.55 m"),
    ("efficiency", _set("tractor", "driveline_efficiency", 1.2), "tractor.driveline_efficiency",
     "out of range"),
    ("rolling-resistance", _set("trailer", "rolling_resistance", -0.01), "trailer.rolling_resistance",
     "out of range"),
    ("brake-gain", _axle(2, "brake_gain", 0.12), "axle[2].brake_gain", "1..100 N m/kPa"),
    ("bellow-area", _axle(1, "bellow_area", 35.0), "axle[1].bellow_area", "out of range"),
    # the optional damper keys: in N/m and N s/m (kN by mistake is out of range), all three
    ("spring-rate-in-kN", _axle(1, "spring_rate", 400.0), "axle[1].spring_rate",
     "400 N/m is out of range 10000..1e+07 N/m"),
    ("damper-negative", _axle(3, "damper_rebound", -5.0e4), "axle[3].damper_rebound",
     "must be more than 0 and at most 500000 N s/m"),
    ("damper-string", _axle(2, "damper_bump", "18000"), "axle[2].damper_bump", "must be a number"),
    ("damper-without-spring", _del_axle(4, "spring_rate"), "axle[4].spring_rate",
     "damper_bump, damper_rebound given, so spring_rate must be too"),
    ("spring-without-dampers", lambda d: [d["axle"][0].pop(k) for k in ("damper_bump", "damper_rebound")],
     "axle[1].damper_bump", "spring_rate given, so damper_bump and damper_rebound must be too"),
    # the optional drag areas, m² (0 allowed: none)
    ("drag-negative", _set("tractor", "drag_area", -1.0), "tractor.drag_area", "out of range 0..15 m²"),
    ("drag-in-cm2", _set("trailer", "drag_area", 15000.0), "trailer.drag_area", "out of range 0..15 m²"),
    ("drag-string", _set("trailer", "drag_area", "4"), "trailer.drag_area", "must be a number"),
    ("hitch-weight-percent", _set("estimator", "hitch_x_weight", 7.0), "estimator.hitch_x_weight",
     "out of range 0..1"),
    ("rate-low", _set("estimator", "rate_hz", 5), "estimator.rate_hz", "10..1000 Hz"),
    ("rate-high", _set("estimator", "rate_hz", 2000.0), "estimator.rate_hz", "out of range"),
    ("method", _set("estimator", "method", "ekf"), "estimator.method", "not one of"),
    ("trailer-load", _set("estimator", "trailer_load", "weigh"), "estimator.trailer_load", "not one of"),
    ("k3-in-kN", _set("estimator", "observer_k3", 200.0), "estimator.observer_k3", "out of range"),
    ("tau-in-ms", _set("estimator", "smo_tau", 20.0), "estimator.smo_tau", "at most 1 s"),
    ("trail-negative", _set("estimator", "tyre_trail", -0.01), "estimator.tyre_trail", "out of range"),
    ("address-null", _set("bus", "preferred_address", 254), "bus.preferred_address", "0..253"),
    ("address-negative", _set("bus", "sensor_node_address", -1), "bus.sensor_node_address", "0..253"),
    ("bitrate", _set("bus", "bitrate", 400000), "bus.bitrate", "not one of"),
    ("name-identity", _set("bus", "name_identity", 2**21), "bus.name_identity", "out of range"),
    ("interface", _set("bus", "interface", "sockcan"), "bus.interface", "did you mean 'socketcan'"),
    ("axle-name", _axle(5, "name", "trailer4"), "axle[5].name", "not one of"),
    ("axle-unit", _axle(1, "unit", "dolly"), "axle[1].unit", "not one of"),
    # consistency
    ("same-addresses", _set("bus", "sensor_node_address", 0xA0), "bus.sensor_node_address",
     "also bus.preferred_address"),
    ("unit-mismatch", _axle(1, "unit", "trailer"), "axle[1].unit", "on the tractor"),
    ("spring-track", _axle(3, "spring_track", 2.1), "axle[3].spring_track", "wider than the track"),
    ("front-position", _axle(1, "position", 1.3), "axle[1].position", "cog_to_front_axle"),
    ("rear-sign", _axle(2, "position", 2.6), "axle[2].position", "-cog_to_rear_axle"),
    ("trailer-group", _shift_trailer_axles(0.05), "axle[3].position", "cog_to_axle_group"),
    ("trailer-group-geometry", _set("trailer", "cog_to_axle_group", 2.3), "axle[3].position",
     "within 2 cm"),
    ("crowded-axles", _crowded_trailer_axles, "axle[4].position", "tyres would overlap"),
    ("wheelbase", _short_wheelbase, "tractor.cog_to_rear_axle", "wheelbase"),
    ("hitch-behind", _set("tractor", "cog_to_hitch", 4.5), "tractor.cog_to_hitch",
     "behind the rear axle"),
    ("kingpin-to-group", _set("trailer", "hitch_to_cog", 12.0), "trailer.cog_to_axle_group",
     "king pin to axle group"),
    ("gyration", _set("trailer", "yaw_inertia", 5000.0), "trailer.yaw_inertia", "radius of gyration"),
    ("sensor-x", _set("tractor", "sensor_position", [6.0, 0.0, 0.85]), "tractor.sensor_position[0]",
     "outside the tractor"),
    ("sensor-y", _set("trailer", "sensor_position", [1.6, 2.0, 1.25]), "trailer.sensor_position[1]",
     "outside the vehicle"),
    ("sensor-z", _set("trailer", "sensor_position", [1.6, 0.0, -0.2]), "trailer.sensor_position[2]",
     "above the ground"),
    ("front-lifts", _front_lifts, "axle[1]", "does not exceed its own weight"),
    ("axle-masses", _heavy_trailer_axles, "trailer.mass", "axle masses"),
    # the axle set
    ("no-rear", _drop_axle(2), "axle", "no 'rear' axle"),
    ("no-trailer-axle", _no_trailer_axles, "axle", "no trailer axle"),
    ("gap", _drop_axle(4), "axle", "'trailer3' without 'trailer2'"),
    ("order", _swap_front_rear, "axle[1].name", "list the axles front to rear"),
    ("duplicate", _duplicate_trailer1, "axle[4].name", "again (already axle[3])"),
]


@pytest.mark.parametrize(("edit", "key", "words"), [c[1:] for c in BROKEN], ids=[c[0] for c in BROKEN])
def test_broken_file_names_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str], edit, key, words):
    # In-process through the console script's own main() (the same code and output as
    # the subprocess tests below, without ~70 interpreter start-ups).
    data = base()
    edit(data)
    path = write(tmp_path, data)
    assert main(["check-config", str(path)]) == 2
    out, err = capsys.readouterr()
    lines = out.splitlines()
    assert any(line.startswith(f"{path}: {key}: ") and words in line for line in lines), lines
    n = len(lines)
    assert err == f"tyrewatch check-config: error: {path}: {n} problem{'s' if n > 1 else ''}\n"


def test_broken_file_through_the_console_script(tmp_path: Path):
    data = base()
    data["axle"][1]["track"] = True
    path = write(tmp_path, data)
    p = check_config(path)
    assert p.returncode == 2
    assert p.stdout == f"{path}: axle[2].track: must be a number, not boolean true\n"
    assert p.stderr == f"tyrewatch check-config: error: {path}: 1 problem\n"


def test_base_of_the_broken_files_is_valid(tmp_path: Path):
    assert check_config(write(tmp_path, base())).returncode == 0


def test_every_problem_is_reported(tmp_path: Path):
    data = base()
    data["tractor"]["mass"] = True
    data["tractor"]["cog_height"] = NAN
    del data["trailer"]["wheel_radius"]
    data["trailer"]["paint"] = "blue"
    data["bus"]["bitrate"] = 123
    data["estimator"]["rate_hz"] = 1
    data["axle"][1]["track"] = 9.0
    data["axle"][4]["spring_track"] = 2.2
    data["axle"][0]["position"] = 1.5
    path = write(tmp_path, data)
    p = check_config(path)
    assert p.returncode == 2
    keys = [line.split(": ")[1] for line in p.stdout.splitlines()]
    assert sorted(keys) == sorted([
        "tractor.mass", "tractor.cog_height", "trailer.wheel_radius", "trailer.paint",
        "bus.bitrate", "estimator.rate_hz", "axle[2].track", "axle[5].spring_track",
        "axle[1].position"])
    assert p.stderr.strip().endswith(f"{path}: 9 problems")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert len(info.value.problems) == 9
    assert "and 8 more problems" in str(info.value)


def test_missing_table_is_one_problem_not_one_per_key():
    data = base()
    del data["trailer"]
    assert problems_of(data) == ["trailer: missing: the [trailer] table is required"]
    data = base()
    data["tractor"] = 5
    assert problems_of(data) == ["tractor: must be a table, not integer"]
    assert [p.split(":")[0] for p in problems_of("")] == ["tractor", "trailer", "axle"]


@pytest.mark.parametrize(
    ("text", "where"),
    [("[tractor]\nmass = = 3\n", "line 2, column 8"),
     ("[bus]\nbitrate = 500000\n[bus]\n", "line 3, column 5"),
     ("[tractor\n", "line 1, column 9")],
)
def test_syntax_error_has_line_and_column(tmp_path: Path, text: str, where: str):
    path = write(tmp_path, text)
    p = check_config(path)
    assert p.returncode == 2
    assert p.stdout.startswith(f"{path}: TOML syntax error at {where}: "), p.stdout
    assert len(p.stdout.splitlines()) == 1


def test_missing_and_unreadable_files(tmp_path: Path):
    for path in (tmp_path / "nope.toml", tmp_path):
        p = check_config(path)
        assert p.returncode == 2
        assert p.stdout == ""
        assert p.stderr.count("\n") == 1 and str(path) in p.stderr and "cannot read" in p.stderr
    with pytest.raises(ConfigFileError):
        load_config(tmp_path / "nope.toml")


def test_not_utf8(tmp_path: Path):
    path = tmp_path / "latin1.toml"
    path.write_bytes("# Anhänger\n".encode("latin-1"))
    p = check_config(path)
    assert p.returncode == 2 and "not UTF-8" in p.stdout


def test_summary(tmp_path: Path):
    p = check_config(write(tmp_path, base()))
    assert p.returncode == 0, p.stdout
    out = p.stdout
    for words in ("OK", "virtual vcan0, 250 kbit/s, listen only, address 0xA0",
                  "sensor node pinned to 0xA1", "100 Hz", "8000 kg", "30000 kg",
                  "wheelbase 3.800 m", "king-pin load 78.6 kN", "static load"):
        assert words in out, words
    rows = [r for r in (line.split() for line in out.splitlines())
            if r and r[0] in ("front", "rear", "trailer1", "trailer2", "trailer3")]
    assert [r[0] for r in rows] == ["front", "rear", "trailer1", "trailer2", "trailer3"]
    assert rows[0][-2:] == ["29.95", "kN"] and rows[1][-2:] == ["48.60", "kN"]
    assert len(out.splitlines()) <= 24  # one screen


def test_help():
    p = subprocess.run([sys.executable, "-m", "tyrewatch", "check-config", "--help"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "FILE" in p.stdout


# ---------------------------------------------------------------- the annotated example


def test_annotated_example_is_valid_and_sets_every_bus_key():
    p = check_config(EXAMPLE)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "sensor node pinned to 0xA1" in p.stdout and "normal scheduling, any CPU" in p.stdout
    text = EXAMPLE.read_text(encoding="utf-8")
    for key in ("interface", "channel", "bitrate", "transmit", "preferred_address", "name_identity",
                "sensor_node_address", "rate_hz", "realtime_priority", "cpu_affinity"):
        assert f"\n{key} = " in text, key
    config = load_config(EXAMPLE)
    assert config.bus.sensor_node_address == 0xA1 and config.daemon.cpu_affinity == ()
    # annotated: every key up to the end of the first [[axle]] says what it is on its line
    head = text[:text.index("[[axle]]", text.index("[[axle]]") + 1)]
    bare = [line for line in head.splitlines()
            if re.match(r"^[a-z_]+ = ", line) and "#" not in line and not line.startswith(("name", "unit"))]
    assert bare == []


# ---------------------------------------------------------------- [daemon]


def test_daemon_table(tmp_path: Path):
    data = base()
    data["daemon"] = {"realtime_priority": 20, "cpu_affinity": [1, 0], "segment_seconds": 600}
    d = load_config(write(tmp_path, data)).daemon
    assert (d.realtime_priority, d.cpu_affinity, d.segment_seconds) == (20, (1, 0), 600.0)
    assert load_config(write(tmp_path, base())).daemon.realtime_priority == 0


@pytest.mark.parametrize(("table", "message"), [
    ({"realtime_priority": 100}, "daemon.realtime_priority: 100 is out of range 0..99"),
    ({"realtime_priority": 1.5}, "daemon.realtime_priority: must be an integer, not float 1.5"),
    ({"cpu_affinity": "1"}, "daemon.cpu_affinity: must be an array of CPU numbers, not '1'"),
    ({"cpu_affinity": [-1]}, "daemon.cpu_affinity: must be an array of CPU numbers, not [-1]"),
    ({"segment_seconds": 1}, "daemon.segment_seconds: 1 s is out of range 10..86400 s"),
    ({"realtime": 5}, "daemon.realtime: unknown key (did you mean 'realtime_priority'?)"),
])
def test_daemon_table_errors(table: dict, message: str):
    data = base()
    data["daemon"] = table
    assert message in problems_of(data)


# ---------------------------------------------------------------- [estimator] tuning


def test_estimator_tuning_keys_reach_the_estimator(tmp_path: Path):
    """docs/tuning.md's constants are config keys: each value given lands in the
    estimator that the daemon, replay and batch build (Pipeline), and the defaults are
    exactly the estimator's own."""
    from tyrewatch.estimator.core import EstimatorParams
    from tyrewatch.estimator.observer import SquareSuperTwistingObserver, SquareVariableGainSMO
    from tyrewatch.pipeline import Pipeline

    defaults = EstimatorConfig()
    params = EstimatorParams.from_config(load_config(write(tmp_path, base())))
    for name in ("method", "roll_gradient", "tyre_trail", "cornering_coefficient", "observer_k1",
                 "observer_k3", "smo_k_min", "smo_k_rel", "smo_tau", "trailer_load"):
        assert getattr(params, name) == getattr(defaults, name), name
    data = base()
    data["estimator"].update(observer_k1=4500.0, observer_k3=3.0e5, roll_gradient=0.12, tyre_trail=0.05,
                             cornering_coefficient=6.0)
    est = Pipeline(load_config(write(tmp_path, data))).estimator
    assert isinstance(est.observer, SquareSuperTwistingObserver)
    assert (est.observer.k1, est.observer.k3) == (4500.0, 3.0e5)
    assert (est.p.roll_gradient, est.p.tyre_trail, est.p.cornering_coefficient) == (0.12, 0.05, 6.0)
    data["estimator"].update(method="smo", smo_k_min=1.5e5, smo_k_rel=10, smo_tau=0.03)
    est = Pipeline(load_config(write(tmp_path, data))).estimator
    assert isinstance(est.observer, SquareVariableGainSMO)
    assert (est.observer.k_min, est.observer.k_rel, est.observer.tau) == (1.5e5, 10.0, 0.03)
    # A keyword of the caller's (the accuracy bench's peers) still wins over the file.
    assert Pipeline(load_config(write(tmp_path, data)), method="kalman").estimator.p.method == "kalman"


def test_check_config_names_the_observer_and_only_the_constants_that_were_tuned(tmp_path: Path):
    from tyrewatch.estimator.core import EstimatorParams

    data = base()
    p = check_config(write(tmp_path, data))
    assert p.returncode == 0, p.stdout + p.stderr
    weighed = "the trailer's load weighed by its bellows on each drive"
    assert f"  estimator  100 Hz, super-twisting observer, {weighed}\n" in p.stdout
    data["estimator"].update(method="smo", smo_tau=0.03, observer_k3=2.0e5)  # k3 as the default: not listed
    p = check_config(write(tmp_path, data))
    assert f"  estimator  100 Hz, smo observer, {weighed}; tuned: smo_tau 0.03 s\n" in p.stdout, p.stdout
    data["estimator"].update(trailer_load="config")
    p = check_config(write(tmp_path, data))
    assert ("  estimator  100 Hz, smo observer, the trailer's load as configured (a mismatch with the bellows"
            " is a fault); tuned: smo_tau 0.03 s\n") in p.stdout, p.stdout
    assert EstimatorParams.from_config(load_config(write(tmp_path, data))).trailer_load == "config"
    data["estimator"].update(trailer_load="weigh")
    p = check_config(write(tmp_path, data))
    assert p.returncode == 2 and "estimator.trailer_load" in p.stdout + p.stderr, p.stdout + p.stderr
