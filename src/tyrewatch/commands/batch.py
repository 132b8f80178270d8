"""``tyrewatch batch INPUTS... --config F --out DIR``: many recordings on a Dask cluster.

Each recording is one task running the replay of ``tyrewatch replay`` (the same
functions, so its estimates are byte for byte those of a replay on one machine), then
its trip summary; the fleet table and report gather them. docs/fleet.md has the fields,
the figures and how to use a real cluster.

Exit status (INTERFACE.md section 4): 0 the batch ran and its table is written (also
when some recordings failed for a reason of their own: a damaged or empty file; the
table says which and why), 2 bad usage, config or INPUT (one line naming it), 1 a
runtime failure: the cluster cannot be started or reached, DIR cannot be written, or a
recording failed for a runtime reason (retried by the next run).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tyrewatch.commands import load_config_or_usage

HELP = "replay many recordings on a Dask cluster: estimates, trip summaries, a fleet table and report"
EPILOG = """\
INPUTS: files, folders (searched for .log .asc .blf .mcap, optionally .gz), glob patterns,
or fsspec URLs of them (s3://bucket/fleet/ with s3fs installed). DIR gets, per recording,
recordings/…/estimates.parquet and summary.json, and for the batch fleet.parquet,
fleet.csv and fleet.png. A re-run skips recordings already in DIR with the same content,
config and tyrewatch version. Failed recordings are rows with their reason.
exit status: 0 done, 2 bad usage, config or input, 1 runtime failure"""


def add_parser(sub: argparse._SubParsersAction) -> None:
    from tyrewatch.fleet.inputs import TRUCK_RULES

    p = sub.add_parser("batch", help=HELP, description=HELP + ".", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("inputs", nargs="+", metavar="INPUTS", help="recordings, folders, globs or URLs")
    p.add_argument("--config", required=True, type=Path, metavar="F",
                   help="the vehicle config every recording is replayed with (its [fleet] table: "
                        "legal axle limits, Fref)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder or fsspec URL, shared by the workers")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://host:8786); default: a LocalCluster on this machine")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the LocalCluster (default: one per CPU)")
    p.add_argument("--truck", choices=TRUCK_RULES, default="folder",
                   help="truck of a recording: the name of its folder (default), or its file name "
                        "up to the first '_' or '.'")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from tyrewatch.cli import UsageError
    from tyrewatch.fleet import cluster, inputs, report, table
    from tyrewatch.fleet.store import Store
    from tyrewatch.fleet.summary import Limits
    from tyrewatch.fleet.task import Job

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be 1 or more")
    if args.workers is not None and args.scheduler is not None:
        raise UsageError("--workers: not with --scheduler (the cluster has its own workers)")
    config = load_config_or_usage(args.config)
    out = _out_url(args.out)
    try:
        recordings = inputs.discover(args.inputs, args.truck)
    except inputs.InputError as exc:
        raise UsageError(str(exc)) from None
    store = Store(out)
    store.makedirs()
    jobs = [Job(r.source, out, config.source_text, str(args.config)) for r in recordings]
    say = (lambda line: None) if args.quiet else print
    try:
        with cluster.connect(args.scheduler, args.workers) as c:
            say(f"batch: {len(jobs)} recording{'s' if len(jobs) != 1 else ''} on {c.description}")
            say(f"  dashboard    {c.dashboard or 'none'}{_bokeh_note(c) if c.dashboard else ''}")
            sys.stdout.flush()
            results = cluster.run_jobs(c.client, jobs, progress=not args.quiet and sys.stderr.isatty())
    except cluster.ClusterError as exc:
        print(f"tyrewatch batch: error: {exc}", file=sys.stderr)
        return 1
    rows = table.rows_for(recordings, results)
    written = table.write(table.fleet_table(rows), store)
    store.write_bytes(report.PNG, report.png(rows, Limits.from_config(config.fleet)))
    written.append(store.path(report.PNG))
    for line in _report(results):
        say(line)
    say(f"  wrote        {', '.join(written)}")
    runtime = [r for r in rows if r.get("failure") == "runtime"]
    if runtime:
        print(f"tyrewatch batch: error: {len(runtime)} recording{'s' if len(runtime) != 1 else ''} failed "
              f"for a runtime reason (the next run tries again); first: {runtime[0]['source']}: "
              f"{runtime[0]['reason']}", file=sys.stderr)
        return 1
    return 0


def _out_url(text: str) -> str:
    """DIR as the workers reach it: a URL as given, a local folder made absolute."""
    from tyrewatch.cli import UsageError
    from tyrewatch.fleet.inputs import is_url

    if is_url(text):
        return text
    path = Path(text).expanduser().absolute()
    if path.exists() and not path.is_dir():
        raise UsageError(f"--out {text}: exists and is not a folder")
    return str(path)


def _bokeh_note(c: Any) -> str:
    if not c.local:  # the scheduler's machine may well have it
        return ""
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return " (its plots need bokeh on the scheduler: pip install bokeh)"
    return ""


def _report(results: list[dict[str, Any]]) -> list[str]:
    replayed = sum(1 for r in results if r.get("replayed") is True)
    skipped = sum(1 for r in results if r.get("replayed") is False)
    failures: dict[str, int] = {}
    for r in results:
        if r.get("status") != "done":
            failures[r.get("failure") or "runtime"] = failures.get(r.get("failure") or "runtime", 0) + 1
    n_failed = sum(failures.values())
    kinds = ", ".join(f"{k} {v}" for k, v in sorted(failures.items()))
    return [f"  recordings   {len(results) - n_failed} done, {n_failed} failed"
            + (f" ({kinds})" if kinds else ""),
            f"  replayed     {replayed}, skipped {skipped} (already in DIR)"]
