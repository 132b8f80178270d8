"""A real SocketCAN bus for the end-to-end tests: on this host when its kernel has CAN,
else inside User-Mode Linux with the host's file system as its root (docs/testing.md).

Either way the session sees vcan0 and vcan1 up, may add and delete vcan links of its own,
and has ``TYREWATCH_VCAN=vcan0`` (the marker tests/e2e/conftest.py collects on),
``TYREWATCH_VCAN2=vcan1`` and ``TYREWATCH_E2E_ENV`` (``host`` or ``uml``) set.

From the repository root::

    python tests/e2e/harness.py                          # pytest tests/e2e -q
    python tests/e2e/harness.py -- tests/e2e -x -k candump
    python tests/e2e/harness.py --uml --cmd -- python tests/e2e/throughput.py
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shlex
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

E2E_DIR = Path(__file__).resolve().parent
REPO = E2E_DIR.parents[1]
INIT_SCRIPT = E2E_DIR / "guest_init.sh"
SHIM_SOURCE = E2E_DIR / "uml_xstate_shim.c"

CHANNEL_ENV = "TYREWATCH_VCAN"
SECOND_CHANNEL_ENV = "TYREWATCH_VCAN2"
MODE_ENV = "TYREWATCH_E2E_ENV"
TIMEOUT_ENV = "TYREWATCH_E2E_TIMEOUT"
FORCE_MODE_ENV = "TYREWATCH_E2E_MODE"
CHANNELS = ("vcan0", "vcan1")

# The whole e2e session takes 2-3 min in a guest beside the suite's other worker (the
# daemon tests run three daemons); a host loaded by other jobs can double that, and a
# timeout would hide which test was slow. CI's own limit is 90 min.
DEFAULT_TIMEOUT = 900.0
# Left between the command's own timeout and the hard kill: boot, `timeout -k`, power-off.
GRACE = 45.0
UML_MEMORY = "1G"
GUEST_NICE = -5  # the guest's scheduling priority on the host (run_in_uml)
# The guest starts from an empty environment; these are worth keeping. OPENBLAS_* is set
# on processors where older OpenBLAS builds go wrong, and the guest runs on the same CPU.
PASSED_NAMES = ("CI", "LANG", "LC_ALL", "TZ", "HOME")
PASSED_PREFIXES = ("OPENBLAS_",)
SYSTEM_PATH = "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"


class HarnessError(RuntimeError):
    """The harness cannot run a session at all (missing tool, unusable path)."""


class LinkError(RuntimeError):
    """An `ip link` command failed."""


def kernel_has_can() -> bool:
    try:
        sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    except (OSError, AttributeError):
        return False
    sock.close()
    return True


# rtnetlink, spoken directly: `ip link` costs a process per call, which inside User-Mode
# Linux is 0.1-0.7 s (fork is expensive there), and the fault tests flip links often.
_RTM_NEWLINK, _RTM_DELLINK, _NLMSG_ERROR = 16, 17, 2
_NLM_F_REQUEST, _NLM_F_ACK, _NLM_F_EXCL, _NLM_F_CREATE = 0x1, 0x4, 0x200, 0x400
_IFLA_IFNAME, _IFLA_LINKINFO, _IFLA_INFO_KIND = 3, 18, 1
_IFF_UP = 0x1


def _rtattr(kind: int, payload: bytes) -> bytes:
    length = 4 + len(payload)
    return struct.pack("=HH", length, kind) + payload + b"\0" * (-length % 4)


def _rtnetlink(what: str, msg_type: int, flags: int, index: int, ifi_flags: int, attrs: bytes = b"") -> None:
    """One rtnetlink link request, waiting for the kernel's answer; LinkError on refusal."""
    body = struct.pack("=BxHiII", socket.AF_UNSPEC, 0, index, ifi_flags, _IFF_UP) + attrs
    header = struct.pack("=IHHII", 16 + len(body), msg_type, _NLM_F_REQUEST | _NLM_F_ACK | flags, 1, 0)
    try:
        with socket.socket(socket.AF_NETLINK, socket.SOCK_RAW, socket.NETLINK_ROUTE) as sock:
            sock.settimeout(20)
            sock.send(header + body)
            reply = sock.recv(65536)
    except OSError as error:
        raise LinkError(f"{what}: {error}") from error
    (reply_type,) = struct.unpack_from("=H", reply, 4)
    if reply_type == _NLMSG_ERROR:
        (code,) = struct.unpack_from("=i", reply, 16)
        if code:
            raise LinkError(f"{what}: [Errno {-code}] {os.strerror(-code)}")


def _index(name: str) -> int:
    try:
        return socket.if_nametoindex(name)
    except OSError as error:
        raise LinkError(f"no link {name}: {error}") from error


def link_exists(name: str) -> bool:
    return Path("/sys/class/net", name).exists()


def link_is_up(name: str) -> bool:
    try:
        flags = int(Path("/sys/class/net", name, "flags").read_text(), 16)
    except (OSError, ValueError):
        return False
    return bool(flags & _IFF_UP)


def add_vcan(name: str) -> None:
    """Creates vcan link NAME, up (``ip link add dev NAME up type vcan``)."""
    attrs = _rtattr(_IFLA_IFNAME, name.encode() + b"\0") + _rtattr(
        _IFLA_LINKINFO, _rtattr(_IFLA_INFO_KIND, b"vcan\0")
    )
    _rtnetlink(f"add vcan {name}", _RTM_NEWLINK, _NLM_F_CREATE | _NLM_F_EXCL, 0, _IFF_UP, attrs)


def set_link_up(name: str, up: bool) -> None:
    """``ip link set NAME up`` / ``down``."""
    state = "up" if up else "down"
    _rtnetlink(f"set {name} {state}", _RTM_NEWLINK, 0, _index(name), _IFF_UP if up else 0)


def delete_link(name: str) -> None:
    _rtnetlink(f"delete {name}", _RTM_DELLINK, 0, _index(name), 0)


def prepare_host_channels() -> str | None:
    """Brings vcan0 and vcan1 up on this host; None when that worked, else why not.

    Asks for more than a bus: the fault tests add, take down and delete links of their
    own, so a host where vcan0 exists but links cannot be managed (no CAP_NET_ADMIN) goes
    to User-Mode Linux too, which needs no privilege at all.
    """
    if not kernel_has_can():
        return "the kernel has no AF_CAN"
    try:
        for name in CHANNELS:
            if link_exists(name):
                set_link_up(name, True)
            else:
                add_vcan(name)
        probe = f"twprobe{os.getpid() % 100000}"
        add_vcan(probe)
        delete_link(probe)
    except LinkError as error:
        return str(error)
    return None


def session_timeout() -> float:
    """The whole session's limit: TYREWATCH_E2E_TIMEOUT seconds, else DEFAULT_TIMEOUT."""
    raw = os.environ.get(TIMEOUT_ENV)
    return float(raw) if raw else DEFAULT_TIMEOUT


def pytest_command(args: Sequence[str], basetemp: Path) -> list[str]:
    # The cache plugin would overwrite the host session's lastfailed with the guest's, and
    # a shared /tmp/pytest-of-* would let the two sessions prune each other's folders.
    # One process: the guest has one CPU, and each worker would pay the slow imports again.
    return [sys.executable, "-m", "pytest", "-n", "0", *args, "-p", "no:cacheprovider",
            f"--basetemp={basetemp}"]


@dataclass
class SessionResult:
    mode: str
    command: list[str]
    status: int | None
    """The command's exit status; None when it never reported one (see problem)."""
    output: str
    seconds: float
    """Wall time of the whole session, guest boot and power-off included."""
    run_seconds: float | None = None
    boot_seconds: float | None = None
    """UML only: from starting linux.uml to the guest's init running."""
    problem: str = ""
    diagnostics: str = ""
    """UML only: the guest init's log and the tail of the kernel console."""

    @property
    def ok(self) -> bool:
        return self.status == 0

    def summary(self) -> str:
        parts = [f"e2e session on {self.mode}: status {self.status}", f"{self.seconds:.1f} s in all"]
        if self.boot_seconds is not None:
            parts.append(f"boot {self.boot_seconds:.1f} s")
        if self.run_seconds is not None:
            parts.append(f"command {self.run_seconds:.1f} s")
        return ", ".join(parts)

    def report(self, tail_lines: int = 300) -> str:
        """Everything needed to see why a session failed; tail_lines=0 leaves the output out."""
        text = [self.summary(), f"command: {shlex.join(self.command)}"]
        if self.problem:
            text.append(f"problem: {self.problem}")
        if tail_lines > 0:
            lines = self.output.splitlines()
            shown = lines[-tail_lines:]
            head = [f"[... {len(lines) - len(shown)} earlier lines ...]"] if len(shown) < len(lines) else []
            text.append("\n".join(["---- output ----", *head, *shown]))
        if self.diagnostics:
            text.append(self.diagnostics)
        return "\n".join(text)


def _kill_group(process: subprocess.Popen[bytes] | subprocess.Popen[str]) -> None:
    # The process was started as the leader of its own session, so its group holds only
    # what it started (UML's helper processes, pytest's peers).
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)


def _timed(command: Sequence[str], limit: float) -> list[str]:
    return ["timeout", "-k", "10", str(max(1, round(limit))), *command]


def run_on_host(command: Sequence[str], job: Path, timeout: float, command_timeout: float) -> SessionResult:
    env = {
        **os.environ,
        CHANNEL_ENV: CHANNELS[0],
        SECOND_CHANNEL_ENV: CHANNELS[1],
        MODE_ENV: "host",
        "PYTHONUNBUFFERED": "1",
        "TMPDIR": str(job),
    }
    start = time.monotonic()
    process = subprocess.Popen(
        _timed(command, command_timeout),
        cwd=REPO,
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    problem = ""
    try:
        output, _ = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(process)
        output, _ = process.communicate()
        problem = f"no result within {timeout:.0f} s: killed"
    finally:
        _kill_group(process)
    seconds = time.monotonic() - start
    status = None if problem else process.returncode
    if status == 124:
        problem = f"the command hit its timeout of {command_timeout:.0f} s"
    return SessionResult("host", list(command), status, output, seconds, seconds, None, problem)


def build_shim(job: Path) -> Path | None:
    """Compiles uml_xstate_shim.c (see there why UML needs it); None without a C compiler."""
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        return None
    library = job / "uml_xstate_shim.so"
    done = subprocess.run(
        [compiler, "-shared", "-fPIC", "-O2", "-o", str(library), str(SHIM_SOURCE), "-ldl"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    if done.returncode != 0:
        raise HarnessError(f"cannot compile {SHIM_SOURCE}:\n{done.stderr}")
    return library


def guest_env(job: Path) -> dict[str, str]:
    env = {name: os.environ[name] for name in PASSED_NAMES if name in os.environ}
    env.update({k: v for k, v in os.environ.items() if k.startswith(PASSED_PREFIXES)})
    # The venv's bin first, as an activated venv has it; the project is an editable
    # install, whose .pth file works the same inside the guest (same paths).
    venv_bin = Path(sys.executable).parent
    path = [str(venv_bin), *os.environ.get("PATH", "").split(":"), *SYSTEM_PATH.split(":")]
    env.update(
        {
            "PATH": ":".join(dict.fromkeys(p for p in path if p)),
            "VIRTUAL_ENV": str(venv_bin.parent),
            "LANG": env.get("LANG", "C.UTF-8"),
            "HOME": env.get("HOME", str(Path.home())),
            "PYTHONUNBUFFERED": "1",
            "TMPDIR": str(job / "tmp"),
            CHANNEL_ENV: CHANNELS[0],
            SECOND_CHANNEL_ENV: CHANNELS[1],
            MODE_ENV: "uml",
        }
    )
    return env


def _read(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except OSError:
        return ""


def _read_float(path: Path) -> float | None:
    try:
        return float(path.read_text())
    except (OSError, ValueError):
        return None


def _tail(text: str, lines: int) -> str:
    return "\n".join(text.splitlines()[-lines:])


def run_in_uml(command: Sequence[str], job: Path, timeout: float, command_timeout: float) -> SessionResult:
    binary = shutil.which("linux.uml")
    if binary is None:
        raise HarnessError(
            "this kernel has no CAN and User-Mode Linux is missing: "
            "apt-get install user-mode-linux kmod iproute2 can-utils"
        )
    # The kernel command line splits on white space.
    for path in (job, INIT_SCRIPT):
        if any(c.isspace() for c in str(path)):
            raise HarnessError(f"User-Mode Linux cannot be handed a path with white space: {path}")
    (job / "tmp").mkdir()
    exports = "".join(f"export {k}={shlex.quote(v)}\n" for k, v in sorted(guest_env(job).items()))
    (job / "run.sh").write_text(f"cd {shlex.quote(str(REPO))}\n{exports}exec {shlex.join(command)}\n")

    shim = build_shim(job)
    env = dict(os.environ)
    if shim is not None:
        env["LD_PRELOAD"] = f"{shim} {env['LD_PRELOAD']}" if env.get("LD_PRELOAD") else str(shim)
    argv = [
        binary,
        f"mem={UML_MEMORY}",
        "root=/dev/root",
        "rootfstype=hostfs",
        "rootflags=/",
        "rw",
        "con=null",
        "con0=fd:0,fd:1",
        # UML's pid and mconsole files, otherwise left under ~/.uml when UML is killed.
        f"uml_dir={job / 'uml'}",
        # Unknown name=value parameters reach init as environment variables.
        f"TYREWATCH_JOB={job}",
        f"TYREWATCH_GUEST_TIMEOUT={max(1, round(command_timeout))}",
        # init=/bin/sh with the script as its argument: the script needs no execute bit.
        "init=/bin/sh",
        "--",
        str(INIT_SCRIPT),
    ]
    console_path = job / "console.log"
    start_wall = time.time()
    start = time.monotonic()
    problem = ""
    with console_path.open("wb") as console:
        process = subprocess.Popen(
            argv,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=console,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        # The guest runs a real-time daemon on one host CPU; in CI the rest of the suite runs
        # on the other worker and, when it forks (tyrewatch batch's Dask workers, replays),
        # would take the guest's CPU too: a starved guest's daemon falls seconds behind the
        # bus. A higher priority (where permitted: root, CAP_SYS_NICE) keeps it a whole CPU;
        # UML forks its guest processes after this, and they inherit it.
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PGRP, process.pid, GUEST_NICE)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            problem = f"the guest did not power off within {timeout:.0f} s: killed"
        finally:
            _kill_group(process)
            process.wait()
    seconds = time.monotonic() - start

    # The guest's clock is the host's wall clock (time.time() agrees across the two).
    t_init = _read_float(job / "t_init")
    t_run_start = _read_float(job / "t_run_start")
    t_run_end = _read_float(job / "t_run_end")
    raw_status = _read(job / "status").strip()
    status = int(raw_status) if raw_status.lstrip("-").isdigit() else None
    setup_error = _read(job / "setup_error").strip()
    if setup_error:
        problem = f"guest setup failed: {setup_error}"
    elif status == 124:
        problem = f"the command hit its timeout of {command_timeout:.0f} s inside the guest"
    elif status is None and not problem:
        console_text = _read(console_path)
        problem = f"the guest reported no exit status (linux.uml exited {process.returncode})"
        if "ptrace set fp regs failed" in console_text and shim is None:
            problem += "; this CPU needs tests/e2e/uml_xstate_shim.c, and no C compiler was found"
    diagnostics = "\n".join(
        [
            f"---- guest init log ({job / 'init.log'}) ----",
            _tail(_read(job / "init.log"), 40),
            f"---- kernel console, last lines ({console_path}) ----",
            _tail(_read(console_path), 40),
        ]
    )
    return SessionResult(
        mode="uml",
        command=list(command),
        status=status,
        output=_read(job / "output.txt"),
        seconds=seconds,
        run_seconds=t_run_end - t_run_start if t_run_start and t_run_end else None,
        boot_seconds=t_init - start_wall if t_init else None,
        problem=problem,
        diagnostics=diagnostics,
    )


def run_session(
    pytest_args: Sequence[str] | None = None,
    *,
    command: Sequence[str] | None = None,
    timeout: float | None = None,
    command_timeout: float | None = None,
    mode: str | None = None,
    keep: bool = False,
) -> SessionResult:
    """Runs ``pytest PYTEST_ARGS`` (or COMMAND) once, in the repository, on a real bus.

    mode: "host", "uml", or None for TYREWATCH_E2E_MODE if set, else host when
    prepare_host_channels() succeeds (UML isolates concurrent sessions; the host's
    vcan0 is shared by every session on it).
    timeout bounds the whole session; command_timeout (default: timeout less GRACE) the
    command alone, which then exits 124 with its output so far kept.
    """
    total = session_timeout() if timeout is None else timeout
    limit = max(1.0, total - GRACE) if command_timeout is None else command_timeout
    mode = mode or os.environ.get(FORCE_MODE_ENV) or None
    if mode not in (None, "host", "uml"):
        raise HarnessError(f"{FORCE_MODE_ENV} must be host or uml, not {mode!r}")
    if mode is None:
        mode = "host" if prepare_host_channels() is None else "uml"
    elif mode == "host" and (why := prepare_host_channels()) is not None:
        raise HarnessError(f"no usable CAN on this host: {why}")
    job = Path(tempfile.mkdtemp(prefix="tyrewatch-e2e-"))
    try:
        if command is None:
            command = pytest_command(list(pytest_args or ()), job / "pytest")
        run = run_on_host if mode == "host" else run_in_uml
        return run(command, job, total, limit)
    finally:
        if keep:
            print(f"kept the job folder {job}", file=sys.stderr)
        else:
            shutil.rmtree(job, ignore_errors=True)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Run the e2e tests (or a command) where vcan0/vcan1 exist: on this host "
        "if its kernel has CAN, else in User-Mode Linux.",
        usage="%(prog)s [--uml] [--timeout S] [--keep] [--cmd] [-- ARGS...]",
    )
    parser.add_argument("--uml", action="store_true", help="use User-Mode Linux even if this host has CAN")
    parser.add_argument(
        "--timeout", type=float, help=f"whole session's limit (default {DEFAULT_TIMEOUT:.0f} s)"
    )
    parser.add_argument("--keep", action="store_true", help="keep the job folder (logs, console)")
    parser.add_argument("--cmd", action="store_true", help="ARGS is a command, not pytest's arguments")
    args = list(sys.argv[1:] if argv is None else argv)
    rest: list[str] = []
    if "--" in args:
        rest = args[args.index("--") + 1 :]
        args = args[: args.index("--")]
    options = parser.parse_args(args)
    if options.cmd and not rest:
        parser.error("--cmd needs a command after --")
    result = run_session(
        None if options.cmd else (rest or ["tests/e2e", "-q"]),
        command=rest if options.cmd else None,
        timeout=options.timeout,
        mode="uml" if options.uml else None,
        keep=options.keep,
    )
    sys.stdout.write(result.output)
    print(result.summary() if result.ok else result.report(tail_lines=0), file=sys.stderr)
    return result.status if result.status is not None else 1


if __name__ == "__main__":
    sys.exit(main())
