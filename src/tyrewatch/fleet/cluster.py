"""The Dask side of ``tyrewatch batch``: a client, one task per recording, a progress bar.

No scheduling of our own: each recording is one ``client.submit`` of
``tyrewatch.fleet.task.process`` and dask.distributed places, balances and restarts
them. Without a scheduler address the batch runs on a ``LocalCluster`` of worker
processes (the replay is pure Python: threads would share one core), one thread each,
its scheduler and dashboard on the loopback interface at ports the system picks, so
batches and other programs on one machine never fight over a port.
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from tqdm import tqdm

from tyrewatch.fleet.task import Job, failed, process


class ClusterError(Exception):
    """The cluster could not be started or reached; the message says which and why."""


@dataclass
class Cluster:
    client: Any  # distributed.Client
    description: str
    dashboard: str | None
    local: bool


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


@contextmanager
def connect(scheduler: str | None, workers: int | None) -> Iterator[Cluster]:
    """A client of the scheduler at ``scheduler``, or of a new LocalCluster of
    ``workers`` processes (default: one per CPU), closed on leaving."""
    import dask
    from distributed import Client, LocalCluster

    local = None
    try:
        if scheduler is None:
            n = workers or default_workers()
            local = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                 dashboard_address="127.0.0.1:0", silence_logs=logging.CRITICAL)
            client = Client(local)
            description = f"a LocalCluster of {n} worker process{'es' if n != 1 else ''}"
        else:
            client = Client(scheduler, timeout=dask.config.get("distributed.comm.timeouts.connect"))
            n = len(client.nthreads())
            description = f"the scheduler at {scheduler} ({n} worker{'s' if n != 1 else ''} now)"
    except (OSError, TimeoutError, ValueError, RuntimeError) as exc:
        if local is not None:
            local.close()
        where = f"the scheduler at {scheduler}" if scheduler else "a LocalCluster"
        raise ClusterError(f"cannot start or reach {where}: {type(exc).__name__}: {exc}") from None
    try:
        yield Cluster(client, description, _dashboard(client), local is not None)
    finally:
        client.close()
        if local is not None:
            local.close()


def _dashboard(client: Any) -> str | None:
    try:
        return client.dashboard_link if client.scheduler_info().get("services", {}).get("dashboard") else None
    except (KeyError, AttributeError, OSError):
        return None


def run_jobs(client: Any, jobs: Sequence[Job], progress: bool,
             on_result: Callable[[int, dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Every job's result row, in the order of ``jobs``; a task that Dask itself lost (a
    worker died, the connection broke) is a ``runtime`` failure."""
    from distributed import as_completed

    # Keys from the sources: readable on the dashboard, unique within the batch.
    keys = [f"tyrewatch-{i}-{hashlib.sha1(j.source.encode()).hexdigest()[:12]}" for i, j in enumerate(jobs)]
    futures = client.map(process, jobs, key=keys, pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    results: list[dict[str, Any] | None] = [None] * len(jobs)
    try:
        with tqdm(total=len(jobs), unit="recording", disable=not progress, desc="batch",
                  dynamic_ncols=True) as bar:
            # Results fetched by as_completed in the background, not one blocking call each.
            for future, result in as_completed(futures, with_results=True, raise_errors=False):
                i = index[future.key]
                row = result if isinstance(result, dict) else failed(
                    "runtime", f"the task was lost: {type(result).__name__}: {result}")
                results[i] = row
                if on_result is not None:
                    on_result(i, row)
                bar.update(1)
    finally:
        client.cancel([f for f in futures if not f.done()])
    return [r if r is not None else failed("runtime", "no result") for r in results]
