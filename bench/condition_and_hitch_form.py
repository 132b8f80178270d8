"""Two numbers the paper argues about, measured along each manoeuvre.

    python bench/condition_and_hitch_form.py [--out DIR]

1. The condition number of the (row-scaled) nine-equation system the explicit
   inversion solves each cycle: median and max along the run.
2. What the paper's hitch-moment form of the tractor's yaw equation costs: with the
   simulator's true forces and accelerations, the RMS error of the tractor yaw
   balance written about the CoG (exact) and about the hitch with Iz = I_cog + M1·lh²
   (the paper's eqs. 3-4, which assume no lateral acceleration at the hitch), and the
   error each gives on Ffy when solved for it.
"""

from __future__ import annotations

import argparse
import math
import tomllib
from pathlib import Path

import numpy as np

from tyrewatch.cli import main as cli
from tyrewatch.estimator import dynamics as dyn
from tyrewatch.estimator.observer import row_scale
from tyrewatch.sim.bundle import is_current
from tyrewatch.sim.output import read_truth_csv
from tyrewatch.sim.scenarios import SCENARIOS

FORCES = ("fx_front", "fx_rear", "fx_trailer", "fy_front", "fy_rear", "fy_trailer", "fx_hitch", "fy_hitch")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/accuracy"))
    args = ap.parse_args()
    print("| scenario | cond median | cond max | yaw balance RMS, CoG form (N m) | hitch form (N m) "
          "| Ffy error, CoG form | hitch form |")
    print("|---|---|---|---|---|---|---|")
    for name in sorted(SCENARIOS):
        folder = args.out / name
        if not is_current(folder, name):  # missing, or simulated for another truck description
            cli(["simulate", name, "--out", str(folder), "--quiet"])
        cfg = tomllib.loads((folder / "vehicle.toml").read_text())
        p = dyn.RigidParams.from_config(cfg["tractor"], cfg["trailer"])
        scale = row_scale(p)
        tr = read_truth_csv(folder / "truth.csv")
        s = slice(200, None)
        conds, exact, paper, e_exact, e_paper = [], [], [], [], []
        r1 = tr["yaw_rate_tractor"]
        r1_dot = np.gradient(r1, 0.01)
        for i in range(200, len(r1)):
            d, th = tr["road_wheel_angle"][i], tr["articulation"][i]
            A = dyn.system_matrix(d, th, p)
            conds.append(np.linalg.cond(A / scale[:, None]))
            f = np.array([tr[k][i] for k in FORCES])
            rhs_exact = p.iz1 * r1_dot[i]
            row, inertia = dyn.paper_hitch_yaw_row(d, p)
            rhs_paper = inertia * r1_dot[i]
            exact.append(A[0] @ f - rhs_exact)
            paper.append(row @ f - rhs_paper)
            # Solved for Ffy with everything else true: error = residual / coefficient.
            e_exact.append((A[0] @ f - rhs_exact) / (p.lf * math.cos(d)))
            e_paper.append((row @ f - rhs_paper) / ((p.lf + p.lh) * math.cos(d)))
        rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
        peak = np.abs(tr["fy_front"][s]).max()
        print(f"| {name} | {np.median(conds):.1f} | {np.max(conds):.1f} | {rms(exact):.0f} "
              f"| {rms(paper):.0f} | {100 * rms(e_exact) / peak:.1f} % | {100 * rms(e_paper) / peak:.1f} % |")


if __name__ == "__main__":
    main()
