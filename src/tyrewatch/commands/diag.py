"""``tyrewatch diag``: does the bus carry what tyrewatch needs? (docs/diagnostics.md)

``tyrewatch diag LOG [--config F]`` analyses a recording; ``tyrewatch diag --config F
[--seconds N]`` listens to the config's bus for N seconds (never sending). Either prints
the report as tables, or with ``--json`` as one JSON document (``--schema`` prints its
JSON Schema).

Exit status: 0 everything tyrewatch needs is present and healthy, 3 something it needs
is missing or unhealthy, 2 bad usage, config or LOG (one line naming it), 1 a runtime
failure (the bus cannot be opened).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from tyrewatch.commands import load_config_or_usage, with_progress

if TYPE_CHECKING:
    from tyrewatch.config import Config
    from tyrewatch.diag.analysis import Report

HELP = "bus diagnostics of a recording or of the live bus: what tyrewatch needs, and how healthy it is"
EPILOG = """\
LOG formats as for `tyrewatch replay` (.log, .asc, .blf, .mcap, optionally .gz). Without
LOG, --config is required and its [bus] is listened to; nothing is ever sent. Without a
config, a LOG is read at 500 kbit/s and with no pinned sensor-node address.
exit status: 0 healthy, 3 something tyrewatch needs is missing or unhealthy,
2 bad usage, config or log, 1 runtime failure (the bus cannot be opened)"""
DEFAULT_SECONDS = 10.0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("diag", help=HELP, description=HELP + ".", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", type=Path, nargs="?", metavar="LOG", help="a recording (omit to listen live)")
    p.add_argument("--config", type=Path, metavar="F", help="the config: bus, bit rate, sensor-node address")
    p.add_argument("--seconds", type=float, metavar="N",
                   help=f"live: listen this long (default {DEFAULT_SECONDS:g} s)")
    p.add_argument("--json", action="store_true", help="print the report as JSON (see --schema)")
    p.add_argument("--schema", action="store_true", help="print the JSON Schema of --json and exit")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from tyrewatch.cli import UsageError
    from tyrewatch.diag.report_schema import schema_text

    if args.schema:
        print(schema_text(), end="")
        return 0
    if args.log is not None and args.seconds is not None:
        raise UsageError("--seconds: only when listening to a live bus (without LOG)")
    if args.log is None and args.config is None:
        raise UsageError("give a LOG to analyse, or --config F to listen to its bus")
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise UsageError(f"--seconds {args.seconds:g}: must be more than 0")
    config = load_config_or_usage(args.config) if args.config is not None else None
    if args.log is not None:
        report = _from_log(args.log, config)
    else:
        assert config is not None
        live = _live(config, args.seconds or DEFAULT_SECONDS)
        if live is None:
            return 1
        report = live
    _print(report, args.json)
    return report.exit_status




def _from_log(path: Path, config: Config | None) -> Report:
    from tyrewatch.cli import UsageError
    from tyrewatch.diag.analysis import Analyzer
    from tyrewatch.logs import LogError, open_log

    try:
        source = open_log(path)
    except LogError as exc:
        raise UsageError(str(exc)) from None
    analyzer = Analyzer(config)
    analyzer.feed_all(with_progress(source, f"reading {path.name}"))
    stats = source.stats
    if not analyzer.load.frames and not analyzer.load.error_frames:
        raise UsageError(f"{path}: no CAN frames found ({stats.describe(source.unit)})")
    log = {"format": source.format, "frames": stats.frames, "clean": stats.clean(),
           "describe": stats.describe(source.unit), "problems": list(stats.problems)}
    return analyzer.report({"kind": "log", "path": str(path)}, log=log)


def _live(config: Config, seconds: float) -> Report | None:
    from tyrewatch.diag.analysis import Analyzer
    from tyrewatch.diag.live import BusOpenError, listen

    analyzer = Analyzer(config)
    try:
        end = listen(config.bus, seconds, analyzer, progress=sys.stderr.isatty())
    except BusOpenError as exc:
        print(f"tyrewatch diag: error: {exc}", file=sys.stderr)
        return None
    bus = config.bus
    return analyzer.report({"kind": "live", "interface": bus.interface, "channel": str(bus.channel),
                            "seconds": seconds}, end=end)


def _print(report: Report, as_json: bool) -> None:
    if as_json:
        json.dump(report.to_json(), sys.stdout, indent=1, allow_nan=False)
        sys.stdout.write("\n")
        return
    from rich.console import Console

    from tyrewatch.diag.render import render

    # Piped output keeps whole table rows: rich would wrap them at 80 columns.
    console = Console(width=None if sys.stdout.isatty() else 170, soft_wrap=False)
    for part in render(report):
        console.print(part)
        console.print()
