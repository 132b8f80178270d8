"""What one Dask task does with one recording: fetch, hash, replay, summarise, store.

``process(job)`` runs on a worker and never raises: it returns the recording's result
row (the fields of :data:`RESULT_FIELDS` and the trip summary's), with ``status``
"done" or "failed" and, when failed, ``failure`` and ``reason``:

- ``bad input``: the file is no log, or has no frame (the reasons ``tyrewatch replay``
  gives, exit 2 there); stored, so a re-run skips it;
- ``error``: the replay or the summary raised: a bug, stored too (the same bytes, config
  and version would raise again; a new version recomputes);
- ``runtime``: the input or DIR could not be read or written, the worker runs another
  tyrewatch, it ran out of memory: not stored, so the next run tries again.

A result already in DIR (same content, suffix, config and version) is returned as it
is, with ``replayed`` false, after the hash that finds it: nothing is replayed twice.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from tyrewatch import __version__
from tyrewatch.fleet.estimates import NoFramesError, ParquetColumns, replay_to_parquet
from tyrewatch.fleet.inputs import is_url, recording_suffix
from tyrewatch.fleet.store import DONE, ESTIMATES, FAILED, Store, entry_name, settings_sha256
from tyrewatch.fleet.summary import Field, Limits, trip_summary
from tyrewatch.logs import LogError

CHUNK = 1 << 20
MAX_PROBLEMS = 3  # log problems named in the row; the rest counted

RESULT_FIELDS: tuple[Field, ...] = (
    Field("status", "str", "", "done, or failed"),
    Field("failure", "str", "", "when failed: bad input, error or runtime"),
    Field("reason", "str", "", "when failed: why, in one line"),
    Field("entry", "str", "", "the recording's folder in DIR (recordings/…)"),
    Field("estimates", "str", "", "its estimates table, relative to DIR"),
    Field("bytes", "int", "B", "size of the recording"),
    Field("content_sha256", "str", "", "SHA-256 of the recording's bytes"),
    Field("config_sha256", "str", "", "SHA-256 of the config's text"),
    Field("tyrewatch_version", "str", "", "the version that computed the row"),
    Field("frames_read", "int", "", "frames the log reader gave"),
    Field("frames_decoded", "int", "", "frames the decoder took as inputs"),
    Field("frames_rejected", "int", "", "frames the decoder refused, all kinds"),
    Field("rejected", "str", "", "the decoder's rejected counters, 'kind count' by count"),
    Field("log_damaged", "int", "", "damaged lines (BLF: log containers) the reader skipped"),
    Field("log_skipped_bytes", "int", "B", "bytes of log data skipped"),
    Field("log_truncated", "bool", "", "the file is cut short"),
    Field("log_problems", "str", "", "the first damaged places, '; '-separated"),
    Field("silence_cut_s", "float", "s", "time without frames that replay did not step through "
          "(silences over 60 s: the recorder's clock jumped, or it was paused)"),
)


@dataclass(frozen=True)
class Job:
    """One recording for one task: ``out`` is DIR as the workers reach it."""

    source: str
    out: str
    config_text: str
    config_name: str
    version: str = __version__


def failed(failure: str, reason: str, **fields: Any) -> dict[str, Any]:
    return {"status": "failed", "failure": failure, "reason": reason, **fields}


def process(job: Job) -> dict[str, Any]:
    if job.version != __version__:
        return failed("runtime", f"the worker runs tyrewatch {__version__}, this batch {job.version}: "
                                 "install the same version everywhere")
    try:
        store = Store(job.out)
        with contextlib.ExitStack() as stack:
            return _process(job, store, _Scratch(store, stack))
    except (OSError, MemoryError) as exc:
        return failed("runtime", _one_line(exc))


class _Scratch:
    """The task's scratch folder, made when first needed: a recording already done
    needs none, and making and removing a folder costs more than the rest of its task."""

    def __init__(self, store: Store, stack: contextlib.ExitStack) -> None:
        self.store = store
        self.stack = stack
        self.path: Path | None = None

    def __call__(self) -> Path:
        if self.path is None:
            self.path = self.stack.enter_context(self.store.scratch())
        return self.path


def _process(job: Job, store: Store, scratch: _Scratch) -> dict[str, Any]:
    name = PurePosixPath(job.source.split("://", 1)[-1]).name
    path, content, size = _fetch(job.source, scratch, name)
    suffix = recording_suffix(name)
    config_sha = hashlib.sha256(job.config_text.encode()).hexdigest()
    entry = entry_name(content, settings_sha256(job.version, suffix, job.config_text))
    known = store.read_json(f"{entry}/{DONE}") or store.read_json(f"{entry}/{FAILED}")
    if known is not None:
        return known | {"replayed": False}
    ids = {"entry": entry, "bytes": size, "content_sha256": content, "config_sha256": config_sha,
           "tyrewatch_version": __version__}
    try:
        row = _replay(path, job, store, scratch, entry, ids)
    except (OSError, MemoryError):
        raise
    except (LogError, NoFramesError) as exc:
        row = failed("bad input", _strip_path(str(exc), path), **ids)
        store.write_json(f"{entry}/{FAILED}", row)
    except Exception as exc:
        row = failed("error", _one_line(exc), **ids)
        store.write_json(f"{entry}/{FAILED}", row)
    return row | {"replayed": True}


def _replay(path: Path, job: Job, store: Store, scratch: _Scratch, entry: str,
            ids: dict[str, Any]) -> dict[str, Any]:
    config = _config(job.config_text, job.config_name)
    estimates = scratch() / ESTIMATES
    metadata = {"tyrewatch": __version__, "content_sha256": ids["content_sha256"],
                "config_sha256": ids["config_sha256"]}
    result = replay_to_parquet(path, config, estimates, metadata)
    columns = ParquetColumns(estimates)
    try:
        trip = trip_summary(columns, result.period_ns, Limits.from_config(config.fleet),
                            tuple(a.name for a in config.axles))
    finally:
        columns.file.close()
    stats = result.stats
    problems = stats.problems[:MAX_PROBLEMS]
    if len(stats.problems) > MAX_PROBLEMS:
        problems.append(f"{len(stats.problems) - MAX_PROBLEMS} more")
    row = {"status": "done", "failure": None, "reason": None, **ids,
           "estimates": f"{entry}/{ESTIMATES}",
           "frames_read": stats.frames, "frames_decoded": sum(result.decoded.values()),
           "frames_rejected": sum(result.rejected.values()),
           "rejected": ", ".join(f"{k} {v}" for k, v in
                                 sorted(result.rejected.items(), key=lambda kv: (-kv[1], kv[0]))) or None,
           "log_damaged": stats.damaged, "log_skipped_bytes": stats.skipped_bytes,
           "log_truncated": stats.truncated, "log_problems": "; ".join(problems) or None,
           "silence_cut_s": result.silence_ns / 1e9, **trip}
    store.commit(estimates, f"{entry}/{ESTIMATES}")
    store.write_json(f"{entry}/{DONE}", row)  # last: the entry is done from here on
    return row


@functools.lru_cache(maxsize=4)
def _config(text: str, name: str) -> Any:
    """The config, parsed once per worker (the client has validated the same text)."""
    from tyrewatch.config import parse_config

    return parse_config(text, name)


def _fetch(source: str, scratch: _Scratch, name: str) -> tuple[Path, str, int]:
    """(a local path to read the recording at, the SHA-256 of its bytes, its size). A URL
    is copied into the scratch folder under its own name (the suffix picks the reader),
    hashed as it is copied: read once."""
    digest = hashlib.sha256()
    size = 0
    if not is_url(source):
        with open(source, "rb") as f:
            while chunk := f.read(CHUNK):
                digest.update(chunk)
                size += len(chunk)
        return Path(source), digest.hexdigest(), size
    import fsspec

    local = scratch() / name
    with fsspec.open(source, "rb") as f, local.open("wb") as copy:
        while chunk := f.read(CHUNK):
            digest.update(chunk)
            size += len(chunk)
            copy.write(chunk)
    return local, digest.hexdigest(), size


def _strip_path(message: str, path: Path) -> str:
    """A reader's message names the file it opened (a local copy, for a URL); the row
    names the source already, and a stored result must not depend on where it was read."""
    prefix = f"{path}: "
    return message[len(prefix):] if message.startswith(prefix) else message


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__

