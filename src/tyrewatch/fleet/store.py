"""The output folder of ``tyrewatch batch``, local or an fsspec URL, shared by the workers.

    DIR/recordings/<c[:2]>/<c[:16]>-<s[:8]>/estimates.parquet   one per recording content
                                            summary.json        the trip summary: done
                                            failed.json         or: failed for a reason of its own
    DIR/fleet.parquet, DIR/fleet.csv, DIR/fleet.png             this run's table and report

``c`` is the SHA-256 of the recording's bytes, ``s`` the SHA-256 of what else decides
the result: tyrewatch's version, the recording's suffix (it picks the reader) and the
config's text. So the same bytes under another name or in another folder are one
entry, and a new config or version gives new entries beside the old ones.

An entry counts as done only once its summary.json (or failed.json) exists, and that is
written last: a task killed halfway leaves no file that says done, and the next run does
it again. Each file lands whole: on a local folder through a side file renamed into
place (mode 0640 or stricter), elsewhere through the filesystem's single put (an S3
object appears whole; its access is the bucket's).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from tyrewatch.mcaplog import FILE_MODE

DONE = "summary.json"
FAILED = "failed.json"
ESTIMATES = "estimates.parquet"
SCRATCH = ".scratch"  # local side files, on the same filesystem as the entries (rename, no copy)


def settings_sha256(version: str, suffix: str, config_text: str) -> str:
    return hashlib.sha256(f"tyrewatch {version}\n{suffix}\n{config_text}".encode()).hexdigest()


def entry_name(content_sha256: str, settings: str) -> str:
    return f"recordings/{content_sha256[:2]}/{content_sha256[:16]}-{settings[:8]}"


class Store:
    """DIR: ``root`` is a local path or a URL (``s3://bucket/batch``)."""

    def __init__(self, root: str) -> None:
        import fsspec
        from fsspec.implementations.local import LocalFileSystem

        self.url = root
        self.fs, path = fsspec.core.url_to_fs(root)
        self.root = path.rstrip("/") or "/"
        self.local = isinstance(self.fs, LocalFileSystem)

    def path(self, rel: str) -> str:
        return f"{self.root}/{rel}"

    def makedirs(self) -> None:
        self.fs.makedirs(self.root, exist_ok=True)

    def read_json(self, rel: str) -> dict[str, Any] | None:
        """The JSON object at ``rel``, or None when there is none (or it is unreadable,
        which a later write replaces)."""
        try:
            data = self.fs.cat_file(self.path(rel))
        except FileNotFoundError:
            return None
        try:
            obj = json.loads(data)
        except ValueError:
            return None
        return obj if isinstance(obj, dict) else None

    def write_json(self, rel: str, obj: dict[str, Any]) -> None:
        self.write_bytes(rel, (json.dumps(obj, indent=1, allow_nan=False) + "\n").encode())

    def write_bytes(self, rel: str, data: bytes) -> None:
        if self.local:
            with self.scratch() as tmp:
                side = tmp / "data"
                side.write_bytes(data)
                self.commit(side, rel)
        else:
            self.fs.pipe_file(self.path(rel), data)

    def commit(self, local_file: Path, rel: str) -> None:
        """Move ``local_file`` (made in :meth:`scratch`) to ``rel``, whole."""
        target = self.path(rel)
        if self.local:
            # Estimates and summaries are recordings like the daemon's logs: FILE_MODE or
            # stricter whatever the umask (pyarrow and matplotlib create with 0666 & ~umask).
            mode = os.stat(local_file).st_mode & 0o777
            if mode & ~FILE_MODE:
                os.chmod(local_file, mode & FILE_MODE)
            os.makedirs(os.path.dirname(target), exist_ok=True)
            os.replace(local_file, target)
        else:
            self.fs.put_file(str(local_file), target)

    @contextlib.contextmanager
    def scratch(self) -> Iterator[Path]:
        """A private local folder for side files, removed afterwards: inside DIR for a
        local DIR (so :meth:`commit` is a rename), the machine's temporary folder otherwise."""
        if self.local:
            base = Path(self.root) / SCRATCH
            base.mkdir(parents=True, exist_ok=True)
            folder = base / uuid.uuid4().hex
            folder.mkdir()
            try:
                yield folder
            finally:
                shutil.rmtree(folder, ignore_errors=True)
        else:
            with tempfile.TemporaryDirectory(prefix="tyrewatch-batch-") as name:
                yield Path(name)
