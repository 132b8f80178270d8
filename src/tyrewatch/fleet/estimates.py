"""One recording through ``tyrewatch replay``'s pipeline, into a Parquet table.

The replay is the one ``tyrewatch replay`` runs, not a copy of it: ``logs.open_log``,
then ``pipeline.replay_frames`` over a ``Pipeline`` built from the config as replay
builds it; so the table holds exactly what ``tyrewatch replay --csv`` writes, at full
float64 precision where the CSV keeps 7 digits. Nothing here reads a clock or the
machine: the same file and config give the same bytes on any worker.

Columns (truth.csv's names where it has them): ``time_ns`` (int64, the cycle's time),
the 20 estimates in truth.csv's order (float64, N or plain ratio; null when not valid,
as the CSV's empty field), ``state`` (the TFE_STATUS state name), and two the CSV does
not carry: ``rollover`` (int8, TFE_STATUS's rollover field: 0 none, 1 caution,
2 warning), ``speed`` (float64, m/s: the mean front wheel speed from HRW that the
estimator holds, null while HRW is stale), which distances are computed from, and
``trailer_mass`` (float64, kg: the trailer the estimator computes with, the config's or,
once adopted, the one its bellows weighed: docs/model.md § 4).
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from tyrewatch.config import Config
from tyrewatch.estimator.core import Estimate
from tyrewatch.j1939.codec import STALE_BIT, STATES
from tyrewatch.logs import LogStats, open_log
from tyrewatch.sim.output import ESTIMATE_NAMES  # the layout of truth.csv

ROWS_PER_GROUP = 65536  # cycles per Parquet row group: ~11 min at 100 Hz, bounded memory
COMPRESSION = "zstd"
SCHEMA = pa.schema(
    [pa.field("time_ns", pa.int64(), nullable=False)]
    + [pa.field(n, pa.float64()) for n in ESTIMATE_NAMES]
    + [pa.field("state", pa.string(), nullable=False), pa.field("rollover", pa.int8(), nullable=False),
       pa.field("speed", pa.float64()), pa.field("trailer_mass", pa.float64())])
_HRW = 1 << STALE_BIT["HRW"]
_STATE_NAMES = pa.array(STATES)


class NoFramesError(Exception):
    """The file is a log with nothing to replay (a property of the file, like a
    ``LogError``): the message says why."""


@dataclass
class ReplayResult:
    """What the replay of one recording found besides its estimates."""

    cycles: int
    period_ns: int
    stats: LogStats
    decoded: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    silence_ns: int = 0  # cut out of the replay (pipeline.replay_frames: silences over 60 s)


def replay_to_parquet(log: Path, config: Config, out: Path,
                      metadata: Mapping[str, str] | None = None) -> ReplayResult:
    """Replay ``log`` with ``config`` and write its estimates to ``out``. Raises
    ``LogError`` (not a log at all) or :class:`NoFramesError` (no CAN frame in it), as
    ``tyrewatch replay`` refuses the same files."""
    from tyrewatch.pipeline import replay_frames, replay_pipeline

    source = open_log(log)
    frames = iter(source)
    first = next(frames, None)
    if first is None:
        raise NoFramesError(f"no CAN frames found ({source.stats.describe(source.unit)})")
    # Exactly tyrewatch replay's without --mcap (tests/test_batch.py holds the two to the
    # same estimates).
    pipeline = replay_pipeline(config)
    speed = pipeline.estimator.inputs.signals
    writer = _Writer(out, metadata or {})
    try:
        for t_ns, estimate in replay_frames(_chain(first, frames), pipeline):
            s = speed.get("speed_front")
            writer.row(t_ns, estimate, math.nan if s is None or estimate.stale & _HRW else s.value)
        writer.close()
    except BaseException:
        writer.abandon()
        raise
    d = pipeline.decoder
    return ReplayResult(writer.rows, pipeline.period_ns, source.stats,
                        dict(sorted(d.decoded.items())), {k: v for k, v in sorted(d.counters.items()) if v},
                        sum(b - a for a, b in pipeline.silences))


def _chain(first: can.Message, rest: Iterator[can.Message]) -> Iterator[can.Message]:
    yield first
    yield from rest


class _Writer:
    """Rows gathered column by column and written a row group at a time."""

    def __init__(self, path: Path, metadata: Mapping[str, str]) -> None:
        self.path = path
        self.file = pq.ParquetWriter(path, SCHEMA.with_metadata(dict(metadata)), compression=COMPRESSION)
        self.rows = 0
        self._clear()

    def _clear(self) -> None:
        # Typed arrays, 8 bytes a value where a list of floats takes 32.
        self.t = array("q")
        self.values = [array("d") for _ in ESTIMATE_NAMES]
        self.state = array("b")
        self.rollover = array("b")
        self.speed = array("d")
        self.trailer_mass = array("d")

    def row(self, t_ns: int, e: Estimate, speed: float) -> None:
        self.t.append(t_ns)
        values = e.values
        nan = math.nan
        for name, column in zip(ESTIMATE_NAMES, self.values, strict=True):
            v = values.get(name)
            column.append(nan if v is None else v)
        self.state.append(int(e.state))
        self.rollover.append(int(e.rollover))
        self.speed.append(speed)
        self.trailer_mass.append(e.diagnostics.get("trailer_mass", nan))
        if len(self.t) >= ROWS_PER_GROUP:
            self._flush()

    def _flush(self) -> None:
        if not self.t:
            return
        columns = [pa.array(np.frombuffer(self.t, dtype=np.int64))]
        columns += [_nullable(c) for c in self.values]
        columns += [_STATE_NAMES.take(pa.array(np.frombuffer(self.state, dtype=np.int8))),
                    pa.array(np.frombuffer(self.rollover, dtype=np.int8)), _nullable(self.speed),
                    _nullable(self.trailer_mass)]
        self.file.write_batch(pa.record_batch(columns, schema=SCHEMA))
        self.rows += len(self.t)
        self._clear()

    def close(self) -> None:
        self._flush()
        self.file.close()

    def abandon(self) -> None:
        self.file.close()
        self.path.unlink(missing_ok=True)


def _nullable(values: array) -> pa.Array:
    """Null where not finite, as ``tyrewatch replay --csv`` leaves the field empty."""
    a = np.frombuffer(values, dtype=np.float64)
    return pa.array(a, mask=~np.isfinite(a))


class ParquetColumns(Mapping[str, np.ndarray]):
    """An estimates file as columns read one at a time when asked for (a day's recording
    does not fit in memory whole): floats with NaN for null, ``state`` as names."""

    def __init__(self, path: Path) -> None:
        self.file = pq.ParquetFile(path)
        self.names = tuple(self.file.schema_arrow.names)

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self.names:
            raise KeyError(name)
        column = self.file.read(columns=[name]).column(0).combine_chunks()
        if name == "state":
            # A handful of str objects, referenced: not one per row.
            d = column.dictionary_encode()
            return np.array(d.dictionary.to_pylist(), dtype=object)[d.indices.to_numpy()]
        return column.to_numpy(zero_copy_only=False)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)
