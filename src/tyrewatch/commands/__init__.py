"""One module per ``tyrewatch`` subcommand: ``add_parser(subparsers)`` and ``run(args)``."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import can

    from tyrewatch.config import Config
    from tyrewatch.logs import LogSource

PROGRESS_EVERY = 512  # frames between progress-bar updates: the bar must not cost time


def load_config_or_usage(path: Path) -> Config:
    """The config at ``path``; a bad one is bad input (exit 2, its first problem named)."""
    from tyrewatch.cli import UsageError
    from tyrewatch.config import ConfigError, ConfigFileError, load_config

    try:
        return load_config(path)
    except ConfigFileError as exc:
        raise UsageError(exc.lines()[0]) from None
    except ConfigError as exc:
        n = len(exc.problems)
        more = f" (and {n - 1} more: tyrewatch check-config {path} lists them)" if n > 1 else ""
        raise UsageError(exc.lines()[0] + more) from None


def with_progress(source: LogSource, desc: str, enabled: bool = True) -> Iterator[can.Message]:
    """The frames of ``source``, with a progress bar by bytes of the file when ``enabled``
    and stderr is a terminal (replay, diag)."""
    from tqdm import tqdm

    show = enabled and sys.stderr.isatty()
    with tqdm(total=source.size, unit="B", unit_scale=True, disable=not show, leave=False, desc=desc) as bar:
        done = 0
        for i, msg in enumerate(source):
            if show and i % PROGRESS_EVERY == 0:
                now = source.position
                bar.update(now - done)
                done = now
            yield msg
        if show:
            bar.update(source.position - done)
