"""``tyrewatch replay LOG --config F``: the estimator over a recording, timed by the log.

Deterministic: the estimates depend only on the frames and their timestamps (the
pipeline of ``tyrewatch run``, stepped on the log's 10 ms grid), so the same LOG and
config give byte-identical ``--csv`` and ``--mcap`` files. ``--to-bus`` instead plays
LOG onto the configured bus at the pace it was recorded.

Exit status (INTERFACE.md section 4): 0 done (also when damaged parts of LOG were
skipped: the summary says how much), 2 bad usage, config or LOG (one line naming it),
1 a runtime failure (an output that cannot be written, the bus).
"""

from __future__ import annotations

import argparse
import io
import math
import shlex
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import IO, TYPE_CHECKING

from tyrewatch.commands import load_config_or_usage, with_progress

if TYPE_CHECKING:
    import can

    from tyrewatch.config import Config
    from tyrewatch.estimator.core import Estimate
    from tyrewatch.logs import LogSource
    from tyrewatch.pipeline import Pipeline
    from tyrewatch.summary import Summary

HELP = "run the estimator over a recorded log (deterministic), or play it onto the bus"
EPILOG = """\
LOG formats, by suffix: candump -L .log, Vector .asc and .blf, a tyrewatch .mcap (its
/can/frames topic); each may be gzipped (.log.gz ...). Damaged or cut logs are read as
far as they go and the summary says what was skipped. Frames a log marks as sent (Tx)
are not inputs: they are neither estimated from nor played onto the bus.
exit status: 0 done, 2 bad usage, config or log, 1 runtime failure"""
SKIP_GAP_S = 60.0  # --to-bus: pauses longer than this in the log are cut to this
MAX_SEND_FAILURES = 100  # --to-bus: this many in a row means the bus is gone


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("replay", help=HELP, description=HELP + ".", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", type=Path, metavar="LOG", help="the recording")
    p.add_argument("--config", required=True, type=Path, metavar="F",
                   help="the vehicle (and, for --to-bus, the bus) config")
    p.add_argument("--mcap", type=Path, metavar="OUT",
                   help="write the estimate log (INTERFACE.md section 5) to OUT")
    p.add_argument("--csv", type=Path, metavar="OUT",
                   help="write time_ns, the estimates (truth.csv's names; empty when not valid) "
                        "and state, one row per cycle")
    p.add_argument("--segment-seconds", type=float, metavar="S",
                   help="with --mcap: a new MCAP file every S seconds of log time "
                        "(OUT-0001.mcap, OUT-0002.mcap ...)")
    p.add_argument("--to-bus", action="store_true",
                   help="play LOG onto the [bus] of the config in real time (pauses over "
                        f"{SKIP_GAP_S:.0f} s are shortened); estimates nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from tyrewatch.cli import UsageError
    from tyrewatch.logs import LogError, open_log

    _check_options(args)
    config = load_config_or_usage(args.config)
    try:
        source = open_log(args.log)
    except LogError as exc:
        raise UsageError(str(exc)) from None
    for out in (args.csv, args.mcap):
        if out is not None and _same_file(out, args.log):
            raise UsageError(f"{out}: is LOG itself; choose another output file")
    if args.to_bus and not config.bus.transmit:
        raise UsageError(f"{args.config}: bus.transmit is false (listen only): --to-bus would send frames")
    frames = iter(with_progress(source, f"{'playing' if args.to_bus else 'replaying'} {args.log.name}",
                                enabled=not args.quiet))
    # Before any output file or the bus is opened: a log with no frame is bad input.
    first = next(frames, None)
    if first is None:
        raise UsageError(f"{args.log}: no CAN frames found ({source.stats.describe(source.unit)})")
    if args.to_bus:
        return _play(args, config, source, _chain(first, frames))
    return _estimate(args, config, source, _chain(first, frames))


def _check_options(args: argparse.Namespace) -> None:
    from tyrewatch.cli import UsageError

    if args.to_bus:
        given = [o for o, v in (("--mcap", args.mcap), ("--csv", args.csv),
                                ("--segment-seconds", args.segment_seconds)) if v is not None]
        if given:
            raise UsageError(f"{', '.join(given)}: not with --to-bus (it only plays the log)")
    if args.segment_seconds is not None:
        if args.mcap is None:
            raise UsageError("--segment-seconds: needs --mcap")
        if not (math.isfinite(args.segment_seconds) and args.segment_seconds > 0):
            raise UsageError(f"--segment-seconds {args.segment_seconds}: must be more than 0")
    for option, out in (("--csv", args.csv), ("--mcap", args.mcap)):
        if out is not None and out.is_dir():
            raise UsageError(f"{option} {out}: is a folder; give a file name")
    if args.csv is not None and args.mcap is not None and _same_file(args.csv, args.mcap):
        raise UsageError(f"--csv and --mcap: both are {args.csv}")


def _same_file(a: Path, b: Path) -> bool:
    return a.resolve() == b.resolve()




def _chain(first: can.Message, rest: Iterator[can.Message]) -> Iterator[can.Message]:
    yield first
    yield from rest


# ------------------------------------------------------------------------- estimating


def _command_line(args: argparse.Namespace) -> str:
    """The command as tyrewatch understood it (so a rerun logs the same text however it
    was started)."""
    words = ["tyrewatch", "replay", str(args.log), "--config", str(args.config)]
    for option, value in (("--mcap", args.mcap), ("--csv", args.csv),
                          ("--segment-seconds", args.segment_seconds)):
        if value is not None:
            words += [option, f"{value:g}" if isinstance(value, float) else str(value)]
    if args.quiet:
        words.append("--quiet")
    return shlex.join(words)


def _estimate(args: argparse.Namespace, config: Config, source: LogSource,
              frames: Iterator[can.Message]) -> int:
    from tyrewatch import __version__
    from tyrewatch.mcaplog import EstimateLog
    from tyrewatch.pipeline import replay_frames, replay_pipeline
    from tyrewatch.summary import Summary

    csv = _CsvWriter(args.csv) if args.csv is not None else None
    log = None
    sent_in_log = 0

    def inputs() -> Iterator[can.Message]:
        nonlocal sent_in_log
        for msg in frames:
            if not msg.is_rx:
                sent_in_log += 1
            yield msg

    try:
        if args.mcap is not None:
            log = EstimateLog(args.mcap, metadata={"version": __version__, "config": config.source_text,
                                                   "command_line": _command_line(args)},
                              segment_seconds=args.segment_seconds)
        pipeline = replay_pipeline(config, log)
        summary = Summary(pipeline.period_ns)
        for t_ns, estimate in replay_frames(inputs(), pipeline):
            summary.add(t_ns, estimate, pipeline.erratic_names())
            if csv is not None:
                csv.row(t_ns, estimate)
    except BaseException:
        if csv is not None:
            csv.abandon()
        raise
    finally:
        if log is not None:
            log.close()
    if csv is not None:
        csv.finish()
    if log is not None and (log.error is not None or log.dropped):
        print(f"tyrewatch replay: error: {args.mcap}: {log.dropped} messages not written "
              f"({log.error or 'a write failed'})", file=sys.stderr)
        return 1
    if not args.quiet:
        for line in _report(args, source, pipeline, summary, sent_in_log):
            print(line)
    return 0


def _report(args: argparse.Namespace, source: LogSource, pipeline: Pipeline, summary: Summary,
            sent_in_log: int) -> list[str]:
    from tyrewatch.replay import MAX_SILENCE_NS
    from tyrewatch.summary import decoder_lines

    stats = source.stats
    span = ""
    if summary.first_ns is not None and summary.last_ns is not None:
        span = f", {_utc(summary.first_ns)} to {_utc(summary.last_ns)}"
    lines = [f"replay {args.log}: {summary.seconds:.2f} s{span}"]
    lines += decoder_lines(stats.frames, pipeline.decoder.decoded, pipeline.decoder.counters)
    if sent_in_log:
        lines[-2] += f" ({sent_in_log} marked sent in the log: not inputs)"
    lines.append(f"  skipped      {stats.describe(source.unit)}")
    lines += [f"               {p}" for p in stats.problems]
    if pipeline.silences:
        cut = sum(b - a for a, b in pipeline.silences) / 1e9
        longest = max(pipeline.silences, key=lambda s: s[1] - s[0])
        lines.append(f"  silences     {len(pipeline.silences)} without frames for over "
                     f"{MAX_SILENCE_NS / 1e9:g} s: {cut:.1f} s of cycles not computed (the longest "
                     f"{(longest[1] - longest[0]) / 1e9:.1f} s from {_utc(longest[0])})")
    lines += summary.lines()
    return lines


def _utc(t_ns: int) -> str:
    return time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(t_ns // 1_000_000_000)) + \
        f".{t_ns % 1_000_000_000 // 1_000_000:03d} UTC"


class _CsvWriter:
    """time_ns, the estimates under truth.csv's names and order, state; written to a
    side file and moved into place at the end, so a failed run leaves no half file."""

    def __init__(self, path: Path) -> None:
        from tyrewatch.j1939.codec import STATES
        from tyrewatch.sim.output import ESTIMATE_NAMES  # the layout of truth.csv

        self.path = path
        self.names = ESTIMATE_NAMES
        self.states = STATES
        self.tmp = path.with_name(path.name + ".partial")
        from tyrewatch.mcaplog import create_private

        # Mode 0640 at most, as the MCAP log: the side file becomes the CSV by rename.
        self.file: IO[str] = io.TextIOWrapper(create_private(self.tmp), encoding="ascii", newline="\n")
        self.file.write(",".join(("time_ns", *ESTIMATE_NAMES, "state")) + "\n")

    def row(self, t_ns: int, e: Estimate) -> None:
        values = e.values
        fields = [str(t_ns)]
        for name in self.names:
            v = values.get(name)
            # %.7g as truth.csv: fixed, so reruns are byte-identical; empty = not valid.
            fields.append("" if v is None or not math.isfinite(v) else f"{v:.7g}")
        fields.append(self.states[int(e.state)])
        self.file.write(",".join(fields) + "\n")

    def finish(self) -> None:
        self.file.close()
        self.tmp.replace(self.path)

    def abandon(self) -> None:
        self.file.close()
        self.tmp.unlink(missing_ok=True)


# ------------------------------------------------------------------------------ bus


def _play(args: argparse.Namespace, config: Config, source: LogSource, frames: Iterator[can.Message]) -> int:
    import can

    bus_cfg = config.bus
    try:
        bus = can.Bus(interface=bus_cfg.interface, channel=bus_cfg.channel, bitrate=bus_cfg.bitrate)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        print(f"tyrewatch replay: error: cannot open {bus_cfg.interface} {bus_cfg.channel}: {exc}",
              file=sys.stderr)
        return 1
    skipped = sent = failed = in_a_row = 0
    first_error = ""

    def playable() -> Iterator[can.Message]:
        nonlocal skipped
        for msg in frames:
            if not msg.is_rx or msg.is_error_frame:
                skipped += 1  # our own recorded outputs, and error frames no one can send
                continue
            # A new frame, without the log's channel: socketcan would send a frame that
            # names a channel to that interface, whatever the config says.
            yield can.Message(timestamp=msg.timestamp, arbitration_id=msg.arbitration_id,
                              is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
                              is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch,
                              error_state_indicator=msg.error_state_indicator, dlc=msg.dlc,
                              data=msg.data)

    started = time.perf_counter()
    first_t = last_t = None
    try:
        for msg in can.MessageSync(playable(), timestamps=True, skip=SKIP_GAP_S):
            first_t = msg.timestamp if first_t is None else first_t
            last_t = msg.timestamp
            try:
                bus.send(msg)
            except can.CanError as exc:
                failed += 1
                in_a_row += 1
                first_error = first_error or str(exc)
                if in_a_row >= MAX_SEND_FAILURES:
                    print(f"tyrewatch replay: error: {bus_cfg.interface} {bus_cfg.channel}: "
                          f"{in_a_row} sends failed in a row ({exc})", file=sys.stderr)
                    return 1
                continue
            sent += 1
            in_a_row = 0
    finally:
        bus.shutdown()
    elapsed = time.perf_counter() - started
    stats = source.stats
    if not args.quiet:
        span = (last_t - first_t) if first_t is not None and last_t is not None else 0.0
        print(f"played {args.log} onto {bus_cfg.interface} {bus_cfg.channel}: {sent} frames in "
              f"{elapsed:.2f} s (the log spans {span:.2f} s)")
        print(f"  frames       {stats.frames} read, {skipped} not played (sent in the log, or error frames)")
        print(f"  skipped      {stats.describe(source.unit)}")
        for p in stats.problems:
            print(f"               {p}")
    if failed:
        print(f"tyrewatch replay: error: {failed} of {sent + failed} frames could not be sent "
              f"(first: {first_error})", file=sys.stderr)
        return 1
    return 0
