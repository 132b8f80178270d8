"""``tyrewatch batch``: many recordings through the replay on dask.distributed (docs/fleet.md).

One module per job:

- ``inputs``: which recordings the command line names (files, folders, globs, fsspec
  URLs) and the truck each belongs to;
- ``store``: the output folder: where each recording's results live, keyed by content
  and settings, written so that a half-finished task leaves nothing that looks done;
- ``estimates``: one recording through the same replay as ``tyrewatch replay``, into a
  Parquet table with truth.csv's column names;
- ``summary``: the trip figures of one recording, from its estimates (pure numpy);
- ``task``: what one Dask task does with one recording, failures included;
- ``cluster``: the Dask client (a LocalCluster or a scheduler address) and the progress bar;
- ``table`` and ``report``: the fleet table (Parquet + CSV) and its figure.
"""
