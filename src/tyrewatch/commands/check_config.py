"""``tyrewatch check-config FILE``: validate a configuration file (INTERFACE.md section 3).

Every problem is printed on standard output, one per line, ``FILE: key: message``, and
the command exits 2 (with a one-line count on standard error). A good file prints a
short summary of the vehicle, including the static wheel loads it implies, and exits 0.
A file that cannot be read exits 2 with one line naming it.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tyrewatch.config import Config

HELP = "validate a config file and print every problem, or a summary of the vehicle"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check-config", help=HELP, description=HELP + ".",
                       epilog="exit status: 0 the file is valid, 2 it is not (or cannot be read)")
    p.add_argument("file", type=Path, metavar="FILE", help="the TOML config file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from tyrewatch.cli import UsageError
    from tyrewatch.config import ConfigError, ConfigFileError, load_config

    path: Path = args.file
    try:
        config = load_config(path)
    except ConfigFileError as exc:
        raise UsageError(exc.lines()[0]) from None
    except ConfigError as exc:
        for line in exc.lines():
            print(line)
        n = len(exc.problems)
        raise UsageError(f"{path}: {n} problem{'s' if n != 1 else ''}") from None
    for line in summary(config):
        print(line)
    return 0


def summary(config: Config) -> list[str]:
    """About 20 lines describing a valid config."""
    bus, tr, tl = config.bus, config.tractor, config.trailer
    loads = config.static_loads()
    sensor_node = (f"sensor node pinned to 0x{bus.sensor_node_address:02X}"
                   if bus.sensor_node_address is not None else "sensor node from any source")
    mode = "transmit" if bus.transmit else "listen only"
    gross = tr.mass + tl.mass
    lines = [
        f"{config.path}: OK",
        f"  bus        {bus.interface} {bus.channel}, {bus.bitrate // 1000} kbit/s, {mode}, "
        f"address 0x{bus.preferred_address:02X}, NAME identity {bus.name_identity}, {sensor_node}",
        f"  estimator  {_estimator(config)}",
        f"  daemon     {_daemon(config)}",
        f"  tractor    {tr.mass:.0f} kg, yaw inertia {tr.yaw_inertia:.0f} kg m², "
        f"wheelbase {tr.cog_to_front_axle + tr.cog_to_rear_axle:.3f} m "
        f"(CoG {tr.cog_to_front_axle:.3f} m behind the front axle), "
        f"fifth wheel {tr.cog_to_hitch:.3f} m behind the CoG",
        f"             CoG height {tr.cog_height:.3f} m, steering ratio {tr.steering_ratio:g}, "
        f"wheel radius {tr.wheel_radius:g} m, final drive {tr.final_drive_ratio:g}, "
        f"engine reference torque {tr.engine_reference_torque:.0f} N m",
        f"  trailer    {tl.mass:.0f} kg, yaw inertia {tl.yaw_inertia:.0f} kg m², "
        f"king pin to CoG {tl.hitch_to_cog:.3f} m, CoG to axle group {tl.cog_to_axle_group:.3f} m, "
        f"CoG height {tl.cog_height:.3f} m",
        f"  gross      {gross:.0f} kg; static king-pin load {loads.kingpin / 1000:.1f} kN",
        "",
        "  axle      unit     position  mass   roll    track  spring  bellow  brake      static load",
        "                     m         kg     kg m²   m      m       m²      N m/kPa    per wheel end",
    ]
    for a in config.axles:
        lines.append(
            f"  {a.name:<9} {a.unit:<8} {a.position:+8.3f}  {a.mass:5.0f}  {a.roll_inertia:6.0f}  "
            f"{a.track:5.3f}  {a.spring_track:5.3f}   {a.bellow_area:6.4f}  {a.brake_gain:7.3f}"
            f"    {loads.wheel[a.name] / 1000:6.2f} kN")
    total = sum(loads.axle.values())
    lines.append(f"  sum of the static axle loads {total / 1000:.1f} kN "
                 f"= {total / 9.81:.0f} kg × g (gross {gross:.0f} kg)")
    lines += _dampers(config)
    lines.append(_drag(config))
    return lines


def _drag(config: Config) -> str:
    """The units' aerodynamic drag areas (docs/model.md § 1), or that none is given."""
    from tyrewatch.estimator.dynamics import aero_drag

    tr, tl = config.tractor.drag_area, config.trailer.drag_area
    head = "  drag       "
    if not tr and not tl:
        return head + ("not given: the hitch force carries the aerodynamic drag "
                       "(≈ 1 kN at 80 km/h; docs/model.md)")
    d1, d2 = (aero_drag(a, 80 / 3.6) / 1000 for a in (tr, tl))
    return head + f"Cd·A tractor {tr:g} m², trailer {tl:g} m² (at 80 km/h: {d1:.2f} and {d2:.2f} kN)"


def _dampers(config: Config) -> list[str]:
    """Which axles' vertical forces include the dampers' force (docs/vertical.md)."""
    head = "  dampers    "
    given = [a for a in config.axles if a.spring_rate is not None]
    if not given:
        return [head + "not given: the vertical forces leave the dampers' force out (docs/vertical.md)"]
    parts = [f"{a.name}: {(a.spring_rate or 0) / 1000:g} kN/m, {(a.damper_bump or 0) / 1000:g}/"
             f"{(a.damper_rebound or 0) / 1000:g} kN s/m" for a in given]
    missing = [a.name for a in config.axles if a.spring_rate is None]
    if missing:
        parts.append(f"not given for {', '.join(missing)}")
    # Whole items per line, so that a figure is never split from its unit.
    lines, line = [], head + "spring rate, bump/rebound per side:"
    for k, part in enumerate(parts):
        sep = " " if k == 0 else "; "
        if len(line) + len(sep) + len(part) > 100:
            lines.append(line + sep.rstrip())
            line, sep = " " * len(head), ""
        line += sep + part
    return [*lines, line]


def _estimator(config: Config) -> str:
    """The rate and the method; a tuning constant only where it is not the default."""
    from tyrewatch.config import ESTIMATOR_TUNING, EstimatorConfig

    e, default = config.estimator, EstimatorConfig()
    text = f"{e.rate_hz:g} Hz, {e.method.replace('_', '-')} observer"
    changed = [f"{name} {getattr(e, name):g} {unit}" for name, _, unit in ESTIMATOR_TUNING
               if getattr(e, name) != getattr(default, name)]
    text += (", the trailer's load weighed by its bellows on each drive" if e.trailer_load == "adopt"
             else ", the trailer's load as configured (a mismatch with the bellows is a fault)")
    if e.hitch_x_weight is not None:
        changed.append(f"hitch_x_weight {e.hitch_x_weight:g}")
    return text + (f"; tuned: {', '.join(changed)}" if changed else "")


def _daemon(config: Config) -> str:
    d = config.daemon
    parts = [f"SCHED_FIFO priority {d.realtime_priority}" if d.realtime_priority else "normal scheduling",
             f"CPUs {', '.join(map(str, d.cpu_affinity))}" if d.cpu_affinity else "any CPU",
             f"log segments of {d.segment_seconds:g} s" if d.segment_seconds else "one log file per run"]
    return ", ".join(parts)
