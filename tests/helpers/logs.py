"""Recordings edited for a test: tyrewatch.faults' injectors over a candump log."""

from __future__ import annotations

from pathlib import Path

import can

from tyrewatch import faults
from tyrewatch.logs import open_log


def write_clock_jump(log: Path, out: Path, after_s: float, jump_s: float) -> float:
    """LOG with its clock stepped by JUMP_S from AFTER_S s past its first frame
    (``faults.clock_jump``), written to OUT as candump -L; returns the first frame's time."""
    frames = list(open_log(log))
    t0 = frames[0].timestamp
    with can.CanutilsLogWriter(str(out), channel="can0") as writer:
        for msg in faults.clock_jump(frames, t0 + after_s, jump_s):
            writer.on_message_received(msg)
    return t0
