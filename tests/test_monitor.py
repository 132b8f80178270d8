"""``tyrewatch monitor``: the ``--once`` snapshot of a recording and of a live bus, its
figures against the recording, bad usage, and the full-screen view in a real terminal
(tmux): it draws the tables, keeps refreshing, and quits cleanly on q and on Ctrl-C."""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import can
import pytest

from tyrewatch import faults
from tyrewatch.cli import main
from tyrewatch.config import load_config
from tyrewatch.diag.monitor_state import MonitorState
from tyrewatch.j1939.codec import INPUT_GROUPS, database, parse_id
from tyrewatch.logs import open_log
from tyrewatch.monitor import REFRESH_HZ
from tyrewatch.pipeline import Pipeline, replay_frames

TMUX = shutil.which("tmux")


@pytest.fixture(scope="module")
def drive(simulated: Callable[..., Path]) -> Path:
    return simulated("dlc", "--duration", "6")


@pytest.fixture(scope="module")
def frames(drive: Path) -> list[can.Message]:
    return list(open_log(drive / "drive.log"))


def is_group(msg: can.Message, name: str) -> bool:
    return parse_id(msg.arbitration_id).pgn == database().group(name).pgn


def write_log(path: Path, messages: Iterable[can.Message]) -> Path:
    with can.CanutilsLogWriter(path, channel="can0") as writer:
        for msg in messages:
            writer.on_message_received(msg)
    return path


def monitor(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["monitor", *args])
    return code, out.getvalue(), err.getvalue()


def line_of(text: str, group: str) -> list[str]:
    """The cells of the inputs table's row for ``group``."""
    for line in text.splitlines():
        cells = [c.strip() for c in line.split("│")]
        if len(cells) > 2 and cells[1] == group:
            return cells[1:-1]
    raise AssertionError(f"no row for {group}")


# ------------------------------------------------------------------------------ --once


def test_once_prints_the_state_at_the_end_of_a_recording(drive: Path) -> None:
    code, out, err = monitor("--config", str(drive / "vehicle.toml"), "--replay", str(drive / "drive.log"),
                             "--once")
    assert code == 0 and err == ""
    assert "replay drive.log" in out and "3720 frames  600 cycles  state VALID  rollover NONE" in out
    assert "end of the log" in out
    for g in INPUT_GROUPS:
        line_of(out, g)
    # rate Hz and nominal: the bundled EBC3 comes five times as often as the DBC says.
    assert line_of(out, "VDC2")[1:4] == ["0x0B", "100", "100"]
    assert line_of(out, "HRW")[1:4] == ["0x0B", "50", "50"]
    assert line_of(out, "EBC3")[1:4] == ["0x0B", "50", "10"]
    assert line_of(out, "TRLR_DYN")[1:4] == ["0xA1", "100", "100"]
    for text in ("Forces kN", "Wheel loads kN", "load transfer ratio", "rollover warning: none",
                 "fifth wheel"):
        assert text in out
    assert "n/a" not in out  # valid: every estimate shown
    assert "trailer 30.0 t, CoG 5.64 m behind the king pin (the config's)" in out


def test_once_shows_the_trailer_its_bellows_weighed(drive: Path) -> None:
    """dlc's full trailer under the part-load config: weighed and adopted at ≈ 1 s
    (estimator/payload.py), and the header says so."""
    config = Path(__file__).parents[1] / "config" / "step_steer.toml"
    code, out, _ = monitor("--config", str(config), "--replay", str(drive / "drive.log"), "--once")
    assert code == 0 and "state VALID" in out
    assert "trailer 30.0 t, CoG 5.64 m behind the king pin, as its bellows weighed it" in out


def test_snapshot_figures_are_the_pipelines(drive: Path, frames: list[can.Message]) -> None:
    pipeline = Pipeline(load_config(drive / "vehicle.toml"), transmit=False)
    state = MonitorState(pipeline, "test")

    def feed() -> Iterable[can.Message]:
        for msg in frames:
            state.frame(msg)
            yield msg

    last = max(t_ns for t_ns, _ in replay_frames(feed(), pipeline))
    snap = state.snapshot(last)
    e = pipeline.estimate
    assert snap.state == "valid" and snap.cycles == 600 and snap.frames == len(frames)
    assert dict(snap.estimates) == {k: v for k, v in e.values.items()}
    hrw = next(g for g in snap.groups if g.group == "HRW")
    speed = pipeline.estimator.inputs.get("speed_front") * 3.6
    assert hrw.values[0].label == "v front" and hrw.values[0].value == pytest.approx(speed)
    assert 0 <= hrw.age_s < 0.021 and not hrw.stale and hrw.rate_hz == 50.0


def test_once_shows_a_missing_and_a_stale_input(drive: Path, frames: list[can.Message],
                                                tmp_path: Path) -> None:
    config = str(drive / "vehicle.toml")
    none = write_log(tmp_path / "no_trailer_ws.log", [m for m in frames if not is_group(m, "TRLR_WS")])
    code, out, _ = monitor("--config", config, "--replay", str(none), "--once")
    assert code == 0 and "state STARTING" in out
    assert line_of(out, "TRLR_WS")[1:5] == ["-", "0", "50", "never"]
    assert out.count("n/a") == 20 + 1  # every estimate and the trailer wheel speed
    t_stop = frames[0].timestamp + 3.0
    stops = write_log(tmp_path / "stops.log",
                      [m for m in frames if not (is_group(m, "TRLR_WS") and m.timestamp > t_stop)])
    code, out, _ = monitor("--config", config, "--replay", str(stops), "--once")
    assert code == 0 and "state DEGRADED" in out and "stale inputs: TRLR_WS" in out
    cells = line_of(out, "TRLR_WS")
    assert cells[2] == "0" and 2980 <= int(cells[4]) <= 3020  # ms since its last frame, 3 s before the end


def test_once_shows_an_input_the_plausibility_checks_find_wrong(drive: Path, frames: list[can.Message],
                                                                 tmp_path: Path) -> None:
    """A yaw rate frozen for the last 3 s: VDC2 arrives on time, so no input is stale, and
    the header names the signal the checks found wrong (as DM1 does, FMI 2)."""
    t0 = frames[0].timestamp
    frozen = write_log(tmp_path / "frozen.log", faults.stuck(frames, "VDC2", "YawRate", start=t0 + 3.0))
    config = str(drive / "vehicle.toml")
    code, out, _ = monitor("--config", config, "--replay", str(frozen), "--once")
    assert code == 0 and "state FAULT" in out
    assert "erratic inputs: VDC2.YawRate (DM1 FMI 2)" in out and "stale inputs" not in out
    code, out, _ = monitor("--config", config, "--replay", str(drive / "drive.log"), "--once")
    assert code == 0 and "erratic inputs" not in out


def test_once_with_seconds_stops_early(drive: Path) -> None:
    code, out, _ = monitor("--config", str(drive / "vehicle.toml"), "--replay", str(drive / "drive.log"),
                           "--once", "--seconds", "2")
    assert code == 0 and "201 cycles" in out and "after 2 s of the log" in out


@pytest.mark.parametrize(("args", "message"), [
    (["--replay", "x.log"], "the full-screen view needs a terminal"),
    (["--once", "--seconds", "-1"], "--seconds -1: must be more than 0"),
    (["--once", "--replay", "missing.log"], "missing.log: no such file"),
])
def test_bad_usage_exits_2(drive: Path, args: list[str], message: str) -> None:
    code, out, err = monitor("--config", str(drive / "vehicle.toml"), *args)
    assert code == 2 and out == ""
    assert err.startswith(f"tyrewatch monitor: error: {message}") and err.count("\n") == 1


def test_once_on_a_live_virtual_bus(drive: Path, frames: list[can.Message], tmp_path: Path) -> None:
    channel = f"tw-monitor-{id(tmp_path)}"
    config = tmp_path / "vehicle.toml"
    config.write_text((drive / "vehicle.toml").read_text()
                      + f'\n[bus]\ninterface = "virtual"\nchannel = "{channel}"\n')
    observer = can.Bus(interface="virtual", channel=channel)
    sender = can.Bus(interface="virtual", channel=channel)
    sent = 0
    stop = threading.Event()

    def send() -> None:
        nonlocal sent
        t0, log0 = time.monotonic(), frames[0].timestamp
        for msg in frames:
            if stop.is_set():
                return
            delay = t0 + msg.timestamp - log0 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            sender.send(can.Message(arbitration_id=msg.arbitration_id, is_extended_id=True, data=msg.data))
            sent += 1

    thread = threading.Thread(target=send, daemon=True)
    try:
        thread.start()
        code, out, err = monitor("--config", str(config), "--once", "--seconds", "1")
        stop.set()
        thread.join(5.0)
        seen = 0
        while observer.recv(0.0) is not None:
            seen += 1
    finally:
        observer.shutdown()
        sender.shutdown()
    assert code == 0 and err == ""
    assert f"live virtual {channel}" in out
    assert seen == sent  # the monitor sent nothing
    vdc2 = line_of(out, "VDC2")
    assert vdc2[1] == "0x0B" and int(vdc2[2]) > 0


# ---------------------------------------------------------------------- real terminal


class Tmux:
    """One tmux server of its own (``-L``), so nothing else's sessions are touched."""

    def __init__(self, tmp: Path) -> None:
        assert TMUX is not None, "tmux is needed for the terminal test (.ci/run installs it)"
        self.socket = f"tw-monitor-{os.getpid()}-{id(tmp)}"
        self.rc = tmp / "rc"

    def tmux(self, *args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([TMUX, "-L", self.socket, "-f", "/dev/null", *args], capture_output=True,
                              text=True, check=False, timeout=10)

    def start(self, command: list[str]) -> None:
        # COLUMNS and LINES (set under pytest) would override the pane's size for rich.
        shell = f"unset COLUMNS LINES; {shlex.join(command)}; echo $? > {shlex.quote(str(self.rc))}"
        r = self.tmux("new-session", "-d", "-s", "mon", "-x", "150", "-y", "45", shell)
        assert r.returncode == 0, r.stderr

    def screen(self) -> str:
        return self.tmux("capture-pane", "-p", "-t", "mon").stdout

    def wait_for(self, test: Callable[[str], bool], timeout: float) -> str:
        deadline = time.monotonic() + timeout
        text = ""
        while time.monotonic() < deadline:
            text = self.screen()
            if test(text):
                return text
            time.sleep(0.1)
        raise AssertionError(f"the screen never showed what was expected:\n{text}")

    def exit_status(self, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.rc.exists() and self.rc.read_text().strip():
                return int(self.rc.read_text())
            time.sleep(0.1)
        raise AssertionError(f"the monitor did not exit:\n{self.screen()}")

    def close(self) -> None:
        self.tmux("kill-server")


def elapsed(screen: str) -> float | None:
    m = re.search(r"UTC\s+([0-9.]+) s\s+\d+ frames", screen)
    return float(m.group(1)) if m else None


@pytest.mark.parametrize("key", ["q", "C-c"])
def test_full_screen_view_in_tmux(drive: Path, tmp_path: Path, key: str) -> None:
    term = Tmux(tmp_path)
    try:
        term.start([sys.executable, "-m", "tyrewatch", "monitor", "--config", str(drive / "vehicle.toml"),
                    "--replay", str(drive / "drive.log")])
        screen = term.wait_for(lambda s: (elapsed(s) or 0) > 0.3, timeout=30)
        for text in ("tyrewatch monitor", "replay drive.log", "Inputs", "TRLR_SUSP2", "Forces kN",
                     "Wheel loads kN", "rollover warning", "q or Ctrl-C quits"):
            assert text in screen
        # Real time and redrawn several times a second.
        shown = set()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.0:
            shown.add(elapsed(term.screen()))
            time.sleep(0.03)
        assert len(shown - {None}) >= 3
        assert REFRESH_HZ >= 5
        term.tmux("send-keys", "-t", "mon", key)
        assert term.exit_status(timeout=10) == 0
    finally:
        term.close()
