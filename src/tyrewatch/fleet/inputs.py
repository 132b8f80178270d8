"""Which recordings ``tyrewatch batch INPUTS...`` names, and the truck each belongs to.

An INPUT is a file, a folder (searched recursively) or a glob pattern (``*``, ``?``,
``[``; ``**`` crosses folders), as a local path or an fsspec URL (``s3://bucket/fleet/``,
``file:///data/*.log``; the filesystem's own package, e.g. s3fs, must be installed).
Folders and globs give only the files with a recording suffix (``.log``, ``.asc``,
``.blf``, ``.mcap``, each optionally ``.gz``), since a recording's folder also holds
other files (``tyrewatch simulate`` writes truth.csv and vehicle.toml beside drive.log);
a file named on its own is taken whatever its suffix, so that a wrong one becomes a
failed row saying why rather than vanishing. Hidden files (``.name``) are skipped.

The truck of a recording (``truck_of``): with the rule ``folder`` (the default) the name
of the folder it is in (``fleet/TRK042/2026-01-05.log`` → ``TRK042``; for a file at the
top of a bucket, the bucket); with ``name`` its file name up to the first ``_`` or
``.`` (``TRK042_2026-01-05.log`` → ``TRK042``).
"""

from __future__ import annotations

import glob
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

TRUCK_RULES = ("folder", "name")
_GLOB = frozenset("*?[")


class InputError(Exception):
    """An INPUT names no recording (missing, an empty folder, a glob matching nothing, an
    unknown URL protocol); the message names it."""


@dataclass(frozen=True)
class Recording:
    """One recording to process: ``source`` is an absolute local path or a URL with its
    protocol, as the workers open it; ``name`` its file name."""

    source: str
    truck: str
    name: str


def is_url(text: str) -> bool:
    return "://" in text


def is_recording_name(name: str) -> bool:
    """A recording suffix, as ``tyrewatch.logs.open_log`` picks its reader by."""
    suffixes = [s.lower() for s in PurePosixPath(name).suffixes[-2:]]
    if suffixes[-1:] == [".gz"]:
        suffixes = suffixes[:-1]
    from tyrewatch.logs import FORMATS  # here: the CLI lists its commands without python-can

    return bool(suffixes) and suffixes[-1] in FORMATS


def recording_suffix(name: str) -> str:
    """The suffixes that pick the reader (``.log``, ``.log.gz``), lowercased; "" if none."""
    suffixes = [s.lower() for s in PurePosixPath(name).suffixes[-2:]]
    return "".join(suffixes if suffixes[-1:] == [".gz"] else suffixes[-1:])


def truck_of(source: str, rule: str = "folder") -> str:
    path = PurePosixPath(_path_part(source))
    if rule == "name" or not path.parent.name:
        return path.name.split(".", 1)[0].split("_", 1)[0] or path.name
    return path.parent.name


def discover(inputs: Sequence[str], rule: str = "folder") -> list[Recording]:
    """Every recording the INPUTS name, each once, in the order they are named (a folder's
    and a glob's in name order); raises :class:`InputError` for an INPUT with none."""
    if rule not in TRUCK_RULES:
        raise InputError(f"truck rule {rule!r}: must be one of {', '.join(TRUCK_RULES)}")
    found: dict[str, Recording] = {}
    for text in inputs:
        for source in (_expand_url(text) if is_url(text) else _expand_local(text)):
            if source not in found:
                name = PurePosixPath(_path_part(source)).name
                found[source] = Recording(source, truck_of(source, rule), name)
    return list(found.values())


def _path_part(source: str) -> str:
    return source.split("://", 1)[1] if is_url(source) else source


def _has_glob(text: str) -> bool:
    return any(c in _GLOB for c in text)


def _keep(names: Iterable[str]) -> list[str]:
    return sorted(n for n in names
                  if is_recording_name(n) and not PurePosixPath(n).name.startswith("."))


def _nothing(text: str, what: str) -> InputError:
    return InputError(f"{text}: {what} (recordings are .log, .asc, .blf or .mcap, optionally .gz)")


def _expand_local(text: str) -> list[str]:
    # Absolute but not resolved: a symlinked folder keeps its own name, which may be the truck.
    path = Path(os.path.abspath(Path(text).expanduser()))
    if path.is_dir():
        files = _walk(path)
        if not files:
            raise _nothing(text, "no recording in this folder")
        return files
    if path.exists():
        return [str(path)]
    if not _has_glob(text):
        raise InputError(f"{text}: no such file or folder")
    matches = sorted(glob.glob(str(path), recursive=True))
    if not matches:
        raise InputError(f"{text}: matches nothing")
    files = []
    for m in matches:
        files += _walk(Path(m)) if os.path.isdir(m) else _keep([m])
    if not files:
        raise _nothing(text, "matches no recording")
    return files


def _walk(root: Path) -> list[str]:
    out = []
    for folder, dirs, names in os.walk(root):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        out += _keep(os.path.join(folder, n) for n in names)
    return sorted(out)


def _expand_url(text: str) -> list[str]:
    import fsspec

    try:
        fs, path = fsspec.core.url_to_fs(text)
    except (ImportError, ValueError) as exc:  # no such protocol, or its package is missing
        raise InputError(f"{text}: {exc}") from None
    if _has_glob(path) and not fs.exists(path):
        matches = sorted(fs.glob(path))
        if not matches:
            raise InputError(f"{text}: matches nothing")
        files: list[str] = []
        for m in matches:
            files += _keep(fs.find(m)) if fs.isdir(m) else _keep([m])
        if not files:
            raise _nothing(text, "matches no recording")
    elif fs.isdir(path):
        files = _keep(fs.find(path))
        if not files:
            raise _nothing(text, "no recording in this folder")
    elif fs.exists(path):
        files = [path]
    else:
        raise InputError(f"{text}: no such file or folder")
    return [fs.unstrip_protocol(f) for f in files]
