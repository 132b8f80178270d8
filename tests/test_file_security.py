"""Files: what tyrewatch creates is mode 0640 or stricter whatever the umask, the config is
only ever opened read-only, no shell, eval, exec or pickle in the package, and a path
taken from the config stays inside the state directory (docs/reliability.md, Security)."""

from __future__ import annotations

import ast
import builtins
import io
import os
import signal
import stat
import subprocess
import sys
import time
import tokenize
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import fields
from pathlib import Path
from typing import Any

import pytest

from tyrewatch import config as config_module
from tyrewatch.cli import main
from tyrewatch.config import confined_path, load_config, state_directory
from tyrewatch.mcaplog import FILE_MODE, EstimateLog, create_private

ROOT = Path(__file__).parents[1]
SRC = ROOT / "src" / "tyrewatch"
VEHICLE = ROOT / "config" / "dlc.toml"


@contextmanager
def umask(mask: int) -> Iterator[None]:
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def frames_log(path: Path, seconds: float = 0.3) -> Path:
    """A short candump log of the inputs the estimator needs (a few groups at 100 Hz)."""
    lines = []
    for i in range(round(seconds * 100)):
        t = 1767225600 + i / 100
        lines += [f"({t:.6f}) can0 18F0090B#FF7D7D7D7D7D7D7D R",
                  f"({t + 0.001:.6f}) can0 0CF00400#FF8D8DF625FFFFFF R",
                  f"({t + 0.002:.6f}) can0 18FE6E0B#007D007D007D007D R"]
    path.write_text("\n".join(lines) + "\n")
    return path


# ------------------------------------------------------------------ modes


@pytest.mark.parametrize(("mask", "expected"), [(0o000, 0o640), (0o022, 0o640), (0o077, 0o600)])
def test_estimate_log_segments_are_0640_or_stricter_whatever_the_umask(tmp_path, mask, expected):
    with umask(mask):
        log = EstimateLog(tmp_path / "est.mcap", metadata={}, segment_seconds=10.0)
        for i in range(3):
            log.forces(i * 15_000_000_000, {}, "starting")  # a new segment every 10 s of log time
        log.close()
    assert len(log.paths) == 3
    assert [mode(p) for p in log.paths] == [expected] * 3


def test_an_existing_file_is_narrowed_not_left_world_readable(tmp_path):
    path = tmp_path / "old.mcap"
    path.write_bytes(b"old")
    path.chmod(0o666)
    with umask(0), create_private(path) as f:
        f.write(b"new")
    assert mode(path) == FILE_MODE and path.read_bytes() == b"new"
    path.chmod(0o600)  # already stricter: stays so
    with create_private(path):
        pass
    assert mode(path) == 0o600


def test_create_private_leaves_a_terminal_or_pipe_alone(tmp_path):
    r, w = os.pipe()
    try:
        before = stat.S_IMODE(os.fstat(w).st_mode)
        with create_private(Path(f"/proc/self/fd/{w}")) as f:
            f.write(b"x")
        assert stat.S_IMODE(os.fstat(r).st_mode) == before
    finally:
        os.close(r)
        os.close(w)


def test_replay_outputs_are_0640_whatever_the_umask(tmp_path, capsys):
    log = frames_log(tmp_path / "drive.log")
    with umask(0):
        code = main(["replay", str(log), "--config", str(VEHICLE), "--mcap", str(tmp_path / "e.mcap"),
                     "--csv", str(tmp_path / "e.csv"), "--quiet"])
    assert code == 0, capsys.readouterr().err
    assert mode(tmp_path / "e.mcap") == FILE_MODE and mode(tmp_path / "e.csv") == FILE_MODE
    with umask(0):
        code = main(["report", str(tmp_path / "e.mcap"), "--out", str(tmp_path / "r.png")])
    assert code == 0, capsys.readouterr().err
    figures = sorted(tmp_path.glob("r*.png"))
    assert len(figures) >= 2 and {f.name: mode(f) for f in figures} == {f.name: FILE_MODE for f in figures}
    assert figures[0].read_bytes().startswith(b"\x89PNG")


def test_simulated_recordings_are_0640_whatever_the_umask(tmp_path, capsys):
    # drive.log, drive.mcap and truth.csv are recordings like the daemon's; the config
    # beside them is the user's to share.
    with umask(0):
        code = main(["simulate", "dlc", "--duration", "1", "--out", str(tmp_path / "sim"), "--quiet"])
    assert code == 0, capsys.readouterr().err
    for name in ("drive.log", "drive.mcap", "truth.csv"):
        assert mode(tmp_path / "sim" / name) == FILE_MODE, name
    assert (tmp_path / "sim" / "drive.log").read_text().startswith("(")  # still candump -L text


def test_batch_outputs_are_0640_whatever_the_umask(tmp_path, capsys):
    """fleet.parquet/csv/png and each recording's estimates and summary: pyarrow and
    matplotlib create files 0666 & ~umask, so the store narrows them before the rename."""
    logs = tmp_path / "logs"
    logs.mkdir()
    frames_log(logs / "drive.log")
    with umask(0):
        code = main(["batch", str(logs), "--config", str(VEHICLE), "--out", str(tmp_path / "out"),
                     "--workers", "1", "--quiet"])
    assert code == 0, capsys.readouterr().err
    files = [f for f in (tmp_path / "out").rglob("*") if f.is_file()]
    names = {f.name for f in files}
    assert {"fleet.parquet", "fleet.csv", "fleet.png", "estimates.parquet", "summary.json"} <= names, names
    assert {f.name: mode(f) for f in files} == dict.fromkeys(names, FILE_MODE)


def test_the_daemon_writes_its_log_0640_under_umask_0(tmp_path):
    # The real console script as systemd starts it (without UMask=0077, the worst case).
    cfg = tmp_path / "virtual.toml"
    cfg.write_text(f'[bus]\ninterface = "virtual"\nchannel = "tw-security-{os.getpid()}"\n\n'
                   + VEHICLE.read_text())
    out = tmp_path / "mcap"
    out.mkdir()
    p = subprocess.Popen([sys.executable, "-m", "tyrewatch", "run", "--config", str(cfg), "--mcap", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=lambda: os.umask(0))
    try:
        deadline = time.monotonic() + 90
        while not list(out.iterdir()) and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.2)
        files = list(out.iterdir())
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert files, err.decode()
    assert p.returncode == 0, err.decode()
    assert all(mode(f) == FILE_MODE for f in out.iterdir()), [oct(mode(f)) for f in out.iterdir()]


# ------------------------------------------------------------------ the config, read-only


WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND


@pytest.fixture
def opens(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, str]]:
    """Every (resolved path, how) the process opens: "r" or "w" (anything that can write)."""
    seen: list[tuple[str, str]] = []
    real_os_open, real_io_open = os.open, io.open

    def where(file: Any) -> str:
        try:
            return str(Path(os.fsdecode(file)).resolve()) if not isinstance(file, int) else f"fd {file}"
        except (TypeError, ValueError):
            return repr(file)

    def os_open(path: Any, flags: int, *args: Any, **kwargs: Any) -> int:
        seen.append((where(path), "w" if flags & WRITE_FLAGS else "r"))
        return real_os_open(path, flags, *args, **kwargs)

    def io_open(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        seen.append((where(file), "w" if set(mode) & set("wax+") else "r"))
        return real_io_open(file, mode, *args, **kwargs)

    monkeypatch.setattr(os, "open", os_open)
    monkeypatch.setattr(io, "open", io_open)
    monkeypatch.setattr(builtins, "open", io_open)
    handlers = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)}
    yield seen
    for s, h in handlers.items():
        signal.signal(s, h)


def test_the_config_is_only_ever_opened_read_only(tmp_path, capsys, opens):
    cfg = tmp_path / "vehicle.toml"
    cfg.write_bytes(VEHICLE.read_bytes())
    cfg.chmod(0o444)
    log = frames_log(tmp_path / "drive.log")
    before = cfg.stat()
    commands = [["check-config", str(cfg)],
                ["replay", str(log), "--config", str(cfg), "--mcap", str(tmp_path / "e.mcap"), "--quiet"],
                ["diag", str(log), "--config", str(cfg), "--json"],
                ["monitor", "--config", str(cfg), "--replay", str(log), "--once"],
                # run reads the config, then refuses the --mcap folder before anything starts
                ["run", "--config", str(cfg), "--mcap", str(tmp_path / "none")]]
    for argv in commands:
        opens.clear()
        code = main(argv)
        # diag: 3 when the (made-up) drive lacks inputs; run: 2, the --mcap folder is missing
        assert code == {"run": 2, "diag": 3}.get(argv[0], 0), capsys.readouterr()
        mine = [how for path, how in opens if path == str(cfg.resolve())]
        assert mine == ["r"], (argv[0], mine)
    after = cfg.stat()
    assert (after.st_mtime_ns, after.st_size, mode(cfg)) == (before.st_mtime_ns, before.st_size, 0o444)


# ------------------------------------------------------------------ no shell, eval, exec, pickle

# Calls and imports that run text as code or a command, or load objects from bytes.
FORBIDDEN_CALLS = {"eval", "exec", "compile", "__import__", "breakpoint"}
FORBIDDEN_ATTRIBUTES = {("os", "system"), ("os", "popen"), ("os", "execv"), ("os", "execvp"),
                        ("os", "spawnv"), ("asyncio", "create_subprocess_shell")}
FORBIDDEN_MODULES = {"pickle", "cPickle", "dill", "marshal", "shelve", "subprocess", "pty", "code",
                     "codeop", "yaml"}
# Names that have no business in the package's code at all (a grep that skips comments
# and strings): what getattr() or an alias could hide from the syntax tree.
FORBIDDEN_WORDS = {"pickle", "cPickle", "dill", "marshal", "shelve", "subprocess", "yaml", "shell", "popen",
                   "system"}
# The one genuine use: the J1939 decoder compiles one function per parameter group from the
# parsed DBC, with only numbers, a struct format and repr() literals in the source (see
# its docstring), 3-5x faster than a table-driven decoder. Each entry: (file, call, count).
ALLOWED = {("j1939/codec.py", "exec", 1), ("j1939/codec.py", "compile", 1)}


def _findings(path: Path) -> list[tuple[str, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name) and f.id in FORBIDDEN_CALLS:
                found.append((f.id, f"line {node.lineno}"))
            if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and \
                    (f.value.id, f.attr) in FORBIDDEN_ATTRIBUTES:
                found.append((f"{f.value.id}.{f.attr}", f"line {node.lineno}"))
            for kw in node.keywords:
                if kw.arg == "shell" and not (isinstance(kw.value, ast.Constant) and kw.value.value is False):
                    found.append(("shell=", f"line {node.lineno}"))
        elif isinstance(node, ast.Import):
            found += [(a.name, f"line {node.lineno}") for a in node.names
                      if a.name.split(".")[0] in FORBIDDEN_MODULES]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] in FORBIDDEN_MODULES:
            found.append((str(node.module), f"line {node.lineno}"))
    return found


def _words(path: Path) -> set[str]:
    """Names in the code (not in comments or strings), for what the syntax tree hides
    (``getattr(os, "system")`` still names ``os``, but e.g. ``pickle`` would appear)."""
    with path.open("rb") as f:
        return {t.string for t in tokenize.tokenize(f.readline) if t.type == tokenize.NAME}


def test_no_shell_eval_exec_or_pickle_in_the_package():
    counts: dict[tuple[str, str], int] = {}
    unexpected = []
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).as_posix()
        for what, where in _findings(path):
            counts[(rel, what)] = counts.get((rel, what), 0) + 1
            if not any(a[:2] == (rel, what) for a in ALLOWED):
                unexpected.append(f"src/tyrewatch/{rel} {where}: {what}")
        words = _words(path) & FORBIDDEN_WORDS
        unexpected += [f"src/tyrewatch/{rel}: the name {w!r}" for w in sorted(words)]
    assert unexpected == []
    # The allowed ones are still exactly those: a second exec in codec.py is a new finding.
    assert {(f, w, counts.get((f, w), 0)) for f, w, _ in ALLOWED} == ALLOWED


def test_the_scan_finds_what_it_looks_for(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import pickle\nimport subprocess as sp\nfrom os import system\nimport os\n"
                   "eval('1')\nos.system('ls')\nsp.run('ls', shell=True)\n")
    assert sorted(w for w, _ in _findings(bad)) == ["eval", "os.system", "pickle", "shell=", "subprocess"]
    assert {"pickle", "subprocess", "system"} <= _words(bad) & FORBIDDEN_WORDS


# ------------------------------------------------------------------ paths from the config


def test_no_config_key_takes_a_path_yet():
    # If one is added it must be read with _Table.path (confined_path); update this list then.
    tables = [cls for name, cls in vars(config_module).items()
              if name.endswith("Config") and name != "Config" and isinstance(cls, type)]
    text_fields = {(cls.__name__, f.name) for cls in tables
                   for f in fields(cls) if "str" in str(f.type) or "Path" in str(f.type)}
    assert text_fields == {("BusConfig", "interface"), ("BusConfig", "channel"), ("AxleConfig", "name"),
                           ("AxleConfig", "unit"), ("EstimatorConfig", "method"),  # method: one of four names
                           ("EstimatorConfig", "trailer_load")}  # adopt | config


@pytest.fixture
def state(tmp_path: Path) -> Path:
    d = tmp_path / "state"
    (d / "logs").mkdir(parents=True)
    (tmp_path / "elsewhere").mkdir()
    (d / "out").symlink_to(tmp_path / "elsewhere")
    (d / "in").symlink_to(d / "logs")
    return d


@pytest.mark.parametrize(("value", "inside"), [
    ("logs", "logs"), ("logs/new/file.mcap", "logs/new/file.mcap"), ("in/x.mcap", "logs/x.mcap"),
    ("./logs", "logs"), ("{state}/logs", "logs")])
def test_paths_inside_the_state_directory_are_accepted(state, value, inside):
    assert confined_path(value.format(state=state), state) == state.resolve() / inside


@pytest.mark.parametrize(("value", "reason"), [
    ("../elsewhere", "'..' is not allowed"), ("logs/../../elsewhere", "'..' is not allowed"),
    ("/etc/tyrewatch/x", "is outside the state directory"),
    ("{state}-other/x", "is outside the state directory"),
    ("out/x.mcap", "leads outside the state directory"), ("out", "through a symbolic link"),
    ("", "must be a path"), ("a\0b", "must be a path"), (5, "must be a path"), (["logs"], "must be a path")])
def test_paths_leading_out_of_the_state_directory_are_refused(state, value, reason):
    if isinstance(value, str):
        value = value.format(state=state)
    with pytest.raises(ValueError, match=reason):
        confined_path(value, state)


def test_the_state_directory_is_systemds(monkeypatch, tmp_path):
    monkeypatch.setenv("STATE_DIRECTORY", f"{tmp_path}:/var/lib/other")
    assert state_directory() == tmp_path
    assert confined_path("x") == tmp_path.resolve() / "x"
    monkeypatch.delenv("STATE_DIRECTORY")
    assert state_directory() == Path("/var/lib/tyrewatch")


def test_a_path_key_reports_its_problem_under_its_key(monkeypatch, state):
    monkeypatch.setenv("STATE_DIRECTORY", str(state))
    problems: list[config_module.Problem] = []
    t = config_module._Table(problems, "daemon", {"log_directory": "../../etc", "ok": "logs"})
    t.path("log_directory")
    t.path("ok")
    assert [str(p) for p in problems] == [f"daemon.log_directory: '../../etc': '..' is not allowed "
                                          f"(paths stay inside {state.resolve()})"]
    assert t.values["ok"] == state.resolve() / "logs"


def test_load_config_reads_the_bundled_file(tmp_path):
    # The read-only reader gives the same config as the file's text.
    assert load_config(VEHICLE).source_text == VEHICLE.read_text(encoding="utf-8")
