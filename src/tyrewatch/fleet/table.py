"""The fleet table: one row per recording of this run, as Parquet and CSV.

Columns: ``source``, ``truck``, ``recording``, then :data:`tyrewatch.fleet.task.RESULT_FIELDS`
(status, failure, reason, provenance, decode problems), then the trip summary's
:data:`tyrewatch.fleet.summary.FIELDS`; a failed recording has its reason and nulls
where a figure would be. Rows are sorted by truck, then source, and carry nothing of
the run itself (no timing, no "skipped"), so a re-run writes the same bytes.
"""

from __future__ import annotations

import io
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from tyrewatch.fleet import summary, task
from tyrewatch.fleet.inputs import Recording
from tyrewatch.fleet.store import Store
from tyrewatch.fleet.summary import Field

PARQUET = "fleet.parquet"
CSV = "fleet.csv"

ROW_FIELDS: tuple[Field, ...] = (
    Field("source", "str", "", "the recording, as the workers opened it (absolute path or URL)"),
    Field("truck", "str", "", "the truck it belongs to (--truck rule)"),
    Field("recording", "str", "", "its file name"),
)
FIELDS: tuple[Field, ...] = ROW_FIELDS + task.RESULT_FIELDS + summary.FIELDS
_TYPES = {"int": pa.int64(), "float": pa.float64(), "str": pa.string(), "bool": pa.bool_()}
SCHEMA = pa.schema([pa.field(f.name, _TYPES[f.kind]) for f in FIELDS])


def rows_for(recordings: Sequence[Recording], results: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Each recording's result with its source, truck and name, sorted by truck and source."""
    rows = [{"source": r.source, "truck": r.truck, "recording": r.name, **res}
            for r, res in zip(recordings, results, strict=True)]
    return sorted(rows, key=lambda row: (row["truck"], row["source"]))


def fleet_table(rows: Iterable[Mapping[str, Any]]) -> pa.Table:
    rows = list(rows)
    return pa.table({f.name: pa.array([row.get(f.name) for row in rows], _TYPES[f.kind]) for f in FIELDS},
                    schema=SCHEMA)


def write(table: pa.Table, store: Store) -> list[str]:
    """fleet.parquet and fleet.csv in DIR; their paths."""
    parquet = io.BytesIO()
    pq.write_table(table, parquet, compression="zstd")
    store.write_bytes(PARQUET, parquet.getvalue())
    text = io.BytesIO()
    pacsv.write_csv(table, text)
    store.write_bytes(CSV, text.getvalue())
    return [store.path(PARQUET), store.path(CSV)]
