"""How far fault-free drives keep from the bellows' noise and sibling limits (plausibility.py).

    python bench/plausibility_margins.py [--out DIR] [--quick]

The figures docs/reliability.md (items 4 and 5, § The rough road) and the comments on
``BELLOW_NOISE_*`` and ``SIBLING_LIMIT_ROUGH`` quote. Each drive is replayed through the
estimator without any fault, and per cycle the checks' own state is read:

- **bellow noise**: the largest bellow's 2nd-difference RMS (kPa), while the limit in
  force is the smooth one and while it is the rough one, as a share of that limit; and
  the largest ratio of a bellow's RMS to the median bellow's on a road judged smooth
  (``BELLOW_NOISE_RATIO`` must stay above it);
- **siblings**: the largest low-passed deviation of a trailer bellow from its siblings
  (kPa) while the smooth limit is in force (``SIBLING_LIMIT``) and while the rough one is
  (``SIBLING_LIMIT_ROUGH``: a rough road and a manoeuvre).

Drives: the nine bundled scenarios (seed 0), straight_rough and sine_sweep_rough on
seed 1's road, stop_go, the trailer unloaded at once at its stop (stop_go spliced with
stop_go_part, ``tyrewatch.sim.splice``), and the smooth manoeuvres spliced into their
rough-road twins and back (a road turning rough mid-drive, which the simulator cannot
drive). ``--quick``: dlc, dlc_rough and the dlc → dlc_rough splice.
"""

from __future__ import annotations

import argparse
import math
import shutil
import statistics
import tomllib
from dataclasses import dataclass
from pathlib import Path

import can

from tyrewatch.cli import main as cli
from tyrewatch.estimator import plausibility
from tyrewatch.estimator.core import Estimator, EstimatorParams
from tyrewatch.replay import estimate_frames
from tyrewatch.sim.output import scenario_vehicle_toml
from tyrewatch.sim.scenarios import SCENARIOS, SIMULATED
from tyrewatch.sim.splice import splice_drives
from tyrewatch.sim.vehicle import default_truck

#: (first, second, seconds): the splices, a road turning rough or smooth mid-manoeuvre.
SPLICES = (("dlc", "dlc_rough", 8.0), ("dlc_rough", "dlc", 8.0),
           ("sine_sweep", "sine_sweep_rough", 12.0), ("step_steer_rough", "step_steer", 6.0),
           ("stop_go", "stop_go_part", 14.9))
SEED1 = ("straight_rough", "sine_sweep_rough")
WARMUP = 100  # cycles before the ratio is read (the averages start from zero)


@dataclass
class Margins:
    noise_smooth: float = 0.0  # kPa
    noise_rough: float = 0.0
    ratio: float = 0.0  # on a road judged smooth
    siblings_smooth: float = 0.0  # kPa, under SIBLING_LIMIT
    siblings_rough: float = 0.0  # kPa, under SIBLING_LIMIT_ROUGH


def simulated(out: Path, name: str, seed: int = 0) -> Path:
    """``out/name`` (``name-seedN``), simulated unless it holds this truck's run already."""
    folder = out / (name if seed == 0 else f"{name}-seed{seed}")
    s = SIMULATED[name]
    toml = folder / "vehicle.toml"
    if not ((folder / "drive.log").exists() and toml.exists()
            and toml.read_text() == scenario_vehicle_toml(s, default_truck(s.payload))):
        cli(["simulate", name, "--out", str(folder), "--seed", str(seed), "--quiet"])
    return folder


def spliced(out: Path, first: str, second: str, seconds: float) -> Path:
    folder = out / "plausibility-margins" / f"{first}-then-{second}"
    if folder.exists():
        shutil.rmtree(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    return splice_drives(simulated(out, first), simulated(out, second), folder, seconds)


def margins(folder: Path) -> Margins:
    cfg = tomllib.loads((folder / "vehicle.toml").read_text())
    est = Estimator(EstimatorParams.from_config(cfg))
    m = Margins()
    for n, (t_ns, _) in enumerate(estimate_frames(can.LogReader(str(folder / "drive.log")), est)):
        chk = est.checks
        ms = [tr[0] for tr in chk._bellow_noise]
        loudest = math.sqrt(max(ms))
        siblings = max((abs(v) for v in chk._sibling_lp.values()), default=0.0)
        if chk.rough_road:
            m.noise_rough = max(m.noise_rough, loudest)
        else:
            m.noise_smooth = max(m.noise_smooth, loudest)
            median = statistics.median(ms)
            if n >= WARMUP and median > 0.0:
                m.ratio = max(m.ratio, math.sqrt(max(ms) / median))
        if chk.rough_road and t_ns / 1e9 < chk._manoeuvre_until:
            m.siblings_rough = max(m.siblings_rough, siblings)
        else:
            m.siblings_smooth = max(m.siblings_smooth, siblings)
    return m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench"))
    ap.add_argument("--quick", action="store_true", help="dlc, dlc_rough and their splice only")
    args = ap.parse_args()
    drives: list[tuple[str, Path]]
    if args.quick:
        drives = [(n, simulated(args.out, n)) for n in ("dlc", "dlc_rough")]
        drives.append(("dlc → dlc_rough at 8 s", spliced(args.out, *SPLICES[0])))
    else:
        drives = [(n, simulated(args.out, n)) for n in sorted(SCENARIOS)]
        drives += [(f"{n}, seed 1", simulated(args.out, n, seed=1)) for n in SEED1]
        drives += [(f"{a} → {b} at {s:g} s", spliced(args.out, a, b, s)) for a, b, s in SPLICES]
    lim = plausibility
    print(f"limits: bellow noise {lim.BELLOW_NOISE_LIMIT:g} / {lim.BELLOW_NOISE_LIMIT_ROUGH:g} kPa "
          f"(smooth / rough), ratio {lim.BELLOW_NOISE_RATIO:g}; "
          f"siblings {lim.SIBLING_LIMIT:g} / {lim.SIBLING_LIMIT_ROUGH:g} kPa\n")
    print("| drive | bellow noise, smooth limit: kPa (share) | rough limit | ratio to the median, smooth "
          "| siblings under the smooth limit, kPa | under the rough limit |")
    print("|---|---|---|---|---|---|")
    for label, folder in drives:
        m = margins(folder)
        print(f"| {label} | {m.noise_smooth:.1f} ({m.noise_smooth / lim.BELLOW_NOISE_LIMIT:.2f}) "
              f"| {m.noise_rough:.1f} ({m.noise_rough / lim.BELLOW_NOISE_LIMIT_ROUGH:.2f}) | {m.ratio:.2f} "
              f"| {m.siblings_smooth:.1f} | {m.siblings_rough:.1f} |", flush=True)


if __name__ == "__main__":
    main()
