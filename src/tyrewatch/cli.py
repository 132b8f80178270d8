"""The ``tyrewatch`` console script.

Exit status: 0 success, 2 bad usage or bad input (one line naming the problem),
1 runtime failure (INTERFACE.md section 4).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from tyrewatch import __version__
from tyrewatch.commands import batch, check_config, diag, monitor, replay, report, run, simulate

COMMANDS = (run, replay, simulate, report, diag, monitor, check_config, batch)


class UsageError(Exception):
    """Bad usage or bad input: reported in one line, exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tyrewatch",
        description="Tyre, hitch and vertical force estimation for tractor + semi-trailer trucks.",
    )
    parser.add_argument("--version", action="version", version=f"tyrewatch {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except UsageError as exc:
        print(f"tyrewatch {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tyrewatch {args.command}: interrupted", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"tyrewatch {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
