"""``tyrewatch simulate SCENARIO --out DIR``: the bundled truck simulator."""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

HELP = "simulate a bundled manoeuvre and write drive.log, drive.mcap, truth.csv, vehicle.toml"


def add_parser(sub: argparse._SubParsersAction) -> None:
    from tyrewatch.sim.scenarios import EXTRA, SCENARIOS, SIMULATED

    p = sub.add_parser("simulate", help=HELP, description=HELP + ".",
                       epilog="scenarios: " + "; ".join(
                           f"{s.name}: {s.description}" for s in SCENARIOS.values())
                       + "; not bundled (no config/ file, no accuracy target): " + "; ".join(
                           f"{s.name}: {s.description}" for s in EXTRA.values()))
    p.add_argument("scenario", choices=sorted(SIMULATED), metavar="SCENARIO",
                   help="one of: " + ", ".join(sorted(SIMULATED)))
    p.add_argument("--out", required=True, type=Path, metavar="DIR",
                   help="output folder (created if missing; its four files are replaced)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="recorded seconds (default: the scenario's, 20-27 s; 1-600)")
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help="random seed for noise, jitter and road (default 0); same seed, same bytes")
    p.add_argument("--speed", type=float, metavar="KMH",
                   help="initial and reference speed in km/h (default: the scenario's; 20-110)")
    p.add_argument("--no-articulation-sensor", action="store_true",
                   help="send the articulation angle as not available (no hitch-angle sensor)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from tyrewatch.cli import UsageError
    from tyrewatch.sim import output
    from tyrewatch.sim.run import DT, simulate
    from tyrewatch.sim.scenarios import PREROLL, SIMULATED
    from tyrewatch.sim.sensors import encode_frames

    scenario = SIMULATED[args.scenario]
    if args.duration is not None and not (math.isfinite(args.duration) and 1.0 <= args.duration <= 600.0):
        raise UsageError(f"--duration {args.duration}: must be between 1 and 600 s")
    if args.speed is not None and not (math.isfinite(args.speed) and 20.0 <= args.speed <= 110.0):
        raise UsageError(f"--speed {args.speed}: must be between 20 and 110 km/h")
    if args.seed < 0:
        raise UsageError(f"--seed {args.seed}: must be 0 or more")
    out: Path = args.out
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)

    duration = scenario.duration if args.duration is None else args.duration
    steps = round((PREROLL + duration) / DT)
    started = time.perf_counter()
    show = not args.quiet and sys.stderr.isatty()
    with tqdm(total=steps, unit="step", unit_scale=True, disable=not show,
              desc=f"simulating {scenario.name}", leave=False) as bar:
        res = simulate(scenario, duration=duration, seed=args.seed, speed_kmh=args.speed,
                       progress=bar.update)
        table = output.truth_table(res)
        output.check_finite(table)
        # Sensor noise and bus timing have their own stream, so changing the physics'
        # use of random numbers does not shift every sensor's noise.
        frames = encode_frames(res, np.random.default_rng([args.seed, 1]),
                               articulation_sensor=not args.no_articulation_sensor)
    elapsed = time.perf_counter() - started

    config_text = output.scenario_vehicle_toml(scenario, res.truck)
    command = shlex.join(["tyrewatch", "simulate", *sys.argv[2:]]) if sys.argv[1:2] == ["simulate"] \
        else f"tyrewatch simulate {scenario.name} --seed {args.seed}"
    (out / "vehicle.toml").write_text(config_text, encoding="utf-8")
    output.write_truth_csv(table, out / "truth.csv")
    output.write_candump(frames, out / "drive.log")
    output.write_mcap(frames, out / "drive.mcap", config_text, command)
    if not args.quiet:
        for line in output.summary(res, table, len(frames)):
            print(line)
        print(f"  simulated {PREROLL + duration:.0f} s in {elapsed:.1f} s; wrote {out}/"
              "{drive.log, drive.mcap, truth.csv, vehicle.toml}")
    return 0
