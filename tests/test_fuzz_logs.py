"""Damaged, foreign and hostile log files through the readers and the commands that read them.

Every candump/ASC/BLF/MCAP file (each also gzipped) that the fuzzing makes (bits flipped,
bytes inserted, deleted, duplicated or zeroed, the file cut) must either be refused with
a one-line message naming the file (exit 2) or be read as far as it goes with what was
skipped counted; nothing raises, every frame that comes out is one a bus could carry,
and no damage makes a reader hold more than a bounded amount of memory or time.

Hypothesis runs derandomized (the same examples on every run, no example database) and
bounded, so CI is deterministic; the explicit cases below are the regressions the
fuzzing found. docs/reliability.md ("Log readers") has the figures.
"""

from __future__ import annotations

import gzip
import json
import math
import os
import struct
import subprocess
import sys
import tracemalloc
import zlib
from collections.abc import Callable
from pathlib import Path

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tyrewatch.cli import main
from tyrewatch.logs import JUMP_S, MAX_LINE, RUN_FRAMES, LogError, _implausible, open_log
from tyrewatch.mcaplog import FRAMES_TOPIC, McapLog, ReadStats, iter_frames, iter_messages

FORMATS = ("log", "asc", "blf", "mcap")
SECONDS = 0.3  # of the simulated drive in the fuzzed files: ~200 frames, 30 estimator cycles


def fuzz_settings(n: int) -> settings:
    """``n`` examples in CI; TYREWATCH_FUZZ_SCALE=k runs k times as many (a longer campaign)."""
    n *= int(os.environ.get("TYREWATCH_FUZZ_SCALE", "1"))
    return settings(max_examples=n, derandomize=True, database=None, deadline=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


# ------------------------------------------------------------------ the files


def write_formats(frames: list[can.Message], folder: Path, name: str = "drive") -> dict[str, Path]:
    """``frames`` as candump (tyrewatch's simulator writes it the same way), ASC, BLF and MCAP,
    and each gzipped."""
    folder.mkdir(parents=True, exist_ok=True)
    out = {}
    lines = []
    for m in frames:
        ident = f"{m.arbitration_id:08X}" if m.is_extended_id else f"{m.arbitration_id:03X}"
        direction = "R" if m.is_rx else "T"
        lines.append(f"({m.timestamp:.6f}) can0 {ident}#{bytes(m.data).hex().upper()} {direction}\n")
    out["log"] = folder / f"{name}.log"
    out["log"].write_text("".join(lines))
    out["asc"] = folder / f"{name}.asc"
    with can.ASCWriter(str(out["asc"])) as w:
        w.log_event("measurement start", math.floor(frames[0].timestamp))
        for m in frames:
            w.on_message_received(m)
    out["blf"] = folder / f"{name}.blf"
    with can.BLFWriter(str(out["blf"])) as w:
        for m in frames:
            w.on_message_received(m)
    out["mcap"] = folder / f"{name}.mcap"
    with out["mcap"].open("wb") as f:
        log = McapLog(f, chunk_size=4096)  # several chunks, so damage can skip one
        for m in frames:
            log.write_frame(round(m.timestamp * 1e9), m.arbitration_id, m.is_extended_id, bytes(m.data))
        log.finish()
    for fmt in FORMATS:
        gz = folder / f"{name}.{fmt}.gz"
        gz.write_bytes(gzip.compress(out[fmt].read_bytes(), mtime=0))
        out[f"{fmt}.gz"] = gz
    return out


@pytest.fixture(scope="module")
def drive(simulated: Callable[..., Path]) -> Path:
    return simulated("dlc", "--duration", "8")  # the drive tests/test_logs.py reads too


@pytest.fixture(scope="module")
def frames(drive: Path) -> list[can.Message]:
    every = list(open_log(drive / "drive.log"))
    return [m for m in every if m.timestamp < every[0].timestamp + SECONDS]


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module")
def files(frames: list[can.Message], work: Path) -> dict[str, Path]:
    return write_formats(frames, work / "base")


@pytest.fixture(scope="module")
def base_bytes(files: dict[str, Path]) -> dict[str, bytes]:
    return {k: p.read_bytes() for k, p in files.items()}


@pytest.fixture(scope="module")
def vehicle(drive: Path) -> Path:
    return drive / "vehicle.toml"


# ------------------------------------------------------------------ damage


def _at(data: bytearray, where: int) -> int:
    return where % (len(data) + 1)


OPS = st.one_of(
    st.tuples(st.just("flip"), st.integers(0, 1 << 30), st.integers(0, 7)),
    st.tuples(st.just("insert"), st.integers(0, 1 << 30), st.binary(min_size=1, max_size=64)),
    st.tuples(st.just("delete"), st.integers(0, 1 << 30), st.integers(1, 600)),
    st.tuples(st.just("duplicate"), st.integers(0, 1 << 30), st.integers(0, 1 << 30), st.integers(1, 600)),
    st.tuples(st.just("zero"), st.integers(0, 1 << 30), st.integers(1, 64)),
    st.tuples(st.just("cut"), st.integers(0, 1 << 30)),
)
DAMAGE = st.lists(OPS, min_size=1, max_size=6)


def damage(data: bytes, ops: list[tuple]) -> bytes:
    b = bytearray(data)
    for op in ops:
        if not b:
            break
        kind, where = op[0], _at(b, op[1])
        if kind == "flip":
            if where < len(b):
                b[where] ^= 1 << op[2]
        elif kind == "insert":
            b[where:where] = op[2]
        elif kind == "delete":
            del b[where:where + op[2]]
        elif kind == "duplicate":
            src = _at(b, op[2])
            b[where:where] = b[src:src + op[3]]
        elif kind == "zero":
            b[where:where + op[2]] = bytes(min(op[2], len(b) - where))
        else:
            del b[where:]
    return bytes(b)


def damaged_file(base: dict[str, bytes], folder: Path, fmt: str, ops: list[tuple], inside: bool) -> Path:
    """The ``fmt`` file damaged by ``ops``; for a .gz, ``inside``: the content is damaged and
    then compressed (a gzip stream that checks out over damaged text), else the gzip itself."""
    if fmt.endswith(".gz") and inside:
        data = gzip.compress(damage(base[fmt[:-3]], ops), mtime=0)
    else:
        data = damage(base[fmt], ops)
    path = folder / f"case.{fmt}"
    path.write_bytes(data)
    return path


def check_read(path: Path) -> list[can.Message]:
    """Read ``path`` as every command does; check what the readers promise."""
    try:
        source = open_log(path)
    except LogError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path))
        return []
    got = list(source)
    s = source.stats
    assert s.frames == len(got)
    assert "\n" not in s.describe(source.unit)
    assert all(_implausible(m) is None for m in got)
    # No jump of the log's clock without a run of frames behind it (or a short file).
    ts = [m.timestamp for m in got]
    jumps = [i for i in range(1, len(ts)) if abs(ts[i] - ts[i - 1]) > JUMP_S]
    if len(got) >= RUN_FRAMES:
        for i in jumps:
            run = 1
            while i + run < len(ts) and abs(ts[i + run] - ts[i + run - 1]) <= JUMP_S:
                run += 1
            assert run >= RUN_FRAMES, (i, ts[i - 1], ts[i])
    if not s.clean():
        assert s.problems or s.damaged or s.rejected
    return got


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def assert_outcome(command: str, code: int, err: str, ok: tuple[int, ...] = (0, 2)) -> None:
    """Exit 0 (read, with what was skipped in the summary) or 2 with one line naming why."""
    assert code in ok, (code, err)
    if code == 2:
        assert err.count("\n") == 1 and err.startswith(f"tyrewatch {command}: error: "), err
    assert "Traceback" not in err


# ------------------------------------------------------------------ fuzzing


@pytest.mark.parametrize("fmt", [*FORMATS, *(f"{f}.gz" for f in FORMATS)])
@fuzz_settings(40)
@given(ops=DAMAGE, inside=st.booleans())
def test_damaged_files_are_read_as_far_as_they_go(base_bytes, work, fmt, ops, inside):
    check_read(damaged_file(base_bytes, work, fmt, ops, inside))


@fuzz_settings(30)
@given(fmt=st.sampled_from([*FORMATS, *(f"{f}.gz" for f in FORMATS)]), ops=DAMAGE, inside=st.booleans(),
       command=st.sampled_from(["replay", "diag", "monitor"]))
def test_commands_read_damaged_files_or_refuse_them_in_one_line(base_bytes, work, vehicle, capsys, fmt, ops,
                                                                 inside, command):
    path = damaged_file(base_bytes, work, fmt, ops, inside)
    argv = {"replay": ["replay", str(path), "--config", str(vehicle)],
            "diag": ["diag", str(path), "--config", str(vehicle), "--json"],
            "monitor": ["monitor", "--config", str(vehicle), "--replay", str(path), "--once"]}[command]
    code, out, err = run_cli(argv, capsys)
    assert_outcome(command, code, err, (0, 2, 3) if command == "diag" else (0, 2))
    if command == "replay" and code == 0:
        assert "  skipped      " in out  # what was skipped, or "nothing skipped"
    if command == "diag" and code != 2:
        log = json.loads(out)["log"]
        assert log["frames"] > 0 and isinstance(log["problems"], list)


@pytest.fixture(scope="module")
def estimates(files: dict[str, Path], vehicle: Path, work: Path) -> bytes:
    out = work / "est.mcap"
    assert main(["replay", str(files["log"]), "--config", str(vehicle), "--mcap", str(out), "--quiet"]) == 0
    return out.read_bytes()


@fuzz_settings(60)
@given(ops=DAMAGE)
def test_damaged_estimate_logs_are_read_by_report_as_far_as_they_go(estimates, work, ops):
    # The reading half of `tyrewatch report` (drawing costs seconds; the CLI is run below).
    from tyrewatch.cli import UsageError
    from tyrewatch.commands.report import log_start, read_estimates

    path = work / "case-est.mcap"
    path.write_bytes(damage(estimates, ops))
    try:
        data, problems = read_estimates(path)
    except UsageError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path))
        return
    assert len(data.time_ns) > 0 and all("\n" not in p for p in problems)
    log_start(path)  # the summary of a damaged file: None or a time, never an exception


# ------------------------------------------------------------------ not a log of that kind


PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(64)


@pytest.mark.parametrize(("name", "content", "message"), [
    ("image.log", lambda f: PNG, "not a candump -L log: it is a PNG image"),
    ("image.asc", lambda f: PNG, "not an ASC log: it is a PNG image"),
    ("image.blf", lambda f: PNG, "not a BLF file (no LOGG signature): it is a PNG image"),
    ("image.mcap", lambda f: PNG, "not an MCAP file: it is a PNG image"),
    ("image.log.gz", lambda f: gzip.compress(PNG), "not a candump -L log: it is a PNG image"),
    ("image.mcap.gz", lambda f: PNG, "not gzip data: it is a PNG image"),
    ("blf.mcap", lambda f: f["blf"], "not an MCAP file: it is a BLF file (a .blf file)"),
    ("mcap.blf", lambda f: f["mcap"],
     "not a BLF file (no LOGG signature): it is an MCAP file (a .mcap file)"),
    ("blf.log", lambda f: f["blf"], "not a candump -L log: it is a BLF file (a .blf file)"),
    ("candump.asc", lambda f: f["log"], "not an ASC log: it is a candump -L log (a .log file)"),
    ("asc.log", lambda f: f["asc"], "not a candump -L log: it is a Vector ASC log (a .asc file)"),
    ("gzipped.log", lambda f: f["log.gz"], "not a candump -L log: it is gzip data (a .gz file)"),
    ("mcap.log.gz", lambda f: f["mcap.gz"], "not a candump -L log: it is an MCAP file (a .mcap file)"),
    ("empty.log", lambda f: b"", "empty file"),
    ("empty.asc", lambda f: b"", "empty file"),
    ("empty.blf", lambda f: b"", "empty file"),
    ("empty.mcap", lambda f: b"", "empty file"),
    ("empty.blf.gz", lambda f: gzip.compress(b""), "no data inside the gzip file"),
])
@pytest.mark.parametrize("command", ["replay", "diag", "report", "monitor"])
def test_wrong_format_and_empty_files_exit_2_naming_them(base_bytes, work, vehicle, capsys, name, content,
                                                         message, command):
    path = work / name
    path.write_bytes(content(base_bytes))
    argv = {"replay": ["replay", str(path), "--config", str(vehicle)],
            "diag": ["diag", str(path)],
            "report": ["report", str(path), "--out", str(work / "r.png")],
            "monitor": ["monitor", "--config", str(vehicle), "--replay", str(path), "--once"]}[command]
    code, out, err = run_cli(argv, capsys)
    assert code == 2 and err.count("\n") == 1, err
    if command == "report":
        # report reads MCAP only: anything else is "no /estimate/forces messages" with the reason.
        assert err.startswith(f"tyrewatch report: error: {path}: ")
    else:
        assert err == f"tyrewatch {command}: error: {path}: {message}\n"
    assert out == ""


# ------------------------------------------------------------------ bounded memory


def peak_reading(path: Path) -> tuple[int, list[can.Message], object]:
    tracemalloc.start()
    try:
        source = open_log(path)
        got = list(source)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak, got, source.stats


@pytest.mark.parametrize("fmt", ["log", "asc", "log.gz", "asc.gz"])
def test_a_100_mb_line_without_newline_costs_no_memory(base_bytes, frames, work, fmt):
    # A logger killed while writing garbage, or a binary file given a .log suffix.
    head = base_bytes[fmt.removesuffix(".gz")]
    line = b"7" * (100 << 20)
    data = head + line
    path = work / f"huge.{fmt}"
    if fmt.endswith(".gz"):  # 100 MB of one byte deflate to 100 kB: a small file, a huge line
        z = zlib.compressobj(wbits=31)
        path.write_bytes(z.compress(head) + z.compress(line) + z.flush())
    else:
        path.write_bytes(data)
    peak, got, stats = peak_reading(path)
    path.unlink()
    assert peak < 4 << 20, f"{peak / 2**20:.1f} MiB"
    assert len(got) == len(frames)
    assert stats.damaged == 1 and stats.skipped_bytes == len(line) and stats.truncated
    assert f"longer than {MAX_LINE} bytes" in stats.problems[0]


def test_a_gzip_bomb_is_inflated_in_bounded_pieces(work):
    # 64 MB of one byte in a 65 kB file (one line): inflated and dropped piece by piece.
    path = work / "bomb.log.gz"
    z = zlib.compressobj(9, wbits=31)
    piece = b"7" * (4 << 20)
    with path.open("wb") as f:
        f.write(z.compress(b"(1.000000) can0 123#00 R\n"))
        for _ in range(16):
            f.write(z.compress(piece))
        f.write(z.compress(b"\n(2.000000) can0 123#01 R\n") + z.flush())
    assert path.stat().st_size < 100_000
    peak, got, stats = peak_reading(path)
    path.unlink()
    assert [bytes(m.data) for m in got] == [b"\x00", b"\x01"] and peak < 4 << 20, f"{peak / 2**20:.1f} MiB"
    assert stats.damaged == 1 and stats.skipped_bytes == 16 * len(piece) + 1


def test_a_huge_mcap_record_length_is_damage_not_an_allocation(base_bytes, frames, work):
    data = bytearray(base_bytes["mcap"])
    at = 8  # after the magic: walk the records to the first chunk, and make its length 2^40
    while data[at] != 0x06:
        at += 9 + struct.unpack_from("<Q", data, at + 1)[0]
    data[at + 1:at + 9] = struct.pack("<Q", 1 << 40)
    path = work / "huge-record.mcap"
    path.write_bytes(bytes(data))
    peak, got, stats = peak_reading(path)
    # mcap's writer defines the channel in that first chunk only: the summary says it for the rest.
    assert peak < 8 << 20 and len(frames) // 2 < len(got) < len(frames) and stats.skipped_bytes > 0


# ------------------------------------------------------------------ regressions


def candump(lines: list[str], work: Path, name: str = "case.log") -> Path:
    path = work / name
    path.write_text("".join(line + "\n" for line in lines))
    return path


def test_a_flipped_timestamp_digit_costs_one_frame_not_years_of_cycles(files, work, vehicle, capsys):
    # Found by the fuzzing: "(1767225600.1…)" → "(3767225600.1…)" made replay step its 10 ms
    # grid through 63 years, and diag count load second by second through them.
    lines = files["log"].read_text().splitlines()
    lines[40] = lines[40].replace("(17", "(37", 1)
    lines[0] = lines[0].replace("(17", "(07", 1)  # and the first frame, far in the past
    lines[-1] = lines[-1].replace("(17", "(27", 1)  # and the last one
    path = candump(lines, work)
    got = check_read(path)
    source = open_log(path)
    list(source)
    assert len(got) == len(lines) - 3 and source.stats.rejected == 3
    assert any("damaged timestamps" in p for p in source.stats.problems)
    code, out, _ = run_cli(["replay", str(path), "--config", str(vehicle)], capsys)
    assert code == 0 and "3 implausible frames skipped" in out
    span = float(out.splitlines()[0].split(": ")[1].split(" s")[0])
    assert span < 2 * SECONDS  # the cycles of the drive, not of the years around it
    code, out, _ = run_cli(["diag", str(path), "--json"], capsys)
    assert code in (0, 3) and json.loads(out)["log"]["describe"].endswith("3 implausible frames skipped")


def test_a_log_whose_clock_really_jumps_keeps_both_halves(files, work):
    # A sustained jump (the logger's clock was set) is not damage: the frames after it are kept.
    lines = files["log"].read_text().splitlines()
    half = len(lines) // 2
    for i in range(half, len(lines)):
        lines[i] = lines[i].replace("(17", "(18", 1)
    got = check_read(candump(lines, work))
    assert len(got) == len(lines)


def test_frames_no_bus_can_carry_are_skipped_and_counted(work):
    lines = [f"({1767225600 + i / 100:.6f}) can0 18FEF100#0102030405060708 R" for i in range(40)]
    lines[6] = "(" + "9" * 400 + ".0) can0 18FEF100#00 R"  # a float of inf: OverflowError before
    path = candump(lines, work)
    got = check_read(path)
    source = open_log(path)
    list(source)
    assert len(got) == 39 and source.stats.rejected == 1
    assert source.stats.problems == ["1 frame skipped: timestamp inf out of range"]
    for bad in (can.Message(timestamp=1.0, arbitration_id=0x800, is_extended_id=False),
                can.Message(timestamp=1.0, arbitration_id=1 << 29),
                can.Message(timestamp=1.0, dlc=76, data=bytes(8)),  # a cut BLF object, as python-can read it
                can.Message(timestamp=1.0, is_fd=True, data=bytes(65)),
                can.Message(timestamp=-1.0), can.Message(timestamp=math.nan)):
        assert _implausible(bad) is not None, bad
    asc = work / "case.asc"
    asc.write_text("date Thu Jan 1 00:00:00.000 2026\nbase hex  timestamps absolute\n"
                   "Begin Triggerblock Thu Jan 1 00:00:00.000 2026\n"
                   "   0.001000 1  18FEF100x       Rx   d 1 00\n"
                   "   0.002000 1  1FFFFFFFFFFFFFFFFFFFFx       Rx   d 1 00\n"
                   "End TriggerBlock\n")
    source = open_log(asc)
    assert len(list(source)) == 1 and source.stats.rejected == 1


def test_duplicated_frames_do_not_divide_diag_by_zero(files, work, capsys):
    # Found by the fuzzing: a log with every line twice (the same instant) made the median
    # period 0 and diag's rate check divide by it.
    lines = files["log"].read_text().splitlines()
    path = candump([line for line in lines for _ in range(2)], work)
    code, _, err = run_cli(["diag", str(path)], capsys)
    assert code in (0, 3) and err == ""


def blf_objects(path: Path) -> tuple[bytes, bytearray]:
    """(file header, the objects of its containers uncompressed) of a python-can BLF."""
    data = path.read_bytes()
    header, pos, objects = data[:144], 144, bytearray()
    while pos + 16 <= len(data):
        size = struct.unpack_from("<L", data, pos + 8)[0]
        method = struct.unpack_from("<H", data, pos + 16)[0]
        payload = data[pos + 32:pos + size]
        objects += zlib.decompress(payload) if method == 2 else payload
        pos += size + size % 4
    return header, objects


def blf_with(header: bytes, objects: bytes) -> bytes:
    """One uncompressed log container holding ``objects``."""
    from can.io import blf

    size = blf.OBJ_HEADER_BASE_STRUCT.size + blf.LOG_CONTAINER_STRUCT.size + len(objects)
    return (header + blf.OBJ_HEADER_BASE_STRUCT.pack(b"LOBJ", 16, 1, size, blf.LOG_CONTAINER)
            + blf.LOG_CONTAINER_STRUCT.pack(blf.NO_COMPRESSION, len(objects)) + objects + bytes(size % 4))


@pytest.mark.parametrize("size", [0, 1 << 31])
def test_a_blf_object_of_size_0_or_2_gb_neither_hangs_nor_grows(files, work, size):
    # Found reading python-can's BLFReader: an object of size 0 makes it parse the same
    # place for ever (no frame, no read); a huge size makes it join every later container.
    header, objects = blf_objects(files["blf"])
    second = objects.index(b"LOBJ", 1)
    objects[second + 8:second + 12] = struct.pack("<L", size)
    path = work / "case.blf"
    path.write_bytes(blf_with(header, bytes(objects)))
    got = check_read(path)
    source = open_log(path)
    list(source)
    assert source.stats.damaged == 1 and len(got) < 5
    assert f"an object of size {size}" in source.stats.problems[0]


def test_a_blf_header_size_field_that_swallows_the_file_is_read_as_the_usual_one(files, work):
    data = bytearray(files["blf"].read_bytes())
    data[4:8] = struct.pack("<L", 1 << 30)
    path = work / "case.blf"
    path.write_bytes(bytes(data))
    got = check_read(path)
    assert len(got) == len(list(open_log(files["blf"])))


def test_an_mcap_message_nested_100000_deep_is_skipped_not_a_recursion_error(work):
    path = work / "deep.mcap"
    with path.open("wb") as f:
        log = McapLog(f)
        log.write(FRAMES_TOPIC, {"title": "x"}, 1, b"[" * 100_000 + b"]" * 100_000)
        log.write_frame(2, 0x123, False, b"\x01")
        big = b'{"timestamp":%d,"id":1,"extended":false,"dlc":0,"data":"","direction":"rx"}' % (10**400)
        log.write(FRAMES_TOPIC, {"title": "x"}, 3, big)
        log.finish()
    stats = ReadStats()
    assert [m.arbitration_id for m in iter_frames(path, stats)] == [0x123]
    assert len(list(iter_messages(path))) == 2
    assert any("not valid JSON" in p for p in stats.problems)
    assert any("not valid frames" in p for p in stats.problems)


# ------------------------------------------------------------------ as a user runs it


@pytest.mark.parametrize(("command", "fmt"), [("replay", "blf"), ("diag", "log.gz"), ("monitor", "mcap")])
def test_console_script_prints_no_traceback(base_bytes, work, vehicle, command, fmt):
    # Damaged in three places, and (for replay) a PNG beside it: through the real console script.
    ops = [("flip", 500, 3), ("delete", 1500, 300), ("cut", 4000)]
    path = damaged_file(base_bytes, work, fmt, ops, False)
    argv = {"replay": ["replay", str(path), "--config", str(vehicle)],
            "diag": ["diag", str(path)],
            "monitor": ["monitor", "--config", str(vehicle), "--replay", str(path), "--once"]}[command]
    p = subprocess.run([sys.executable, "-m", "tyrewatch", *argv], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode in (0, 2, 3), p.stderr
    assert "Traceback" not in p.stderr
    if command == "replay":
        image = work / "image.log"
        image.write_bytes(PNG)
        p = subprocess.run([sys.executable, "-m", "tyrewatch", "replay", str(image), "--config",
                            str(vehicle)], capture_output=True, text=True, timeout=120)
        assert p.returncode == 2
        assert p.stderr == f"tyrewatch replay: error: {image}: not a candump -L log: it is a PNG image\n"
