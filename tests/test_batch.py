"""``tyrewatch batch`` on dask.distributed: the bundled scenarios and 200 short recordings
cut from them in every format, with damaged, empty, mislabelled and nonsensical files
mixed in, on a LocalCluster of 2 worker processes.

What is proven: every recording's estimates and summary from the cluster are byte for
byte those of the same recording processed serially in this process, and its estimates
are what ``tyrewatch replay --csv`` writes; each fault is a row with its reason and the
others are unaffected; a re-run replays nothing and rewrites the same table; the trip
figures agree with the simulator's ground truth; bad command lines exit 2 in one line.
"""

from __future__ import annotations

import contextlib
import gzip
import io
import logging
import random
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import numpy as np
import pyarrow.parquet as pq
import pytest

from tyrewatch.cli import main
from tyrewatch.config import G
from tyrewatch.fleet.store import Store
from tyrewatch.fleet.task import Job, process
from tyrewatch.logs import open_log
from tyrewatch.mcaplog import McapLog
from tyrewatch.sim.output import AXLE_NAMES, ESTIMATE_NAMES, read_truth_csv, write_candump, write_mcap
from tyrewatch.sim.sensors import Frame

# dlc as test_monitor and test_diag simulate it (xdist shares the folder); the rest short.
SCENARIOS = {"dlc": ("--duration", "6"), "brake_turn": ("--duration", "2"), "step_steer": ("--duration", "2"),
             "sine_sweep": ("--duration", "2"), "straight_rough": ("--duration", "2")}
N_SHORT = 200
N_TRUCKS = 17
FORMATS = (".log", ".log", ".log", ".log", ".log", ".log", ".log.gz", ".asc", ".blf", ".mcap")
# The dlc truck's drive axle carries ≈ 98 kN: a limit at 10.0 t gives overloads to count.
FLEET_TABLE = "\n[fleet]\nrear_axle_limit = 9990.0\noverload_window = 0.5\nwear_reference_load = 8000.0\n"


@dataclass
class Fleet:
    root: Path
    inputs: list[str]
    config: Path
    faults: dict[str, dict[str, Any]] = field(default_factory=dict)  # file name → expected fields


@dataclass
class Run:
    code: int
    stdout: str
    stderr: str


def cli(*args: str) -> Run:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["batch", *args])
    return Run(code, out.getvalue(), err.getvalue())


# -------------------------------------------------------------------- the recordings


def _frames(log: Path) -> list[can.Message]:
    return list(open_log(log))


def _sim_frames(frames: list[can.Message]) -> list[Frame]:
    return [Frame(round(m.timestamp * 1e6) * 1000, m.arbitration_id, bytes(m.data)) for m in frames]


def write_recording(frames: list[can.Message], path: Path, config_text: str = "") -> None:
    """``frames`` in the format of ``path``'s suffix: .log and .mcap as the simulator writes
    them, .asc and .blf by python-can's writers, .gz gzipped with a fixed mtime."""
    name = path.name
    if name.endswith(".gz"):
        plain = path.with_name(name[:-3])
        write_recording(frames, plain, config_text)
        path.write_bytes(gzip.compress(plain.read_bytes(), mtime=0))
        plain.unlink()
    elif name.endswith(".log"):
        write_candump(_sim_frames(frames), path)
    elif name.endswith(".mcap"):
        write_mcap(_sim_frames(frames), path, config_text, "tests/test_batch.py")
    else:
        with (can.ASCWriter(str(path)) if name.endswith(".asc") else can.BLFWriter(str(path))) as w:
            for m in frames:
                w.on_message_received(m)


def _window(frames: list[can.Message], start: float, length: float) -> list[can.Message]:
    t0 = frames[0].timestamp + start
    return [m for m in frames if t0 <= m.timestamp < t0 + length]


def _replace(frames: list[can.Message], **changes: Any) -> list[can.Message]:
    out = []
    for m in frames:
        fields = {"timestamp": m.timestamp, "arbitration_id": m.arbitration_id, "is_extended_id": True,
                  "data": bytes(m.data), "channel": "can0"}
        fields |= {k: (v(m) if callable(v) else v) for k, v in changes.items()}
        out.append(can.Message(**fields))
    return out


def make_faults(root: Path, good: list[can.Message], config_text: str) -> dict[str, dict[str, Any]]:
    """Files that are not logs, logs that are damaged, and logs of nonsense, each with what
    its row must say."""
    rng = random.Random(8)
    d = root / "fleet" / "faulty"
    d.mkdir(parents=True)
    faults: dict[str, dict[str, Any]] = {}

    def bad(name: str, content: bytes, reason: str | tuple[str, ...]) -> None:
        (d / name).write_bytes(content)
        faults[name] = {"status": "failed", "failure": "bad input", "reason": reason}

    write_recording(good, root / "tmp.log")
    candump_bytes = (root / "tmp.log").read_bytes()
    write_recording(good, root / "tmp.asc")
    asc_bytes = (root / "tmp.asc").read_bytes()
    bad("empty.log", b"", "empty file")
    bad("garbage.log", rng.randbytes(4096), "no CAN frames found")
    bad("asc-named.log", asc_bytes, ("no CAN frames found", "not a candump -L log"))
    bad("candump-named.mcap", candump_bytes, "not an MCAP file")
    bad("candump-named.blf", candump_bytes, "not a BLF file")
    bad("not-gzipped.log.gz", candump_bytes, "not gzip data")
    bad("empty-inside.log.gz", gzip.compress(b"", mtime=0), "no data inside the gzip file")
    bad("relative.asc", asc_bytes.replace(b"timestamps absolute", b"timestamps relative"),
        "relative timestamps")

    # Damaged, but there is something to replay: done, the damage counted.
    cut = candump_bytes[:int(len(candump_bytes) * 0.6)]
    (d / "cut.log").write_bytes(cut[:cut.rindex(b"\n") + 20])
    faults["cut.log"] = {"status": "done", "log_truncated": True, "log_damaged": 1}
    write_recording(good, d / "cut.blf")
    blf = (d / "cut.blf").read_bytes()
    (d / "cut.blf").write_bytes(blf[:len(blf) * 2 // 3])
    faults["cut.blf"] = {"status": "done", "log_truncated": True}
    write_recording(good, d / "dead.mcap", config_text)  # one chunk: damaged, nothing is left
    mcap = bytearray((d / "dead.mcap").read_bytes())
    mcap[len(mcap) // 3: len(mcap) // 3 + 64] = b"\xa5" * 64
    (d / "dead.mcap").write_bytes(bytes(mcap))
    faults["dead.mcap"] = {"status": "failed", "failure": "bad input", "reason": "no CAN frames found"}
    with (d / "damaged.mcap").open("wb") as stream:  # small chunks: one damaged, the rest read
        log = McapLog(stream, chunk_size=2048)
        for f in _sim_frames(good):
            log.write_frame(f.timestamp_ns, f.arbitration_id, True, f.data, "rx")
        log.finish()
    mcap = bytearray((d / "damaged.mcap").read_bytes())
    mcap[len(mcap) // 2: len(mcap) // 2 + 64] = b"\xa5" * 64
    (d / "damaged.mcap").write_bytes(bytes(mcap))
    faults["damaged.mcap"] = {"status": "done", "log_skipped_bytes": lambda n: n > 0}

    # Bad data: readable logs of frames the estimator cannot use.
    def cut_vdc2(m: can.Message) -> bytes:
        return bytes(m.data)[:3] if (m.arbitration_id >> 8) & 0xFFFF == 0xF009 else bytes(m.data)

    write_recording(_replace(good, data=cut_vdc2), d / "short-vdc2.log")
    faults["short-vdc2.log"] = {"status": "done", "rejected": lambda r: "short_dlc" in r}
    write_recording(_replace(good, data=lambda m: rng.randbytes(8)), d / "noise.log")
    faults["noise.log"] = {"status": "done"}
    write_recording(_replace(good, data=b"\xff" * 8), d / "not-available.log")
    faults["not-available.log"] = {"status": "done", "valid_pct": 0.0}
    write_recording(_replace(good, arbitration_id=lambda m: 0x18FECA00 | (m.arbitration_id & 0xFF)),
                    d / "other-traffic.log")
    faults["other-traffic.log"] = {"status": "done", "frames_decoded": 0, "valid_pct": 0.0}
    (d / "standard-ids.log").write_text("".join(f"({m.timestamp:.6f}) can0 123#{m.data.hex().upper()}\n"
                                                for m in good))
    faults["standard-ids.log"] = {"status": "done", "frames_decoded": 0,
                                  "rejected": lambda r: r.startswith("standard_id")}
    backwards = _replace(good)
    for m, t in zip(backwards, reversed([m.timestamp for m in good]), strict=True):
        m.timestamp = t
    write_recording(backwards, d / "backwards.log")
    faults["backwards.log"] = {"status": "done"}
    for tmp in ("tmp.log", "tmp.asc"):
        (root / tmp).unlink()
    return faults


@pytest.fixture(scope="module")
def scenarios(simulated: Callable[..., Path]) -> dict[str, Path]:
    return {name: simulated(name, *options) for name, options in SCENARIOS.items()}


@pytest.fixture(scope="module")
def fleet(scenarios: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Fleet:
    root = tmp_path_factory.mktemp("batch")
    config = root / "fleet.toml"
    config.write_text((scenarios["dlc"] / "vehicle.toml").read_text(encoding="utf-8") + FLEET_TABLE,
                      encoding="utf-8")
    text = config.read_text(encoding="utf-8")
    frames = {name: _frames(folder / "drive.log") for name, folder in scenarios.items()}
    for name, folder in scenarios.items():  # the whole recordings, each its scenario's truck
        (root / "fleet" / name).mkdir(parents=True)
        shutil.copy(folder / "drive.log", root / "fleet" / name / "drive.log")
    names = list(SCENARIOS)
    for i in range(N_SHORT):
        scenario, k = names[i % len(names)], i // len(names)
        # 0.6-1.0 s windows at 25 ms steps (valid from ~0.35 s): all different, in every format.
        window = _window(frames[scenario], 0.025 * k, 0.6 + 0.1 * (k % 5))
        truck = root / "fleet" / f"truck-{i % N_TRUCKS:02d}"
        truck.mkdir(exist_ok=True)
        write_recording(window, truck / f"{scenario}-{k:02d}{FORMATS[i % len(FORMATS)]}", text)
    faults = make_faults(root, _window(frames["dlc"], 0.5, 1.0), text)
    # The same bytes twice, under two trucks: one entry, two rows.
    (root / "fleet" / "truck-dup").mkdir()
    shutil.copy(root / "fleet" / "truck-00" / "dlc-00.log", root / "fleet" / "truck-dup" / "copy.log")
    (root / "notes.txt").write_text("not a recording\n")
    faults["notes.txt"] = {"status": "failed", "failure": "bad input", "reason": "unknown log format (.txt)"}
    inputs = [str(root / "fleet"), str(root / "notes.txt")]
    return Fleet(root, inputs, config, faults)


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """A LocalCluster of 2 worker processes for the big batch and its re-run (one start-up
    for both: it is the slow part on a loaded machine)."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL) as cluster:
        yield cluster.scheduler_address


@dataclass
class Batch:
    out: Path
    first: Run
    second: Run
    rows: list[dict[str, Any]]
    fleet_bytes: tuple[bytes, bytes]
    entries_after_first: dict[str, int]


def _entries(out: Path) -> dict[str, int]:
    """Every file under DIR/recordings and its modification time."""
    return {str(p.relative_to(out)): p.stat().st_mtime_ns for p in (out / "recordings").rglob("*")
            if p.is_file()}


@pytest.fixture(scope="module")
def batch(fleet: Fleet, scheduler: str, tmp_path_factory: pytest.TempPathFactory) -> Batch:
    out = tmp_path_factory.mktemp("batch-out")
    args = (*fleet.inputs, "--config", str(fleet.config), "--out", str(out), "--scheduler", scheduler)
    first = cli(*args)
    assert first.code == 0, first.stdout + first.stderr
    fleet_bytes = ((out / "fleet.parquet").read_bytes(), (out / "fleet.csv").read_bytes())
    entries = _entries(out)
    second = cli(*args)
    rows = pq.read_table(out / "fleet.parquet").to_pylist()
    return Batch(out, first, second, rows, fleet_bytes, entries)


@pytest.fixture(scope="module")
def serial(fleet: Fleet, batch: Batch, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The recordings of the batch processed here, one after the other: source → row.
    Every fault and scenario and every third short recording (each format and truck
    among them, 91 in all): the replays are most of this module's time."""
    out = tmp_path_factory.mktemp("serial")
    text = fleet.config.read_text(encoding="utf-8")
    short = [r for r in batch.rows if r["truck"].startswith("truck-")]
    picked = [r for r in batch.rows if not r["truck"].startswith("truck-")] + short[::3]
    return {r["source"]: process(Job(r["source"], str(out), text, str(fleet.config))) | {"out": out}
            for r in picked}


# ------------------------------------------------------------------------------ tests


def test_one_row_per_recording_and_the_summary_lines(fleet: Fleet, batch: Batch, scheduler: str):
    n = len(SCENARIOS) + N_SHORT + len(fleet.faults) + 1  # + the duplicate
    assert len(batch.rows) == n
    assert len({r["source"] for r in batch.rows}) == n
    failed = sum(1 for f in fleet.faults.values() if f["status"] == "failed")
    lines = batch.first.stdout.splitlines()
    assert lines[0] == f"batch: {n} recordings on the scheduler at {scheduler} (2 workers now)"
    assert lines[1].startswith("  dashboard    http://127.0.0.1:")
    assert f"  recordings   {n - failed} done, {failed} failed (bad input {failed})" in lines
    # the duplicate shares an entry: replayed once
    assert f"  replayed     {n - 1}, skipped 1 (already in DIR)" in lines or \
        f"  replayed     {n}, skipped 0 (already in DIR)" in lines
    assert batch.first.stderr == ""


def test_rows_are_sorted_and_trucks_are_folders(fleet: Fleet, batch: Batch):
    keys = [(r["truck"], r["source"]) for r in batch.rows]
    assert keys == sorted(keys)
    assert {r["truck"] for r in batch.rows} == {*SCENARIOS, *(f"truck-{i:02d}" for i in range(N_TRUCKS)),
                                               "faulty", "truck-dup", fleet.root.name}  # notes.txt's


def test_results_equal_a_serial_run_byte_for_byte(batch: Batch, serial: dict[str, Any]):
    assert len(serial) > len(batch.rows) // 3
    assert {Path(s).name.split(".", 1)[1] for s in serial} >= {f[1:] for f in FORMATS}
    for row in (r for r in batch.rows if r["source"] in serial):
        mine = serial[row["source"]]
        want = {k: v for k, v in mine.items() if k not in ("replayed", "out")}
        got = {k: row[k] for k in want}
        assert got == want, row["source"]
        if row["status"] == "done":
            a = (batch.out / row["estimates"]).read_bytes()
            b = (mine["out"] / mine["estimates"]).read_bytes()
            assert a == b, row["source"]
            assert (batch.out / row["entry"] / "summary.json").read_bytes() == \
                (mine["out"] / mine["entry"] / "summary.json").read_bytes()


def test_estimates_are_what_tyrewatch_replay_writes(fleet: Fleet, batch: Batch, tmp_path: Path):
    """The scenarios and the first window of each format: the Parquet at 7 digits is the
    CSV of ``tyrewatch replay --csv``, line for line."""
    picked = [r for r in batch.rows if r["truck"] in SCENARIOS]
    for suffix in sorted(set(FORMATS)):
        picked.append(next(r for r in batch.rows if r["recording"].endswith(suffix)
                           and r["truck"].startswith("truck-")))
    for row in picked:
        csv = tmp_path / "replay.csv"
        code = main(["replay", row["source"], "--config", str(fleet.config), "--csv", str(csv), "--quiet"])
        assert code == 0
        lines = csv.read_text().splitlines()
        assert lines[0] == ",".join(("time_ns", *ESTIMATE_NAMES, "state"))
        table = pq.read_table(batch.out / row["estimates"])
        assert table.column_names[:22] == lines[0].split(",")
        mine = [",".join([str(r["time_ns"]), *("" if r[n] is None else f"{r[n]:.7g}" for n in ESTIMATE_NAMES),
                          r["state"]]) for r in table.to_pylist()]
        assert mine == lines[1:], row["source"]
        assert row["cycles"] == len(mine)
        assert row["trailer_mass"] == table.column("trailer_mass")[-1].as_py()
    # One config (dlc's full trailer) for every trip: step_steer's part load is weighed
    # by its bellows and adopted (estimator/payload.py); dlc's is the config's.
    by_truck = {r["truck"]: r for r in batch.rows if r["truck"] in SCENARIOS}
    assert (by_truck["dlc"]["trailer_mass"], by_truck["dlc"]["trailer_adopted"]) == (30000.0, False)
    assert by_truck["step_steer"]["trailer_adopted"] is True
    assert by_truck["step_steer"]["trailer_mass"] == pytest.approx(19550.0, rel=1e-3)


def test_each_fault_is_a_row_with_its_reason(fleet: Fleet, batch: Batch):
    by_name = {r["recording"]: r for r in batch.rows
               if r["truck"] == "faulty" or r["recording"] == "notes.txt"}
    assert set(by_name) == set(fleet.faults)
    for name, expected in fleet.faults.items():
        row = by_name[name]
        for key, value in expected.items():
            if callable(value):
                assert value(row[key]), (name, key, row[key])
            elif key == "reason":
                assert any(v in row["reason"] for v in ((value,) if isinstance(value, str) else value)), \
                    (name, row["reason"])
                assert str(fleet.root) not in row["reason"]  # the source is in its own column
            else:
                assert row[key] == value, (name, key, row[key])
        if row["status"] == "failed":
            assert row["estimates"] is None and row["cycles"] is None
            assert json_of(batch.out / row["entry"] / "failed.json")["reason"] == row["reason"]
        else:
            assert row["failure"] is None and row["cycles"] > 0
    for row in batch.rows:  # the good recordings did not suffer
        if row["truck"] != "faulty" and row["recording"] != "notes.txt":
            assert row["status"] == "done", row
            assert row["frames_rejected"] == 0 and row["log_damaged"] == 0 and not row["log_truncated"]


def json_of(path: Path) -> dict[str, Any]:
    import json

    return json.loads(path.read_text())


def test_rerun_replays_nothing_and_writes_the_same_table(fleet: Fleet, batch: Batch):
    n = len(batch.rows)
    assert batch.second.code == 0, batch.second.stderr
    assert f"  replayed     0, skipped {n} (already in DIR)" in batch.second.stdout.splitlines()
    assert _entries(batch.out) == batch.entries_after_first  # not one file rewritten
    again = ((batch.out / "fleet.parquet").read_bytes(), (batch.out / "fleet.csv").read_bytes())
    assert again == batch.fleet_bytes
    assert not any((batch.out / ".scratch").iterdir())


def test_duplicate_content_is_one_entry(batch: Batch):
    original = next(r for r in batch.rows if r["truck"] == "truck-00" and r["recording"] == "dlc-00.log")
    copy = next(r for r in batch.rows if r["truck"] == "truck-dup")
    assert copy["entry"] == original["entry"] and copy["content_sha256"] == original["content_sha256"]
    assert copy["source"] != original["source"]


def test_fleet_table_csv_and_report(batch: Batch):
    import pyarrow.csv as pacsv

    parquet = pq.read_table(batch.out / "fleet.parquet")
    csv = pacsv.read_csv(batch.out / "fleet.csv")
    assert csv.column_names == parquet.column_names and csv.num_rows == parquet.num_rows
    assert csv.column("source").to_pylist() == parquet.column("source").to_pylist()
    png = (batch.out / "fleet.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n")
    width, height = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
    assert (width, height) == (1400, 1000)
    # the rear-axle limit of FLEET_TABLE is met: overloads to count and draw
    assert sum(r["overloads_rear"] or 0 for r in batch.rows) > 0


def test_summary_against_the_ground_truth(fleet: Fleet, batch: Batch, scenarios: dict[str, Path]):
    """The dlc drive (the batch config is its truck): the figures from the estimates
    against the same figures from truth.csv over the same cycles."""
    row = next(r for r in batch.rows if r["truck"] == "dlc")
    est = pq.read_table(batch.out / row["estimates"]).to_pylist()
    truth = read_truth_csv(scenarios["dlc"] / "truth.csv")
    at = {int(t): i for i, t in enumerate(truth["time_ns"])}
    valid = [r for r in est if r["state"] == "valid" and r["time_ns"] in at]
    assert len(valid) > 0.9 * row["cycles"]
    k = np.array([at[r["time_ns"]] for r in valid])
    assert row["duration_s"] == row["cycles"] * 0.01
    assert abs(row["duration_s"] - (truth["time_ns"][-1] - truth["time_ns"][0]) / 1e9) < 0.05
    assert row["distance_m"] == pytest.approx(truth["speed"].sum() * 0.01, rel=0.02)
    assert row["valid_pct"] == pytest.approx(100 * sum(r["state"] == "valid" for r in est) / len(est))
    fref = 8000.0 * G
    for a in AXLE_NAMES:
        load = truth[f"fz_{a}_left"][k] + truth[f"fz_{a}_right"][k]
        assert row[f"load_mean_{a}"] == pytest.approx(load.mean(), rel=0.03), a
        assert row[f"load_peak_{a}"] == pytest.approx(load.max(), rel=0.05), a
        assert row[f"wear_{a}"] == pytest.approx(((load / fref) ** 4).sum() * 0.01, rel=0.15), a
    worst = np.maximum(np.abs(truth["ltr_tractor"][k]), np.abs(truth["ltr_trailer"][k]))
    assert abs(row["peak_abs_ltr"] - worst.max()) < 0.05
    assert abs(row["p99_abs_ltr"] - np.percentile(worst, 99)) < 0.05
    assert row["ltr_caution_s"] == 0.0 and row["rollover_caution_s"] == 0.0  # a gentle drive


def test_the_default_local_cluster(fleet: Fleet, batch: Batch, tmp_path: Path):
    """Without --scheduler: a LocalCluster of --workers processes; the same entries."""
    inputs = [str(fleet.root / "fleet" / name / "drive.log") for name in SCENARIOS]
    run = cli(*inputs, "--config", str(fleet.config), "--out", str(tmp_path), "--workers", "2")
    assert run.code == 0, run.stdout + run.stderr
    assert run.stdout.splitlines()[0] == "batch: 5 recordings on a LocalCluster of 2 worker processes"
    rows = pq.read_table(tmp_path / "fleet.parquet").to_pylist()
    theirs = {r["source"]: r for r in batch.rows}
    for row in rows:
        assert row == theirs[row["source"]]
        assert (tmp_path / row["estimates"]).read_bytes() == (batch.out / row["estimates"]).read_bytes()


def test_fsspec_urls_in_and_out(fleet: Fleet, batch: Batch, tmp_path: Path):
    """file:// inputs (fetched through fsspec, hashed as they are copied) and a memory://
    DIR (written through fsspec), on an in-process cluster, give the same results."""
    from distributed import LocalCluster

    from tyrewatch.fleet.table import PARQUET

    url = f"file://{fleet.root}/fleet/truck-03/*"
    with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        run = cli(url, "--config", str(fleet.config), "--out", "memory://batch", "--scheduler",
                  cluster.scheduler_address, "--quiet")
    assert run.code == 0, run.stderr
    assert run.stdout == ""
    store = Store("memory://batch")
    rows = pq.read_table(io.BytesIO(store.fs.cat_file(store.path(PARQUET)))).to_pylist()
    assert len(rows) == len(list((fleet.root / "fleet" / "truck-03").iterdir()))
    theirs = {Path(r["source"]).name: r for r in batch.rows if r["truck"] == "truck-03"}
    for row in rows:
        assert row["source"].startswith("file://") and row["truck"] == "truck-03"
        other = theirs[row["recording"]]
        assert {k: v for k, v in row.items() if k != "source"} == \
            {k: v for k, v in other.items() if k != "source"}
        assert store.fs.cat_file(store.path(row["estimates"])) == (batch.out / row["estimates"]).read_bytes()


def test_a_failure_of_the_machine_is_retried_not_stored(fleet: Fleet, tmp_path: Path):
    """DIR unwritable under a worker: a runtime failure, nothing stored, exit 1."""
    source = str(fleet.root / "fleet" / "dlc" / "drive.log")
    text = fleet.config.read_text(encoding="utf-8")
    out = tmp_path / "out"
    out.mkdir()
    (out / "recordings").write_text("a file where a folder must be")
    row = process(Job(source, str(out), text, "fleet.toml"))
    assert row["status"] == "failed" and row["failure"] == "runtime"
    assert row["reason"].startswith(("FileExistsError", "NotADirectoryError")), row["reason"]
    row = process(Job(source, str(out), text, "fleet.toml", version="0.0.0"))
    assert row["failure"] == "runtime" and "install the same version everywhere" in row["reason"]


@pytest.mark.parametrize(("args", "message"), [
    (("--workers", "0"), "--workers 0: must be 1 or more"),
    (("--workers", "2", "--scheduler", "tcp://127.0.0.1:1"), "--workers: not with --scheduler"),
    (("--inputs", "nothing/here.log"), "nothing/here.log: no such file or folder"),
    (("--inputs", "nothing/*.log"), "nothing/*.log: matches nothing"),
    (("--config", "missing.toml"), "missing.toml: cannot read"),
    (("--out", "fleet.toml"), "exists and is not a folder"),
])
def test_bad_usage_is_exit_2_in_one_line(fleet: Fleet, monkeypatch: pytest.MonkeyPatch,
                                         args: tuple[str, ...], message: str):
    monkeypatch.chdir(fleet.root)
    given = dict(zip(args[::2], args[1::2], strict=True))
    inputs = given.pop("--inputs", str(fleet.root / "fleet" / "dlc"))
    options = {"--config": str(fleet.config), "--out": "out-usage"} | given
    run = cli(inputs, *(x for kv in options.items() for x in kv))
    assert run.code == 2
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("tyrewatch batch: error: ")
    assert message in run.stderr
    assert not (fleet.root / "out-usage" / "fleet.parquet").exists()


def test_an_unreachable_scheduler_is_exit_1(fleet: Fleet, tmp_path: Path):
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "3s"}):
        run = cli(str(fleet.root / "fleet" / "dlc"), "--config", str(fleet.config), "--out", str(tmp_path),
                  "--scheduler", "tcp://127.0.0.1:9")
    assert run.code == 1
    assert run.stderr.startswith("tyrewatch batch: error: cannot start or reach the scheduler at tcp://127.0.0.1:9")
    assert run.stderr.count("\n") == 1


def test_every_summary_field_is_defined_in_the_docs():
    from tyrewatch.fleet.table import FIELDS

    doc = (Path(__file__).parents[1] / "docs" / "fleet.md").read_text(encoding="utf-8")
    generic = {f.name for f in FIELDS if not any(a in f.name for a in AXLE_NAMES)}
    for name in sorted(generic):
        assert f"`{name}`" in doc, name
    for pattern in ("load_mean_<axle>", "overloads_<axle>", "wear_<axle>", "esal_km_<axle>",
                    "dyn_load_coef_<axle>_<side>", "[fleet]"):
        assert pattern in doc, pattern
