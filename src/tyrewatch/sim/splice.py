"""Two simulated drives spliced into one recording: a change the simulator cannot drive.

The simulator's masses are fixed for a run. Two runs of the same drive with different
loads (stop_go and stop_go_part: the same frame timing) spliced while the truck stands
are its load changing at that instant: a trailer unloaded at a stop
(tests/estimator/test_stop_and_go.py, bench/hitch_and_loads.py).
"""

from __future__ import annotations

import shutil
from pathlib import Path


def splice_drives(first: Path, second: Path, out: Path, after_s: float) -> Path:
    """``first``'s simulated folder until AFTER_S s past its first frame, ``second``'s from
    then on: drive.log (candump -L lines) and truth.csv, with ``first``'s vehicle.toml, in
    OUT. The two must be the same drive (the same frame timing), e.g. stop_go and
    stop_go_part: then the splice is the truck's load changing at that instant, which the
    simulator, whose masses are fixed, cannot drive."""

    def stamp(line: str) -> float:  # "(seconds) can0 ID#DATA"
        return float(line[1:line.index(")")])

    out.mkdir(parents=True)
    seam = stamp((first / "drive.log").read_text()) + after_s
    seam_ns = round(seam * 1e9)
    with open(out / "drive.log", "w") as f:
        for src, before in ((first, True), (second, False)):
            f.writelines(line for line in (src / "drive.log").read_text().splitlines(keepends=True)
                         if (stamp(line) < seam) == before)
    with open(out / "truth.csv", "w") as f:
        for src, before in ((first, True), (second, False)):
            head, *rows = (src / "truth.csv").read_text().splitlines(keepends=True)
            if before:
                f.write(head)
            f.writelines(r for r in rows if (int(r.split(",", 1)[0]) < seam_ns) == before)
    shutil.copy(first / "vehicle.toml", out / "vehicle.toml")
    return out
