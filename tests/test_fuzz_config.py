"""Random and adversarial configuration files: every problem reported, exit 2, nothing starts.

Hypothesis (derandomized, bounded, no example database) breaks the bundled dlc.toml
truck in several places at once (wrong types, NaN and infinities, negative and huge
numbers, unknown keys with any characters, missing keys, tables that are not tables)
and checks that each break is reported under its key in the same run; it also feeds
random bytes and damaged text. The explicit cases are the regressions it found and the
adversarial files no generator writes by chance (nesting thousands deep, 5000-digit
integers, duplicate keys, bytes that are not UTF-8, FIFOs). docs/reliability.md
("Configuration") has the figures.
"""

from __future__ import annotations

import copy
import datetime
import json
import math
import os
import re
import signal
import threading
import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tyrewatch import config as config_module
from tyrewatch.cli import main
from tyrewatch.config import (
    AXLE_LIMITS,
    MAX_CONFIG_BYTES,
    TRACTOR_LIMITS,
    TRAILER_LIMITS,
    ConfigError,
    ConfigFileError,
    load_config,
    parse_config,
)

ROOT = Path(__file__).parents[1]
BASE = tomllib.loads((ROOT / "config" / "dlc.toml").read_text(encoding="utf-8"))


def fuzz_settings(n: int) -> settings:
    """``n`` examples in CI; TYREWATCH_FUZZ_SCALE=k runs k times as many (a longer campaign)."""
    n *= int(os.environ.get("TYREWATCH_FUZZ_SCALE", "1"))
    return settings(max_examples=n, derandomize=True, database=None, deadline=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


# ------------------------------------------------------------------ writing TOML


def _string(s: str) -> str:
    # JSON string escapes are TOML basic-string escapes; TOML also wants DEL escaped.
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _string(k)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, datetime.date | datetime.time):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(data: dict[str, Any]) -> str:
    lines = []
    for k, v in data.items():  # plain keys (and tables that were turned into values) first
        if not isinstance(v, dict) and not (k == "axle" and isinstance(v, list)
                                            and all(isinstance(t, dict) for t in v) and v):
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{_key(k)}]"] + [f"{_key(kk)} = {_value(vv)}" for kk, vv in v.items()]
    axles = data.get("axle")
    if isinstance(axles, list) and axles and all(isinstance(t, dict) for t in axles):
        for table in axles:
            lines += ["", "[[axle]]"] + [f"{_key(kk)} = {_value(vv)}" for kk, vv in table.items()]
    return "\n".join(lines) + "\n"


def base() -> dict[str, Any]:
    data = copy.deepcopy(BASE)
    data["bus"] = {"interface": "virtual", "channel": "vcan0", "bitrate": 250000, "transmit": False}
    return data


def test_the_base_is_valid_and_round_trips():
    assert tomllib.loads(to_toml(base())) == base()
    parse_config(to_toml(base()))


# ------------------------------------------------------------------ breaking it

NOT_A_NUMBER = st.one_of(
    st.text(max_size=20), st.booleans(), st.lists(st.integers(0, 9), max_size=3),
    st.dictionaries(st.sampled_from(["a", "b"]), st.integers(0, 9), max_size=2),
    st.dates(), st.times())
NEVER_IN_RANGE = st.sampled_from([math.nan, math.inf, -math.inf, 10**400, -(10**400), 1e308, -1e308,
                                  1e9, -1e9, 10**30])
BAD_NUMBER = st.one_of(NOT_A_NUMBER, NEVER_IN_RANGE)
# Keys no table knows: anything, escape sequences and dots included (quoted in the file).
KNOWN_KEYS = {f.name for name, cls in vars(config_module).items()
              if name.endswith("Config") and name != "Config" and isinstance(cls, type) for f in fields(cls)}
UNKNOWN_KEY = st.text(st.characters(exclude_categories=("Cs",)), min_size=1, max_size=12).filter(
    lambda k: k not in KNOWN_KEYS)
VEHICLE_TABLES = {"tractor": TRACTOR_LIMITS, "trailer": TRAILER_LIMITS}
OPTIONAL_TABLES = ("bus", "estimator", "daemon", "fleet")


@st.composite
def breaks(draw: st.DrawFn) -> tuple[dict[str, Any], list[tuple[str, str]]]:
    """(the broken config, the (key, what) of each break): 1 to 6 breaks in distinct places."""
    data = base()
    expected: list[tuple[str, str]] = []
    used: set[str] = set()
    n_axles = len(data["axle"])
    for _ in range(draw(st.integers(1, 6))):
        kind = draw(st.sampled_from(["number", "number", "unknown", "missing", "axle", "bus", "table",
                                     "vector"]))
        if kind in ("number", "missing", "vector"):
            table = draw(st.sampled_from(sorted(VEHICLE_TABLES)))
            numbers = sorted(VEHICLE_TABLES[table])
            name = "sensor_position" if kind == "vector" else draw(st.sampled_from(numbers))
            key = f"{table}.{name}"
            if key in used or table in used or not isinstance(data[table], dict):
                continue
            if kind == "missing":
                del data[table][name]
            elif kind == "vector":
                data[table][name] = draw(st.one_of(
                    NOT_A_NUMBER.filter(lambda v: not (isinstance(v, list) and len(v) == 3)),
                    st.lists(NEVER_IN_RANGE, min_size=3, max_size=3)))
            else:
                data[table][name] = draw(BAD_NUMBER)
        elif kind == "axle":
            i = draw(st.integers(0, n_axles - 1))
            name = draw(st.sampled_from(sorted(AXLE_LIMITS)))
            key = f"axle[{i + 1}].{name}"
            if key in used:
                continue
            data["axle"][i][name] = draw(BAD_NUMBER)
        elif kind == "unknown":
            table = draw(st.sampled_from(["tractor", "trailer", "bus", "estimator", "daemon", "fleet"]))
            name = draw(UNKNOWN_KEY)
            key = f"{table}.{config_module._key_text(name)}"
            if table in used or not isinstance(data.setdefault(table, {}), dict) or name in data[table]:
                continue
            data[table][name] = draw(st.one_of(st.integers(), st.text(max_size=5), st.booleans()))
        elif kind == "bus":
            name, value = draw(st.sampled_from([
                ("bitrate", 123), ("bitrate", -1), ("bitrate", 10**40), ("bitrate", "fast"),
                ("transmit", "yes"), ("transmit", 1), ("interface", "nosuchcan"), ("interface", 3),
                ("channel", ""), ("channel", "can0\x1b[2J"), ("channel", -1), ("channel", True),
                ("preferred_address", 254), ("preferred_address", math.nan), ("name_identity", 2**21),
            ]))
            key = f"bus.{name}"
            if key in used or "bus" in used:
                continue
            data["bus"][name] = value
        else:  # a table that is not a table
            table = draw(st.sampled_from([*OPTIONAL_TABLES, "tractor", "trailer"]))
            key = table
            if table in used or any(u.startswith(f"{table}.") for u in used):
                continue
            data[table] = draw(st.one_of(st.integers(), st.text(max_size=5),
                                         st.lists(st.integers(), max_size=2)))
        used.add(key)
        expected.append((key, kind))
    return data, expected


@fuzz_settings(150)
@given(broken=breaks())
def test_every_break_is_reported_under_its_key_in_one_run(broken):
    data, expected = broken
    text = to_toml(data)
    with pytest.raises(ConfigError) as info:
        parse_config(text, "x.toml")
    problems = info.value.problems
    keys = [p.key for p in problems]
    for key, kind in expected:
        # A cross-check may name a neighbour too; the break itself must be there by its key.
        assert any(k == key or k.startswith(key + "[") for k in keys), (key, kind, [str(p) for p in problems])
    for p in problems:
        assert p.message and "\n" not in str(p) and str(p).isprintable(), str(p)
    assert len(info.value.lines()) == len(problems)


@fuzz_settings(150)
@given(raw=st.one_of(st.binary(max_size=300),
                     st.text(max_size=300).map(lambda s: s.encode("utf-8", "surrogatepass"))))
def test_random_bytes_are_problems_not_exceptions(tmp_path_factory, raw):
    path = tmp_path_factory.getbasetemp() / "random.toml"
    path.write_bytes(raw)
    try:
        load_config(path)
    except ConfigError as exc:
        assert exc.problems and all(str(p).isprintable() for p in exc.problems)


BASE_TEXT = (ROOT / "config" / "dlc.toml").read_bytes()


@fuzz_settings(150)
@given(edits=st.lists(st.tuples(st.integers(0, len(BASE_TEXT)), st.integers(0, 40),
                                st.binary(max_size=12)), min_size=1, max_size=5))
def test_damaged_config_text_is_problems_not_exceptions(tmp_path_factory, edits):
    data = bytearray(BASE_TEXT)
    for at, remove, insert in edits:
        data[at:at + remove] = insert
    path = tmp_path_factory.getbasetemp() / "damaged.toml"
    path.write_bytes(bytes(data))
    try:
        load_config(path)
    except ConfigError as exc:
        assert exc.problems and all("\n" not in str(p) and str(p).isprintable() for p in exc.problems)


# ------------------------------------------------------------------ adversarial files

VALID = to_toml(base())


def problems(text: str | bytes, tmp_path: Path) -> list[str]:
    path = tmp_path / "case.toml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8"))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    return [str(p) for p in info.value.problems]


def test_huge_numbers_are_out_of_range_not_overflow_errors(tmp_path):
    # Found by the fuzzing: float(10**400) raised OverflowError out of the checks.
    text = VALID.replace("mass = 8000.0", "mass = 1" + "0" * 400, 1)
    text += "\n[daemon]\nsegment_seconds = " + "9" * 400 + "\n"
    got = sorted(problems(text, tmp_path))
    assert len(got) == 2 and all(p.endswith("is too large for a number") for p in got)
    assert got[0].startswith("daemon.segment_seconds: 999") and got[1].startswith("tractor.mass: 100000")


def test_an_integer_of_5000_digits_is_a_problem(tmp_path):
    # tomllib raises ValueError (Python's int-to-str limit), not TOMLDecodeError.
    got = problems(VALID.replace("mass = 8000.0", "mass = 1" + "0" * 5000, 1), tmp_path)
    assert got == ["an integer of more than 4300 digits"]


@pytest.mark.parametrize("value", ["[" * 5000 + "]" * 5000, "{a = " * 3000 + "1" + "}" * 3000])
def test_nesting_thousands_deep_is_a_problem(tmp_path, value):
    assert problems(f"deep = {value}\n" + VALID, tmp_path) == ["arrays or inline tables nested too deeply"]


def test_every_syntax_error_is_reported_not_only_the_first(tmp_path):
    text = VALID.replace("mass = 8000.0", "mass = = 8000.0", 1)
    text = text.replace("hitch_to_cog = ", "hitch_to_cog == ", 1)
    text += "\n[bus]\nbitrate = 500000\n"  # [bus] twice
    got = problems(text, tmp_path)
    assert len(got) == 3 and all(p.startswith("TOML syntax error at line ") for p in got), got
    assert "Cannot declare ('bus',) twice" in got[2]


def test_duplicate_keys_are_syntax_errors_each(tmp_path):
    text = VALID.replace("mass = 8000.0", "mass = 8000.0\nmass = 9000.0", 1)
    text = text.replace("cog_height = ", "cog_height = 1.0\ncog_height = ", 1)
    got = problems(text, tmp_path)
    assert len(got) == 2 and all("Cannot overwrite a value" in p for p in got), got


def test_a_broken_table_header_is_one_error_not_a_cascade(tmp_path):
    got = problems(VALID.replace("[trailer]", "[trailer", 1), tmp_path)
    assert len(got) == 1 and "table declaration" in got[0]


def test_bytes_that_are_not_utf8_are_reported_with_every_other_problem(tmp_path):
    text = VALID.encode().replace(b"mass = 8000.0", b"mass = -1.0 # kg \xb2 \xff", 1)
    got = problems(text, tmp_path)
    line = VALID.splitlines().index("mass = 8000.0") + 1
    assert got[0] == f"not UTF-8 text: byte 0xB2 at line {line}, column 18"
    assert got[1] == f"not UTF-8 text: byte 0xFF at line {line}, column 20"
    assert got[2] == "tractor.mass: -1 kg is out of range 3000..25000 kg"


def test_keys_with_terminal_escapes_are_printed_quoted(tmp_path):
    got = problems(VALID + '\n[estimator]\n"\\u001b[2J\\u0007" = 1\n', tmp_path)
    assert got == ['estimator."\\u001b[2J\\u0007": unknown key']


@pytest.mark.parametrize(("edit", "expected"), [
    (lambda d: d.update(bus={}, estimator={}, daemon={}, fleet={}), None),  # empty tables: defaults
    (lambda d: d.update(tractor={}), "tractor.mass: missing (required)"),
    (lambda d: d["tractor"].update(mass={"value": 8000.0}), "tractor.mass: must be a number, not table"),
    (lambda d: d.update(tractor=[d["tractor"]]), "tractor: must be a table, not array"),
    (lambda d: d.update(axle=d["axle"][0]), "axle: must be an array of tables ([[axle]]), not table"),
    (lambda d: d.update(axle=[]), "axle: empty: one [[axle]] table per axle is required"),  # was accepted
    (lambda d: d["bus"].update(bus={"bitrate": 500000}), "bus.bus: unknown key"),
    (lambda d: d.update(Tractor={}), "Tractor: unknown table (did you mean 'tractor'?)"),
    (lambda d: d["trailer"].update(mass=-30000.0), "trailer.mass: -30000 kg is out of range 2000..60000 kg"),
    (lambda d: d["axle"][0].update(mass=-700.0), "axle[1].mass: -700 kg is out of range 50..2500 kg"),
    (lambda d: d["tractor"].update(cog_height=math.nan), "tractor.cog_height: nan is not a finite number"),
    (lambda d: d["tractor"].update(cog_height=-math.inf), "tractor.cog_height: -inf is not a finite number"),
    (lambda d: d["bus"].update(channel="../../etc/passwd\x07"),
     "bus.channel: must be a channel name (or number), not '../../etc/passwd\\x07'"),
])
def test_adversarial_structure(tmp_path, edit, expected):
    data = base()
    edit(data)
    if expected is None:
        path = tmp_path / "case.toml"
        path.write_text(to_toml(data))
        load_config(path)
    else:
        got = problems(to_toml(data), tmp_path)
        assert any(p.startswith(expected) for p in got), got


def test_a_file_larger_than_a_config_is_not_read_whole(tmp_path):
    path = tmp_path / "big.toml"
    path.write_bytes(VALID.encode() + b"#" * MAX_CONFIG_BYTES)
    with pytest.raises(ConfigFileError, match="larger than 1024 KiB: not a config file"):
        load_config(path)
    with pytest.raises(ConfigFileError, match="larger than"):
        load_config("/dev/zero")  # endless: read up to the bound, then refused


def test_a_fifo_without_a_writer_does_not_hang_and_a_folder_cannot_be_read(tmp_path):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    result: list[BaseException] = []

    def load() -> None:
        try:
            load_config(fifo)
        except ConfigError as exc:
            result.append(exc)

    t = threading.Thread(target=load, daemon=True)
    t.start()
    t.join(10)
    assert not t.is_alive() and result  # read as empty: the vehicle tables are missing
    with pytest.raises(ConfigFileError, match="cannot read: Is a directory"):
        load_config(tmp_path)


# ------------------------------------------------------------------ the commands


@pytest.fixture
def broken(tmp_path: Path) -> tuple[Path, int]:
    data = base()
    data["tractor"]["mass"] = -8000.0
    data["trailer"]["cog_height"] = math.nan
    data["axle"][2]["track"] = "wide"
    data["fleet"] = {"wear_reference_load": -1.0}
    data["bus"]["bitrate"] = 123
    data["tractor"]["paint"] = "blue"
    path = tmp_path / "broken.toml"
    path.write_text(to_toml(data))
    return path, 6


def test_check_config_lists_every_problem_and_exits_2(broken, capsys):
    path, n = broken
    assert main(["check-config", str(path)]) == 2
    out, err = capsys.readouterr()
    keys = [line.split(": ")[1] for line in out.splitlines()]
    assert sorted(keys) == sorted(["tractor.mass", "trailer.cog_height", "axle[3].track",
                                   "fleet.wear_reference_load", "bus.bitrate", "tractor.paint"])
    assert err == f"tyrewatch check-config: error: {path}: {n} problems\n"


@pytest.fixture
def no_start(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """What tried to start: the daemon, a bus, an estimate log."""
    import can

    from tyrewatch import mcaplog
    from tyrewatch.daemon import node

    started: list[str] = []

    def refuse(what: str) -> Any:
        def f(*_: Any, **__: Any) -> Any:
            started.append(what)
            raise AssertionError(f"{what} started with a bad config")
        return f

    monkeypatch.setattr(node, "Daemon", refuse("the daemon"))
    monkeypatch.setattr(can, "Bus", refuse("a bus"))
    monkeypatch.setattr(mcaplog, "EstimateLog", refuse("an estimate log"))
    handlers = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)}
    yield started
    for s, h in handlers.items():  # `run` takes the signals before it reads the config
        signal.signal(s, h)


@pytest.mark.parametrize("command", ["run", "replay", "replay-to-bus", "diag", "monitor"])
def test_nothing_starts_with_a_bad_config(broken, tmp_path, capsys, no_start, command):
    path, n = broken
    log = tmp_path / "drive.log"
    log.write_text("(1767225600.000000) can0 0CF00400#FF8D8DF625FFFFFF R\n")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    argv = {"run": ["run", "--config", str(path), "--mcap", str(out_dir)],
            "replay": ["replay", str(log), "--config", str(path), "--mcap", str(out_dir / "e.mcap"),
                       "--csv", str(out_dir / "e.csv")],
            "replay-to-bus": ["replay", str(log), "--config", str(path), "--to-bus"],
            "diag": ["diag", "--config", str(path)],
            "monitor": ["monitor", "--config", str(path), "--once"]}[command]
    assert main(argv) == 2
    out, err = capsys.readouterr()
    name = argv[0]
    assert err.startswith(f"tyrewatch {name}: error: {path}: ") and err.count("\n") == 1
    # The one line names the first problem and how many more there are (check-config lists them).
    assert err.endswith(f"(and {n - 1} more: tyrewatch check-config {path} lists them)\n")
    assert out == "" and no_start == [] and list(out_dir.iterdir()) == []
