"""fleet.estimates: one recording replayed into its Parquet table, and what it reports."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pyarrow.parquet as pq

from helpers.logs import write_clock_jump
from tyrewatch.config import load_config
from tyrewatch.fleet.estimates import replay_to_parquet
from tyrewatch.replay import MAX_SILENCE_NS


def test_a_recorder_clock_jump_is_cut_and_reported(simulated: Callable[..., Path], tmp_path: Path) -> None:
    """A day's forward jump 3 s into a 6 s drive: the table holds the drive and the first
    MAX_SILENCE_NS of the silence, not a day of cycles; the result says how much was cut
    (the fleet table's silence_cut_s)."""
    drive = simulated("dlc", "--duration", "6")
    day = 86_400.0
    log = tmp_path / "jumped.log"
    write_clock_jump(drive / "drive.log", log, 3.0, day)
    out = tmp_path / "estimates.parquet"
    result = replay_to_parquet(log, load_config(drive / "vehicle.toml"), out)
    stepped = MAX_SILENCE_NS // result.period_ns
    assert abs(result.cycles - (600 + stepped + 1)) <= 3, result.cycles
    assert pq.read_metadata(out).num_rows == result.cycles
    assert abs(result.silence_ns / 1e9 - (day - MAX_SILENCE_NS / 1e9)) < 0.05
    plain = replay_to_parquet(drive / "drive.log", load_config(drive / "vehicle.toml"),
                              tmp_path / "plain.parquet")
    assert plain.silence_ns == 0
