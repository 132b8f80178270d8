"""The MCAP log (INTERFACE.md section 5): schemas, determinism, rotation, faults and damage."""

from __future__ import annotations

import base64
import errno
import gzip
import io
import json
import math
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader, breakup_chunk

from tyrewatch import __version__
from tyrewatch.mcaplog import (
    DIAGNOSTICS_TOPIC,
    FORCES_TOPIC,
    FRAME_SCHEMA,
    FRAMES_TOPIC,
    INPUTS_TOPIC,
    STATE_NAMES,
    STATUS_TOPIC,
    EstimateLog,
    McapLog,
    ReadStats,
    frame_message,
    iter_frames,
    iter_messages,
)
from tyrewatch.names import OUTPUT_NAMES

T0 = 1_700_000_000_000_000_000
CYCLE = 10_000_000  # ns, one estimator cycle
SECOND = 1_000_000_000
META = {"config": '[bus]\nchannel = "can0"\n', "command_line": "tyrewatch run --config truck.toml",
        "start_time": "2026-12-13T10:00:00Z"}
ALL_TOPICS = {FRAMES_TOPIC, INPUTS_TOPIC, FORCES_TOPIC, STATUS_TOPIC, DIAGNOSTICS_TOPIC}
HELPERS = Path(__file__).parent / "helpers"

Expected = list[tuple[str, int, Any]]


def _null(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else v


def write_cycles(log: EstimateLog, first: int, count: int) -> Expected:
    """Log cycles ``first`` .. ``first + count - 1`` as the daemon does; returns what a reader
    must give back. Values are exact in 12 digits, so decoded JSON compares equal."""
    out: Expected = []
    for k in range(first, first + count):
        t = T0 + k * CYCLE
        for i in range(11):
            data = struct.pack("<IH2x", k, i)
            direction = "tx" if i >= 9 else "rx"
            log.frame(t, 0x18F00900 + i, True, data, direction)
            out.append((FRAMES_TOPIC, t, {"timestamp": t, "id": 0x18F00900 + i, "extended": True, "dlc": 8,
                                          "data": base64.b64encode(data).decode(), "direction": direction}))
        inputs = {"yaw_rate": k / 1024, "speed": math.nan if k % 7 == 0 else 22.5, "gear_ratio": None,
                  "engine_speed": 1200.0 + k}
        log.inputs(t, inputs)
        out.append((INPUTS_TOPIC, t, {n: _null(v) for n, v in inputs.items()}))
        forces: dict[str, float | None] = {n: (k + j / 4) * (-1) ** j for j, n in enumerate(OUTPUT_NAMES)}
        if k % 5 == 0:
            forces["fx_hitch"], forces["fy_hitch"] = math.nan, None
        state = STATE_NAMES[k % 5]
        log.forces(t, forces, state)
        out.append((FORCES_TOPIC, t, {**{n: _null(forces[n]) for n in OUTPUT_NAMES}, "state": state}))
        if k % 10 == 0:
            fields = {"state": state, "rollover": "none", "stale_inputs": 0b101,
                      "missed_deadlines": k // 10, "sequence": k // 10 % 16, "lag": 0.0015}
            log.status(t, fields)
            out.append((STATUS_TOPIC, t, {**fields, "stale": ["VDC2", "EEC1"]}))
        if k % 100 == 0:
            counters = {"frames": 11 * k, "decode_errors": 0,
                        "per_pg": {"VDC2": {"count": k, "jitter": 0.25}}}
            log.diagnostics(t, counters)
            out.append((DIAGNOSTICS_TOPIC, t, counters))
    return out


def mcap_messages(path: Path) -> Expected:
    """Messages in file order as the mcap library reads them (through the summary's index)."""
    with path.open("rb") as f:
        reader = make_reader(f)
        assert reader.get_summary() is not None
        return [(c.topic, m.log_time, json.loads(m.data))
                for _, c, m in reader.iter_messages(log_time_order=False)]


def sequences(paths: list[Path]) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for path in paths:
        with path.open("rb") as f:
            for _, c, m in make_reader(f).iter_messages(log_time_order=False):
                out.setdefault(c.topic, []).append(m.sequence)
    return out


def read_all(source: Path | io.BytesIO) -> tuple[Expected, ReadStats]:
    stats = ReadStats()
    return list(iter_messages(source, None, stats)), stats


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Expected]:
    """A closed 5.5 s log (six chunks) and what it holds."""
    path = tmp_path_factory.mktemp("drive") / "drive.mcap"
    with EstimateLog(path, metadata=META) as log:
        expected = write_cycles(log, 0, 550)
    return path, expected


# ----------------------------------------------------------------------------- content
def test_every_message_validates_against_the_schema_stored_in_the_file(drive: tuple[Path, Expected]):
    path, expected = drive
    with path.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        validators = {}
        for channel in summary.channels.values():
            assert channel.message_encoding == "json"
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "jsonschema"
            document = json.loads(schema.data)
            cls = jsonschema.validators.validator_for(document)
            cls.check_schema(document)
            validators[channel.topic] = cls(document)
        assert set(validators) == ALL_TOPICS
        seen: Counter[str] = Counter()
        for _, channel, message in reader.iter_messages(log_time_order=False):
            validators[channel.topic].validate(json.loads(message.data))
            seen[channel.topic] += 1
    assert seen == Counter(topic for topic, _, _ in expected)
    # The schemas are strict where the contract is: exactly the 21 keys, the state names.
    forces = next(body for topic, _, body in expected if topic == FORCES_TOPIC)
    assert not validators[FORCES_TOPIC].is_valid({**forces, "extra": 1.0})
    assert not validators[FORCES_TOPIC].is_valid({k: v for k, v in forces.items() if k != "fx_front"})
    assert not validators[FORCES_TOPIC].is_valid({**forces, "state": "ok"})
    assert not validators[INPUTS_TOPIC].is_valid({"yaw_rate": "fast"})
    status = next(body for topic, _, body in expected if topic == STATUS_TOPIC)
    assert not validators[STATUS_TOPIC].is_valid({**status, "rollover": "maybe"})
    assert not validators[STATUS_TOPIC].is_valid({**status, "stale": ["CAN2"]})


def test_the_mcap_library_and_our_reader_read_back_exactly_what_was_written(drive: tuple[Path, Expected]):
    path, expected = drive
    assert mcap_messages(path) == expected
    got, stats = read_all(path)
    assert got == expected
    assert stats == ReadStats(messages=len(expected))
    status = [m for m in expected if m[0] == STATUS_TOPIC]
    assert list(iter_messages(path, [STATUS_TOPIC])) == status == list(iter_messages(path, STATUS_TOPIC))
    with path.open("rb") as f:  # the linear reader, checking every chunk's CRC
        assert sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages()) == len(expected)


def test_forces_carry_exactly_the_output_names_and_state_with_non_finite_as_null(tmp_path: Path):
    path = tmp_path / "drive.mcap"
    with EstimateLog(path, metadata=META) as log:
        log.forces(T0, {"fx_front": 1.5, "not_an_output": 3.0, "fy_rear": math.inf,
                        "fz_rear_left": -math.inf, "ltr_tractor": math.nan}, "degraded")
        log.forces(T0 + CYCLE, dict.fromkeys(OUTPUT_NAMES, -2.0), 4)  # the TFE_STATUS code
        log.inputs(T0, {"yaw_rate": math.nan, "speed": 3.0, "gear_ratio": None, "ltr_info": math.inf})
    with path.open("rb") as f:
        raw = [m.data for _, _, m in make_reader(f).iter_messages(log_time_order=False)]

    def no_constants(token: str) -> None:
        raise AssertionError(f"{token} is not JSON")

    first, second, inputs = (json.loads(r, parse_constant=no_constants) for r in raw)
    assert list(first) == [*OUTPUT_NAMES, "state"] == list(second)
    assert first["fx_front"] == 1.5 and first["state"] == "degraded"
    assert all(first[n] is None for n in OUTPUT_NAMES if n != "fx_front")
    assert second == {**dict.fromkeys(OUTPUT_NAMES, -2), "state": "fault"}
    assert inputs == {"yaw_rate": None, "speed": 3, "gear_ratio": None, "ltr_info": None}


def test_metadata_record_and_header(drive: tuple[Path, Expected]):
    path, _ = drive
    with path.open("rb") as f:
        reader = make_reader(f)
        meta = [(m.name, m.metadata) for m in reader.iter_metadata()]
        assert reader.get_header().library == f"tyrewatch/{__version__}"
    assert meta == [("tyrewatch", {**META, "version": __version__, "segment": "1"})]


def test_status_codes_become_names_and_stale_groups_are_spelt_out(tmp_path: Path):
    path = tmp_path / "drive.mcap"
    with EstimateLog(path, metadata=META) as log:
        log.status(T0, {"state": 3, "rollover": 2, "stale_inputs": (1 << 9) | (1 << 6) | 1,
                        "missed_deadlines": 7, "sequence": 15, "lag": math.nan})
        log.diagnostics(T0, {"bus_load": 0.31, "nan_counter": math.nan, "per_sa": {"0xA1": 12}})
    (_, _, status), (_, _, diag) = mcap_messages(path)
    assert status == {"state": "degraded", "rollover": "warning", "stale_inputs": 577,
                      "stale": ["VDC2", "TRLR_DYN", "TRLR_SUSP2"], "missed_deadlines": 7, "sequence": 15,
                      "lag": None}
    assert diag == {"bus_load": 0.31, "nan_counter": None, "per_sa": {"0xA1": 12}}


def test_frames_are_python_can_messages_and_frame_message_is_the_plain_json(drive: tuple[Path, Expected]):
    path, expected = drive
    frames = list(iter_frames(path, ReadStats()))
    bodies = [(t, body) for topic, t, body in expected if topic == FRAMES_TOPIC]
    assert len(frames) == len(bodies)
    for msg, (t, body) in zip(frames, bodies, strict=True):
        assert round(msg.timestamp * 1e6) * 1000 == t
        assert msg.arbitration_id == body["id"] and msg.is_extended_id and msg.dlc == 8
        assert bytes(msg.data) == base64.b64decode(body["data"])
        assert msg.is_rx == (body["direction"] == "rx")
    for args in ((T0, 0x123, False, b"", "tx"), (T0 + 1, 0x18FEF100, True, bytes(range(8)), "rx")):
        t, ident, ext, data, direction = args
        plain = json.dumps({"timestamp": t, "id": ident, "extended": ext, "dlc": len(data),
                            "data": base64.b64encode(data).decode(), "direction": direction},
                           separators=(",", ":")).encode()
        assert frame_message(*args) == plain
        jsonschema.validate(json.loads(plain), FRAME_SCHEMA)


def test_the_simulators_plain_writer_reads_back_too(tmp_path: Path):
    path = tmp_path / "sim.mcap"
    with path.open("wb") as stream:
        log = McapLog(stream)
        log.metadata("tyrewatch", {"version": __version__})
        for k in range(100):
            log.write_frame(T0 + k * CYCLE, 0x18F00900, True, bytes([k]) * 8)
        log.finish()
    frames = list(iter_frames(path))
    assert [bytes(f.data) for f in frames] == [bytes([k]) * 8 for k in range(100)]


def test_message_indexes_point_at_their_messages(drive: tuple[Path, Expected]):
    path, expected = drive
    with path.open("rb") as f:
        records = list(StreamReader(f, emit_chunks=True, validate_crcs=True).records)
    entries = 0
    raw = b""
    for record in records:
        if isinstance(record, Chunk):
            raw = zstandard.ZstdDecompressor().decompress(record.data,
                                                          max_output_size=record.uncompressed_size)
        elif isinstance(record, MessageIndex):
            for log_time, offset in record.records:
                opcode, _, channel, _, t = struct.unpack_from("<BQHIQ", raw, offset)
                assert (opcode, channel, t) == (5, record.channel_id, log_time)
                entries += 1
    assert entries == len(expected)


def test_identical_calls_give_byte_identical_files(tmp_path: Path):
    def run(name: str, first: int) -> list[bytes]:
        (tmp_path / name).mkdir()
        with EstimateLog(tmp_path / name / "drive.mcap", metadata=META, segment_seconds=1.5) as log:
            write_cycles(log, first, 400)
        return [p.read_bytes() for p in log.paths]

    a, b = run("a", 0), run("b", 0)
    assert len(a) == 3 and a == b
    assert run("c", 1) != a


def test_the_chunk_index_held_for_the_summary_costs_little_memory_per_chunk(tmp_path: Path):
    """An unsegmented log holds its chunk index until it closes: one chunk per second of
    log is 3 600 an hour. Kept as ChunkIndex objects that was ≈ 1.2 kB a chunk (+3-4 MB
    per hour of replay, docs/performance.md § 3); as the summary's records it is the
    records' ≈ 100 bytes. Two logs get the same 1 000 forces() calls, one with a chunk
    per call (1.1 s apart) and one with 10 chunks (10 ms apart), so that what the calls
    themselves leave behind (the interpreter's free lists) cancels. Measured: 98 bytes a
    chunk as records, 545 as objects (with this test's one channel a chunk; the daemon
    has five). The bound, 300 bytes, leaves room for the buffer's growth steps."""
    import tracemalloc

    values = dict.fromkeys(OUTPUT_NAMES, 1.0)

    def held(name: str, step_ns: int) -> tuple[int, int]:
        with EstimateLog(tmp_path / name, metadata=META) as log:
            for k in range(50):
                log.forces(T0 + k * step_ns, values, "valid")
            tracemalloc.start()
            try:
                before = tracemalloc.take_snapshot()
                for k in range(50, 1050):
                    log.forces(T0 + k * step_ns, values, "valid")
                after = tracemalloc.take_snapshot()
            finally:
                tracemalloc.stop()
        with open(tmp_path / name, "rb") as f:
            summary = make_reader(f).get_summary()
        assert summary is not None
        return sum(s.size_diff for s in after.compare_to(before, "filename")), len(summary.chunk_indexes)

    many, n_many = held("many.mcap", 1_100_000_000)
    few, n_few = held("few.mcap", 10_000_000)
    assert n_many == 1050 and n_few <= 12
    per_chunk = (many - few) / (n_many - n_few)
    assert per_chunk < 300, f"{per_chunk:.0f} bytes held per chunk"


# ----------------------------------------------------------------------------- files
def test_rotation_makes_complete_segments_without_losing_or_repeating_a_message(tmp_path: Path):
    path = tmp_path / "drive.mcap"
    with EstimateLog(path, metadata=META, segment_seconds=2.0) as log:
        expected = write_cycles(log, 0, 700)  # 7 s: segments from 0, 2, 4 and 6 s
    assert log.paths == [tmp_path / f"drive-{n:04d}.mcap" for n in range(1, 5)]
    assert not path.exists()
    got: Expected = []
    for n, segment in enumerate(log.paths):
        with segment.open("rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            assert summary is not None and summary.statistics is not None
            meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["tyrewatch"] == {**META, "version": __version__, "segment": str(n + 1)}
        messages = mcap_messages(segment)
        assert summary.statistics.message_count == len(messages)
        assert all(T0 + 2 * n * SECOND <= t < T0 + 2 * (n + 1) * SECOND for _, t, _ in messages)
        got += messages
    assert got == expected
    # Sequence numbers run on across segments, one series per channel.
    assert all(s == list(range(len(s))) for s in sequences(log.paths).values())


def test_reopen_closes_the_segment_and_the_next_message_starts_another(tmp_path: Path):
    path = tmp_path / "drive.mcap"
    log = EstimateLog(path, metadata=META)
    first = write_cycles(log, 0, 150)
    log.reopen()
    assert log.paths == [path]  # the switch waits for the next message
    second = write_cycles(log, 150, 150)
    assert log.paths == [path, tmp_path / "drive-0002.mcap"]
    log.reopen()
    log.close()  # a reopen with nothing after it leaves no empty segment
    log.close()
    assert log.paths == [path, tmp_path / "drive-0002.mcap"]
    assert mcap_messages(path) == first and mcap_messages(log.paths[1]) == second
    assert (log.written, log.dropped, log.error) == (len(first) + len(second), 0, None)


def test_sighup_handler_can_call_reopen_directly(tmp_path: Path):
    path = tmp_path / "drive.mcap"
    log = EstimateLog(path, metadata=META)
    previous = signal.signal(signal.SIGHUP, lambda *_: log.reopen())
    try:
        expected = write_cycles(log, 0, 50)
        os.kill(os.getpid(), signal.SIGHUP)
        expected += write_cycles(log, 50, 50)
    finally:
        signal.signal(signal.SIGHUP, previous)
        log.close()
    assert len(log.paths) == 2
    assert mcap_messages(log.paths[0]) + mcap_messages(log.paths[1]) == expected


def test_data_older_than_flush_seconds_is_always_on_the_os(tmp_path: Path):
    """What a kill -9 would leave at any moment: every message flush_seconds old or older."""
    path = tmp_path / "drive.mcap"
    log = EstimateLog(path, metadata=META)  # flush_seconds = 1
    expected: Expected = []
    for k in range(400):
        expected += write_cycles(log, k, 1)
        if k % 30 == 29:
            now = T0 + k * CYCLE
            got, stats = read_all(path)
            assert got == expected[:len(got)]
            assert len(got) >= sum(1 for _, t, _ in expected if t <= now - SECOND)
            assert stats.truncated and stats.skipped_bytes == 0 and len(stats.problems) == 1
    log.close()


def test_kill_9_loses_at_most_about_a_second(tmp_path: Path):
    path = tmp_path / "drive.mcap"
    child = subprocess.Popen([sys.executable, str(HELPERS / "mcap_kill_writer.py"), str(path)],
                             stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "ready"
        time.sleep(3.0)
        kill_ns = time.time_ns()
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=10)
    assert child.returncode == -signal.SIGKILL
    got, stats = read_all(path)
    assert stats.truncated
    # flush_seconds (1 s) of log time plus the 10 ms cycle in flight; 40 ms more for the
    # child's scheduling on a shared machine.
    assert got[-1][1] >= kill_ns - SECOND - 50_000_000
    assert got[-1][1] - got[0][1] > 1.5 * SECOND
    frames = [struct.unpack("<IH2x", base64.b64decode(b["data"]))
              for topic, _, b in got if topic == FRAMES_TOPIC]
    assert frames == [(k, i) for k in range(frames[-1][0] + 1) for i in range(11)][:len(frames)]
    for topic in (INPUTS_TOPIC, FORCES_TOPIC):
        cycles = [b["cycle"] if topic == INPUTS_TOPIC else b["fx_front"] for tp, _, b in got if tp == topic]
        assert cycles == list(range(len(cycles)))


# ----------------------------------------------------------------------------- faults
class Disk:
    """A filesystem with a byte budget: like the kernel, a write that does not fit writes what
    fits and the next one fails (ENOSPC, or another errno)."""

    def __init__(self, free: int, err: int = errno.ENOSPC):
        self.free = free
        self.err = err

    def open(self, path: Path) -> io.BufferedWriter:
        return io.BufferedWriter(_BudgetFile(path, self))


class _BudgetFile(io.RawIOBase):
    def __init__(self, path: Path, disk: Disk):
        self._file = io.FileIO(path, "w")
        self._disk = disk

    def writable(self) -> bool:
        return True

    def write(self, b: Any) -> int:
        n = min(len(b), self._disk.free)
        if n == 0 and len(b):
            raise OSError(self._disk.err, os.strerror(self._disk.err))
        written = self._file.write(memoryview(b)[:n])
        self._disk.free -= written
        return written

    def close(self) -> None:
        self._file.close()
        super().close()


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EIO])
def test_a_failing_disk_stops_logging_without_raising_and_it_resumes(tmp_path: Path, err: int):
    disk = Disk(free=60_000, err=err)  # fills during the second chunk
    path = tmp_path / "drive.mcap"
    log = EstimateLog(path, metadata=META, opener=disk.open)  # retry_seconds = 5
    before = write_cycles(log, 0, 300)
    assert log.error == os.strerror(err)
    assert log.dropped > 0
    # What reached the disk before the fault reads back intact.
    got, stats = read_all(path)
    assert got and got == before[:len(got)] and stats.truncated
    before += write_cycles(log, 300, 700)  # still failing: the retries fail quietly
    assert log.error == os.strerror(err) and log.paths == [path]
    assert not (tmp_path / "drive-0002.mcap").exists()  # a failed retry leaves no stub
    disk.free = 1 << 40
    back_at = T0 + 1000 * CYCLE
    after = write_cycles(log, 1000, 600)
    assert log.error is None and log.paths == [path, tmp_path / "drive-0002.mcap"]
    log.close()
    assert log.written + log.dropped == len(before) + len(after)
    resumed = mcap_messages(log.paths[1])  # a complete file again
    assert resumed == after[len(after) - len(resumed):]
    assert resumed[0][1] <= back_at + 5 * SECOND + CYCLE
    first, _ = read_all(path)
    assert first == got  # nothing later was appended to the broken file
    assert log.written <= len(first) + len(resumed)  # salvage may read a little more


def test_a_vanished_directory_is_a_fault_until_it_is_back(tmp_path: Path):
    folder = tmp_path / "logs"
    folder.mkdir()
    log = EstimateLog(folder / "drive.mcap", metadata=META, segment_seconds=1.0, retry_seconds=2.0)
    write_cycles(log, 0, 150)  # segments 1 and 2
    shutil.rmtree(folder)
    write_cycles(log, 150, 100)  # the rotation at 2 s cannot create drive-0003.mcap
    assert log.error == os.strerror(errno.ENOENT)
    dropped = log.dropped
    assert dropped > 0
    folder.mkdir()
    after = write_cycles(log, 250, 300)  # the retry at 4 s finds the folder again
    log.close()
    assert log.error is None and log.dropped == dropped + sum(1 for _, t, _ in after if t < T0 + 4 * SECOND)
    assert [p.name for p in log.paths] == ["drive-0001.mcap", "drive-0002.mcap", "drive-0003.mcap",
                                           "drive-0004.mcap"]
    assert mcap_messages(log.paths[2]) == [m for m in after if T0 + 4 * SECOND <= m[1] < T0 + 5 * SECOND]


def test_the_constructor_raises_when_the_log_cannot_be_started(tmp_path: Path):
    with pytest.raises(FileNotFoundError):
        EstimateLog(tmp_path / "missing" / "drive.mcap", metadata=META)
    with pytest.raises(OSError, match="No space left"):
        EstimateLog(tmp_path / "drive.mcap", metadata=META, opener=Disk(free=0).open)
    assert not (tmp_path / "drive.mcap").exists()


def test_misuse_raises_but_writing_after_close_only_counts(tmp_path: Path):
    log = EstimateLog(tmp_path / "drive.mcap", metadata=META)
    with pytest.raises(ValueError):
        log.frame(T0, 1, False, b"", "sideways")
    with pytest.raises(ValueError):
        log.forces(T0, {}, "confused")
    log.close()
    log.frame(T0, 1, False, b"", "rx")
    assert (log.written, log.dropped) == (0, 1)


# ----------------------------------------------------------------------------- damage
def _layout(path: Path) -> tuple[list[int], list[tuple[int, int, int]]]:
    """Offsets of every top-level record, and (start, end, messages) of every chunk record."""
    data = path.read_bytes()
    starts, chunks = [], []
    pos = 8
    while pos < len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        starts.append(pos)
        if opcode == 0x06:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(data[pos + 9:pos + 9 + length])))
            n = sum(1 for r in breakup_chunk(chunk) if type(r).__name__ == "Message")
            chunks.append((pos, pos + 9 + length, n))
        pos += 9 + length
    starts.append(pos)  # the closing magic
    return starts, chunks


def _summary_start(data: bytes) -> int:
    return struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]


CUTS: dict[str, Callable[[list[tuple[int, int, int]], bytes], int]] = {
    "inside the magic": lambda c, data: 4,
    "inside the header": lambda c, data: 12,
    "after the metadata": lambda c, data: c[0][0],
    "mid first chunk": lambda c, data: (c[0][0] + c[0][1]) // 2,
    "inside a chunk's fields": lambda c, data: c[3][0] + 20,
    "inside a message index": lambda c, data: c[1][1] + 20,
    "at the end of a chunk": lambda c, data: c[2][1],
    "last byte of a chunk missing": lambda c, data: c[2][1] - 1,
    "inside the summary": lambda c, data: _summary_start(data) + 50,
    "inside the closing magic": lambda c, data: len(data) - 3,
}


@pytest.mark.parametrize("where", list(CUTS))
def test_a_cut_file_gives_its_complete_prefix_and_says_what_was_skipped(drive: tuple[Path, Expected],
                                                                       where: str):
    path, expected = drive
    data = path.read_bytes()
    starts, chunks = _layout(path)
    cut = CUTS[where](chunks, data)
    got, stats = read_all(io.BytesIO(data[:cut]))
    assert got == expected[:len(got)]
    assert len(got) >= sum(n for _, end, n in chunks if end <= cut)
    if cut > _summary_start(data):
        assert len(got) == len(expected)
    assert stats.messages == len(got) and stats.truncated
    boundary = max(s for s in [8, *starts] if s <= cut) if cut >= 8 else 0
    assert stats.skipped_bytes == cut - boundary
    assert stats.problems and all(p.endswith(".") for p in stats.problems)


def test_a_cut_inside_a_chunk_still_recovers_its_first_messages(drive: tuple[Path, Expected]):
    path, expected = drive
    _, chunks = _layout(path)
    start, end, n = chunks[1]
    cut = start + (end - start) * 9 // 10
    got, stats = read_all(io.BytesIO(path.read_bytes()[:cut]))
    assert chunks[0][2] < len(got) < chunks[0][2] + n
    assert got == expected[:len(got)]
    assert stats.skipped_bytes == cut - start and "recovered" in stats.problems[-1]


def _damaged(path: Path, at: int, new: bytes) -> io.BytesIO:
    data = bytearray(path.read_bytes())
    data[at:at + len(new)] = new
    return io.BytesIO(bytes(data))


DAMAGE: dict[str, Callable[[int], tuple[int, bytes]]] = {
    "a flipped byte in its data": lambda start: (start + 400, b"\x5a"),
    "a wrong record length": lambda start: (start + 1, struct.pack("<Q", 1 << 40)),
    "an unknown opcode": lambda start: (start, b"\x55"),
    "a wrong records length": lambda start: (start + 9 + 32 + 4, struct.pack("<Q", 12345)),
}


@pytest.mark.parametrize("how", list(DAMAGE))
def test_a_corrupt_chunk_is_skipped_and_reading_goes_on(drive: tuple[Path, Expected], how: str):
    path, expected = drive
    _, chunks = _layout(path)
    start, end, n = chunks[2]
    at, new = DAMAGE[how](start)
    got, stats = read_all(_damaged(path, at, new))
    before = sum(c[2] for c in chunks[:2])
    assert got == expected[:before] + expected[before + n:]
    if how == "a flipped byte in its data":
        assert stats.skipped_bytes == end - start  # the record alone; its framing was sound
    else:
        assert stats.skipped_bytes == chunks[3][0] - start  # up to the next chunk found
    assert not stats.truncated and len(stats.problems) == 1


def test_not_an_mcap_file():
    got, stats = read_all(io.BytesIO(b"candump is text, not MCAP\n"))
    assert got == [] and stats.skipped_bytes == 26 and stats.truncated
    assert "not an MCAP file" in stats.problems[0]


def test_gzip_logs_read_whole_cut_or_corrupt(drive: tuple[Path, Expected], tmp_path: Path):
    path, expected = drive
    packed = gzip.compress(path.read_bytes(), mtime=0)
    whole = tmp_path / "drive.mcap.gz"
    whole.write_bytes(packed)
    assert read_all(whole) == (expected, ReadStats(messages=len(expected)))
    assert len(list(iter_frames(whole))) == sum(1 for t, _, _ in expected if t == FRAMES_TOPIC)

    cut = tmp_path / "cut.mcap.gz"
    cut.write_bytes(packed[:len(packed) * 6 // 10])
    got, stats = read_all(cut)
    assert 0 < len(got) < len(expected) and got == expected[:len(got)]
    assert stats.truncated and any("gzip" in p for p in stats.problems)

    corrupt = tmp_path / "corrupt.mcap.gz"
    damaged = bytearray(packed)
    damaged[len(packed) // 2] ^= 0xFF
    corrupt.write_bytes(bytes(damaged))
    got, stats = read_all(corrupt)
    assert stats.problems
    it = iter(expected)
    assert all(any(m == e for e in it) for m in got)  # an ordered subsequence: nothing invented
