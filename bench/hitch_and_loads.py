"""The figures of docs/model.md on the hitch's x row, the dampers' jacking and the stop.

    python bench/hitch_and_loads.py [--out DIR] [--scenarios dlc ...] [--quick]

From the simulator's recordings (simulated into DIR when missing or made for another
truck), replayed through the estimator as ``tyrewatch replay`` does:

1. **The hitch's x row** (docs/model.md § 2): the longitudinal hitch force's RMS error
   (kN, after 2 s) with the row's weight w set by the masses' rule (the default), 0, 0.2
   and 1, and with w = 1 and no drag areas (the estimator before 2026-12-25); the ratio
   of each to the default, measured in the same run.
2. **The dampers' jacking** (§ 4), on the rough-road drives: each axle's mean damper
   force as its bellows' mean |Δp/Δt| gives it (½(c_bump − c_rebound)·A·|ṗ|/k a side,
   over 0.3-10 s), against the simulator's truth over the same span; and the trailer's
   weighing (the first, after 1 s, and the load averages at the drive's end) against its
   mass.
3. **The stop** of stop_go (docs/reliability.md item 7): the longitudinal forces' RMS
   error from 0.5 s before the truck is at rest to 1 s after, in % of their peak in the
   braking, and standing.
4. **A trailer unloaded at the stop** (docs/model.md § 4): stop_go spliced with
   stop_go_part 5 s into the standstill (``tyrewatch.sim.splice``): when the estimate
   leaves *valid* after the splice, when it is valid again, the weighed mass against the
   part load's, and whether it was ever in fault.
"""

from __future__ import annotations

import argparse
import shutil
import tomllib
from pathlib import Path
from typing import Any

import can
import numpy as np

from tyrewatch.cli import main as cli
from tyrewatch.estimator import payload
from tyrewatch.estimator.core import State
from tyrewatch.evaluate import replay, rms
from tyrewatch.j1939.codec import InputDecoder
from tyrewatch.sim.output import scenario_vehicle_toml
from tyrewatch.sim.scenarios import SCENARIOS, SIMULATED
from tyrewatch.sim.splice import splice_drives
from tyrewatch.sim.vehicle import default_truck

WEIGHTS: tuple[tuple[str, float | None, bool], ...] = (
    ("masses' rule", None, True), ("w = 0", 0.0, True), ("w = 0.2", 0.2, True), ("w = 1", 1.0, True),
    ("w = 1, no drag", 1.0, False))
AXLES = (("front", "FrontAxle"), ("rear", "RearAxle"), ("trailer1", "Axle1"), ("trailer2", "Axle2"),
         ("trailer3", "Axle3"))
LONGITUDINAL = ("fx_front", "fx_rear", "fx_trailer", "fx_hitch")
STOP, DRIVE_OFF = 9.9, 34.9  # s: stop_go comes to rest, and drives off
UNLOADED = STOP + 5.0  # s: the splice, as in tests/estimator/test_stop_and_go.py


def simulated(out: Path, name: str) -> Path:
    """``out/name``, simulated unless it holds this truck's run already."""
    folder = out / name
    s = SIMULATED[name]
    expected = scenario_vehicle_toml(s, default_truck(s.payload))
    toml = folder / "vehicle.toml"
    if not ((folder / "drive.log").exists() and toml.exists() and toml.read_text() == expected):
        cli(["simulate", name, "--out", str(folder), "--quiet"])
    return folder


def without_drag(folder: Path, tmp: Path) -> Path:
    text = (folder / "vehicle.toml").read_text()
    path = tmp / f"{folder.name}-no-drag.toml"
    kept = (line for line in text.splitlines(keepends=True) if not line.startswith("drag_area"))
    path.write_text("".join(kept))
    return path


def hitch_rows(folder: Path, tmp: Path) -> list[float]:
    out = []
    for _, w, drag in WEIGHTS:
        config = None if drag else without_drag(folder, tmp)
        r = replay(folder, config=config, hitch_x_weight=w)
        out.append(rms(r.errors("fx_hitch")) / 1000.0)
    return out


def jacking(folder: Path) -> list[tuple[str, float, float]]:
    """(axle, mean damper force from the bellows, the truth's), N, both sides together."""
    cfg = tomllib.loads((folder / "vehicle.toml").read_text())
    axles = {a["name"]: a for a in cfg["axle"]}
    dec = InputDecoder()
    series: dict[str, list[tuple[float, float]]] = {}
    t0 = None
    for msg in can.LogReader(str(folder / "drive.log")):
        d = dec.decode(msg)
        if d is None:
            continue
        t0 = d.timestamp if t0 is None else t0
        if d.timestamp - t0 > 10.0:
            break
        for key, v in d.values.items():
            if "Bellow" in key and v is not None and d.timestamp - t0 >= 0.3:
                series.setdefault(key, []).append((d.timestamp, v))
    truth = np.genfromtxt(folder / "truth.csv", delimiter=",", names=True)
    t = (truth["time_ns"] - truth["time_ns"][0]) / 1e9
    span = (t >= 0.3) & (t <= 10.0)
    out = []
    for name, label in AXLES:
        a = axles[name]
        est = 0.0
        for side in ("Left", "Right"):
            key = next(k for k in series if label in k and side in k)
            s = np.array(series[key])
            rate = np.abs(np.diff(s[:, 1])) * 1000.0 * a["bellow_area"] / np.diff(s[:, 0])
            est += 0.5 * (a["damper_bump"] - a["damper_rebound"]) * float(np.mean(rate)) / a["spring_rate"]
        out.append((name, est, float(np.mean(truth[f"damper_force_{name}"][span]))))
    return out


def weighings(folder: Path) -> tuple[float, float, float]:
    """(first weighing, load averages at the end, trailer mass), kg."""
    weighed: list[Any] = []
    weigh = payload.weigh

    def recorded(*args: Any) -> Any:
        weighed.append(weigh(*args))
        return weighed[-1]

    payload.weigh = recorded
    try:
        r = replay(folder)
    finally:
        payload.weigh = weigh
    est = r.estimator
    assert est is not None
    loads = est.checks.measured_loads()
    end = weigh(*loads, est.p.rigid).mass if loads is not None else float("nan")
    return (weighed[0].mass if weighed else float("nan")), end, float(r.config["trailer"]["mass"])


def stop_figures(folder: Path) -> list[tuple[str, float, float]]:
    """(force, RMS around the stop in % of its braking peak, RMS standing in N)."""
    r = replay(folder)
    t = np.arange(len(r.state)) * 0.01
    stopping = (t > STOP - 0.5) & (t < STOP + 1.0)
    standing = (t > STOP + 1.0) & (t < DRIVE_OFF - 0.5)
    braking = (t > 3.0) & (t < STOP)
    out = []
    for name in LONGITUDINAL:
        err = r.estimate[name] - r.truth[name]
        peak = float(np.max(np.abs(r.truth[name][braking])))
        out.append((name, 100.0 * float(np.sqrt(np.nanmean(err[stopping] ** 2))) / peak,
                    float(np.sqrt(np.nanmean(err[standing] ** 2)))))
    return out


def unloading(out: Path, tmp: Path) -> tuple[float, float, float, float, bool]:
    """(s from the splice to not valid, to valid again, weighed kg, part load kg, any fault)."""
    folder = tmp / "unloaded"
    if folder.exists():
        shutil.rmtree(folder)
    splice_drives(simulated(out, "stop_go"), simulated(out, "stop_go_part"), folder, UNLOADED)
    r = replay(folder)
    t = np.arange(len(r.state)) * 0.01
    off = t[(r.state != State.VALID) & (t > UNLOADED)]
    est = r.estimator
    assert est is not None
    part = tomllib.loads((out / "stop_go_part" / "vehicle.toml").read_text())["trailer"]["mass"]
    lost = float(off.min() - UNLOADED) if off.size else float("nan")
    back = float(off.max() + 0.01 - UNLOADED) if off.size else float("nan")
    return lost, back, est.p.rigid.m2, float(part), bool(np.any(r.state == State.FAULT))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--scenarios", nargs="*", default=sorted(SCENARIOS))
    ap.add_argument("--quick", action="store_true", help="dlc and straight_rough only")
    args = ap.parse_args()
    names = ["dlc", "straight_rough"] if args.quick else args.scenarios
    tmp = args.out / "hitch-and-loads"
    tmp.mkdir(parents=True, exist_ok=True)

    if names:
        print("## 1. The hitch's x row: fx_hitch RMS error after 2 s, kN (÷ the default)\n")
        print("| scenario | " + " | ".join(label for label, _, _ in WEIGHTS) + " |")
        print("|---" * (len(WEIGHTS) + 1) + "|")
    for name in names:
        kn = hitch_rows(simulated(args.out, name), tmp)
        print(f"| {name} | " + " | ".join(f"{v:.2f} ({v / kn[0]:.2f}×)" for v in kn) + " |", flush=True)

    rough = [n for n in names if SCENARIOS[n].road_class]
    if rough:
        print("\n## 2. The dampers' jacking on the rough road (both sides, 0.3-10 s), N: bellows / truth\n")
        print("| scenario | " + " | ".join(a for a, _ in AXLES) + " | weighed at 1 s | at the end | mass |")
        print("|---" * (len(AXLES) + 4) + "|")
        for name in rough:
            folder = simulated(args.out, name)
            cells = [f"{e:.0f} / {tr:.0f}" for _, e, tr in jacking(folder)]
            first, end, mass = weighings(folder)
            print(f"| {name} | " + " | ".join(cells) + f" | {first:.0f} ({100 * (first / mass - 1):+.2f} %)"
                  f" | {end:.0f} ({100 * (end / mass - 1):+.2f} %) | {mass:.0f} |", flush=True)

    print("\n## 3. stop_go: longitudinal RMS error, 0.5 s before rest to 1 s after (% of the braking peak); "
          "standing (N)\n")
    print("| force | around the stop | standing |")
    print("|---|---|---|")
    for name, pct, n in stop_figures(simulated(args.out, "stop_go")):
        print(f"| {name} | {pct:.1f} % | {n:.0f} |")

    lost, back, kg, part, fault = unloading(args.out, tmp)
    print(f"\n## 4. Unloaded at the stop ({UNLOADED:.1f} s): not valid from {lost:.2f} s after the splice, "
          f"valid again from {back:.2f} s; weighed {kg:.0f} kg against {part:.0f} kg "
          f"({100 * (kg / part - 1):+.2f} %); {'a fault' if fault else 'no fault'}")


if __name__ == "__main__":
    main()
