"""The daemon as systemd/tyrewatch.service runs it, as far as a guest without systemd allows.

The unit gives the service a dynamic user (a uid of its own, no groups), no capabilities
at all (CapabilityBoundingSet= and AmbientCapabilities= empty), NoNewPrivileges and a
0077 umask, a read-only configuration and a logs directory of its own. Here the same is
set up with util-linux's ``setpriv`` and the service is run on the guest's vcan: it must
claim its address, put its estimates on the bus, write its MCAP log and stop cleanly on
SIGTERM with nothing more. (The system-call filter, the namespaces and the file-system
protections need systemd itself; `systemd-analyze verify` and `security` check the unit
in tests/test_systemd.py.)
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from e2e.daemon_run import (
    CANDUMP_ARGS,
    PREFERRED,
    START_TIMEOUT,
    Contents,
    Daemon,
    Recording,
    is_output,
    source_of,
    write_config,
)
from e2e.harness import REPO
from e2e.peers import Peers

UNIT = REPO / "systemd" / "tyrewatch.service"
#: A uid from the range systemd's DynamicUser= allocates from (61184-65519), unused here.
DYNAMIC_UID = 61_234


def unit_settings(path: Path) -> dict[str, list[str]]:
    """The [Service] assignments of a unit file (every value of a repeated key)."""
    out: dict[str, list[str]] = {}
    section = ""
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            section = line
        elif section == "[Service]" and "=" in line:
            key, value = line.split("=", 1)
            out.setdefault(key.strip(), []).append(value.strip())
    return out


def reachable_for_others(paths: list[Path], hold: Path) -> list[str]:
    """Shell lines that, in a private mount namespace, let any user reach PATHS.

    The interpreter of the test venv may live under a directory only root may enter (here
    pyenv's, in root's home: mode 0700). On the truck the venv is under /opt; here the closed
    directory is covered with an open tmpfs holding just the needed subtree, bind-mounted
    back (the guest's own mounts: nothing on the host changes)."""
    children: dict[Path, set[Path]] = {}  # closed directory → what under it is needed
    for path in paths:
        parts = path.parts
        for depth in range(1, len(parts)):
            closed = Path(*parts[:depth])
            if not closed.stat().st_mode & stat.S_IXOTH:
                child = Path(*parts[:depth + 1])
                assert child.stat().st_mode & stat.S_IXOTH, (child, "closed to others too")
                children.setdefault(closed, set()).add(child)
                break
    lines: list[str] = []
    for n, (closed, needed) in enumerate(sorted(children.items())):
        keep = [(child, hold / f"{n}-{k}") for k, child in enumerate(sorted(needed))]
        for child, spot in keep:
            spot.mkdir(parents=True)
            lines.append(f"mount --bind {shlex.quote(str(child))} {shlex.quote(str(spot))}")
        # Every needed child of the closed directory is bound back, not only the first:
        # a checkout in a mktemp folder (0700) holds both the venv and src.
        lines.append(f"mount -t tmpfs -o mode=0755 tyrewatch-e2e {shlex.quote(str(closed))}")
        for child, spot in keep:
            lines += [f"mkdir {shlex.quote(str(child))}",
                      f"mount --bind {shlex.quote(str(spot))} {shlex.quote(str(child))}"]
    return lines


def proc_status(pid: int) -> dict[str, str]:
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        out[key] = value.strip()
    return out


@pytest.fixture(scope="module")
def drive(simulated: Callable[..., Path]) -> Path:
    return simulated("dlc", "--duration", "8")  # test_daemon's: simulated once per session


def test_the_unit_settings_this_test_reproduces() -> None:
    s = unit_settings(UNIT)
    assert s["DynamicUser"] == ["yes"] and s["NoNewPrivileges"] == ["yes"]
    assert s["CapabilityBoundingSet"] == [""] and s["AmbientCapabilities"] == [""]
    assert s["UMask"] == ["0077"]
    assert s["ExecStart"] == ["/usr/bin/tyrewatch run --config /etc/tyrewatch/tyrewatch.toml "
                              "--mcap ${LOGS_DIRECTORY}"]


def test_the_daemon_works_as_the_units_user_without_capabilities(
        drive: Path, vcan: str, sync_channel: str) -> None:
    # Not under pytest's folders, which are 0700 (as the harness's job folder): the service
    # user must reach its configuration and its logs directory.
    tmp = Path(tempfile.mkdtemp(prefix="tyrewatch-unit-", dir="/tmp"))
    try:
        run_as_the_unit(drive, vcan, sync_channel, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run_as_the_unit(drive: Path, vcan: str, sync_channel: str, tmp: Path) -> None:
    tmp.chmod(0o755)
    config = write_config(drive / "vehicle.toml", vcan, tmp / "tyrewatch.toml")
    config.chmod(0o644)  # root's, read-only to the service (ConfigurationDirectory=)
    # LogsDirectory=: the service user's own. A tmpfs of the guest's, because the host's
    # file system (UML's hostfs) shows every file as its creator's on the host: root.
    logs = tmp / "logs"
    logs.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "mode=0755,size=64m", "tyrewatch-logs", str(logs)],
                   check=True)
    try:
        os.chown(logs, DYNAMIC_UID, DYNAMIC_UID)
        run_service(drive, vcan, sync_channel, tmp, config, logs)
    finally:
        subprocess.run(["umount", str(logs)], check=False)


def run_service(drive: Path, vcan: str, sync_channel: str, tmp: Path, config: Path, logs: Path) -> None:
    before = config.read_bytes()

    python = Path(sys.executable)
    # What the service reads: the interpreter, the venv, and the checkout's code and DBC (an
    # editable install finds both there).
    mounts = reachable_for_others([python.resolve(), python.parent.parent, REPO / "src", REPO / "dbc"],
                                  tmp / "hold")
    service = shlex.join([str(python), "-m", "tyrewatch", "run", "--config", str(config),
                          "--mcap", str(logs)])
    dropped = shlex.join(["setpriv", f"--reuid={DYNAMIC_UID}", f"--regid={DYNAMIC_UID}", "--clear-groups",
                          "--inh-caps=-all", "--bounding-set=-all", "--no-new-privs", "--",
                          "sh", "-c", f"umask 0077 && cd / && exec {service}"])
    script = "set -e\n" + "".join(f"{line}\n" for line in mounts) + f"exec {dropped}\n"
    peers = Peers(tmp, sync_channel)
    try:
        record = Recording(peers.candump(f"{vcan},{PREFERRED:08X}:000000FF", args=CANDUMP_ARGS), vcan)
        # unshare, sh, setpriv, sh and python each exec the next: the peer's pid is the daemon's.
        daemon = Daemon(peers, config, command=["unshare", "--mount", "--propagation", "private",
                                                "sh", "-c", script])
        deadline = time.monotonic() + START_TIMEOUT
        while sum(is_output(f) and source_of(f) == PREFERRED for f in record.update()) < 20:
            assert daemon.running and time.monotonic() < deadline, daemon.describe()
            time.sleep(0.2)
        status = proc_status(daemon.peer.process.pid)
        stopped = daemon.signal(signal.SIGTERM)
        code, seconds = daemon.wait(30)
    finally:
        peers.close()
    stderr = daemon.stderr()

    # What the kernel says of the running service: the unit's user, no capability, no gain.
    assert status["Uid"].split() == [str(DYNAMIC_UID)] * 4 and status["Gid"].split() == [str(DYNAMIC_UID)] * 4
    assert status["Groups"] == ""
    for caps in ("CapInh", "CapPrm", "CapEff", "CapBnd", "CapAmb"):
        assert int(status[caps], 16) == 0, (caps, status[caps])
    assert status["NoNewPrivs"] == "1"
    # It claimed, estimated and stopped as it does as root.
    assert "address 0xA0 claimed" in stderr, stderr
    assert code == 0 and seconds < 2.0 and stopped, stderr
    # Its log: the service user's, private to it (umask 0077 within the 0640 it asks for),
    # closed with its summary; the configuration untouched.
    files = sorted(logs.glob("*.mcap"))
    assert len(files) == 1, (files, stderr)
    st = files[0].stat()
    assert (st.st_uid, st.st_gid, stat.S_IMODE(st.st_mode)) == (DYNAMIC_UID, DYNAMIC_UID, 0o600)
    contents = Contents.read(files[0])
    assert not contents.stats.truncated and len(contents.forces) >= 20
    assert config.read_bytes() == before and stat.S_IMODE(config.stat().st_mode) == 0o644
