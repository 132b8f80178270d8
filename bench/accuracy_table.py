"""The side-by-side accuracy table of docs/accuracy.md.

    python bench/accuracy_table.py [--out DIR] [--scenarios dlc ...] [--methods ...]

Simulates each bundled scenario (seed 0, into DIR, reused if already there), replays
it through the estimator with each method, and prints per scenario and method the RMS
and max error after 2 s of every output (vertical forces in % of that wheel's static
load, longitudinal and lateral in % of the peak, LTR absolute), the share of valid
cycles, the cost per cycle, and for the explicit inversion the condition number of the
scaled nine-equation system along the manoeuvre.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from tyrewatch.cli import main as cli
from tyrewatch.evaluate import replay, summary
from tyrewatch.sim.bundle import is_current
from tyrewatch.sim.scenarios import SCENARIOS

METHODS = ("super_twisting", "smo", "kalman", "least_squares")
GROUPS = {
    "longitudinal": ("fx_front", "fx_rear", "fx_trailer", "fx_hitch"),
    "lateral": ("fy_front", "fy_rear", "fy_trailer", "fy_hitch"),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/accuracy"))
    ap.add_argument("--scenarios", nargs="*", default=sorted(SCENARIOS))
    ap.add_argument("--methods", nargs="*", default=list(METHODS))
    args = ap.parse_args()
    for name in args.scenarios:
        folder = args.out / name
        if not is_current(folder, name):  # missing, or simulated for another truck description
            cli(["simulate", name, "--out", str(folder), "--quiet"])
        print(f"\n## {name}\n")
        print("| method | valid % | µs/cycle | " + " | ".join(
            n.replace("_", " ") for n in (*GROUPS["longitudinal"], *GROUPS["lateral"]))
              + " | fz worst wheel | LTR tractor / trailer |")
        print("|---" * 13 + "|")
        for method in args.methods:
            t0 = time.perf_counter()
            run = replay(folder, method=method)
            cost = (time.perf_counter() - t0) / len(run.state) * 1e6
            s = summary(run)
            cells = [f"{s[n][0]:.1f} / {s[n][1]:.0f}" for n in (*GROUPS["longitudinal"], *GROUPS["lateral"])]
            fz = [k for k in s if k.startswith("fz_")]
            worst = max(fz, key=lambda k: s[k][1])
            print(f"| {method} | {100 * np.mean(run.state == 2):.1f} | {cost:.0f} | " + " | ".join(cells)
                  + f" | {worst[3:]} {s[worst][0]:.1f} / {s[worst][1]:.1f} | "
                  f"{s['ltr_tractor'][0]:.3f} / {s['ltr_trailer'][0]:.3f} |")


if __name__ == "__main__":
    main()
