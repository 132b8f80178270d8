"""The configuration file (INTERFACE.md section 3): TOML into frozen dataclasses.

``load_config(path)`` reads and validates the whole file and either returns a
:class:`Config` or raises :class:`ConfigError` carrying *every* problem found, each
naming its key (``tractor.mass``, ``axle[2].track``, ``bus.bitrate``). Nothing stops at
the first problem. ``[[axle]]`` tables are counted from 1 in keys, in file order:
``axle[1]`` is the first ``[[axle]]`` table.

Field names of the dataclasses are exactly the TOML keys. Units are SI (kg, m, kg m²,
N m), as INTERFACE.md section 3 documents them; ``brake_gain`` is N m per kPa.

Rules (the limits are the constants below; "plausible" means a real tractor,
semi-trailer and axle, with room to spare):

* syntax: the file must be UTF-8 TOML of at most ``MAX_CONFIG_BYTES``; syntax errors and
  bytes that are not UTF-8 are reported with line and column (up to ``MAX_FILE_PROBLEMS``).
* tables: only ``[bus]``, ``[estimator]``, ``[daemon]``, ``[fleet]``, ``[tractor]``, ``[trailer]``
  and ``[[axle]]``; unknown tables and unknown keys are errors (with a suggestion).
* ``[bus]``, ``[estimator]``, ``[daemon]`` and ``[fleet]`` have defaults (the ``BusConfig``,
  ``EstimatorConfig``, ... defaults); every vehicle key is required.
* types: floats accept TOML integers and floats, never booleans; integers must be
  TOML integers; NaN and infinity are errors; ``sensor_position`` is 3 numbers.
* ranges: see ``TRACTOR_LIMITS``, ``TRAILER_LIMITS``, ``AXLE_LIMITS``, ``BUS_*`` and
  ``RATE_HZ``; a lower bound of 0 is exclusive (inertias, ``cog_to_hitch``,
  ``cog_to_axle_group`` must be more than 0) except for ``rolling_resistance``.
* consistency: wheelbase and king-pin-to-axle-group distance plausible; the hitch at
  most ``HITCH_BEHIND_REAR_AXLE`` behind the rear axle; radius of gyration of each
  unit plausible; the unit's axle masses less than its mass; ``spring_track`` ≤
  ``track``; each sensor inside its unit's outline; ``sensor_node_address`` not
  ``preferred_address``; every axle's static tyre load larger than its own weight
  (otherwise the unit would tip or a spring would pull).
* axles: the tractor has exactly ``front`` then ``rear``, the trailer ``trailer1``,
  then optionally ``trailer2`` and ``trailer3``, listed front to rear in that order;
  ``unit`` matches the name; ``front.position`` equals ``tractor.cog_to_front_axle``
  and ``rear.position`` equals ``-tractor.cog_to_rear_axle`` within
  ``AXLE_POSITION_TOL``; the mean of the trailer axle positions equals
  ``-trailer.cog_to_axle_group`` within ``AXLE_GROUP_TOL``; neighbouring trailer axles
  are at least two wheel radii apart (the tyres must not overlap); the optional
  ``spring_rate``, ``damper_bump`` and ``damper_rebound`` (``AXLE_DAMPER_LIMITS``) come
  all three or not at all.
"""

from __future__ import annotations

import difflib
import errno
import itertools
import json
import math
import os
import re
import stat
import sys
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

G = 9.81  # m/s², as the simulator and the estimator use it

# ----------------------------------------------------------------------------- limits

# (low, high), inclusive; a low of 0.0 is exclusive (must be more than 0), except for
# the coefficients in _ZERO_ALLOWED (rolling_resistance may be exactly 0).
TRACTOR_LIMITS: dict[str, tuple[float, float]] = {
    "mass": (3000.0, 25000.0),  # kg
    "yaw_inertia": (2000.0, 300000.0),  # kg m²
    "cog_to_front_axle": (0.3, 4.0),  # m
    "cog_to_rear_axle": (0.3, 6.0),  # m
    "cog_to_hitch": (0.0, 7.0),  # m, behind the CoG
    "steering_ratio": (5.0, 40.0),
    "cog_height": (0.3, 2.5),  # m
    "rolling_resistance": (0.0, 0.05),
    "wheel_radius": (0.3, 0.7),  # m
    "front_wheel_inertia": (0.0, 300.0),  # kg m²
    "rear_wheel_inertia": (0.0, 600.0),  # kg m²
    "driveline_inertia": (0.0, 50.0),  # kg m²
    "engine_reference_torque": (200.0, 10000.0),  # N m
    "final_drive_ratio": (1.0, 10.0),
    "driveline_efficiency": (0.5, 1.0),
}
TRAILER_LIMITS: dict[str, tuple[float, float]] = {
    "mass": (2000.0, 60000.0),  # kg
    "yaw_inertia": (5000.0, 3000000.0),  # kg m²
    "hitch_to_cog": (0.5, 12.0),  # m
    "cog_to_axle_group": (0.0, 8.0),  # m
    "cog_height": (0.5, 3.5),  # m
    "rolling_resistance": (0.0, 0.05),
    "wheel_radius": (0.3, 0.7),  # m
    "wheel_inertia": (0.0, 2000.0),  # kg m²
}
AXLE_LIMITS: dict[str, tuple[float, float]] = {
    "position": (-20.0, 10.0),  # m from the unit's CoG
    "mass": (50.0, 2500.0),  # kg, unsprung
    "roll_inertia": (0.0, 5000.0),  # kg m²
    "track": (1.2, 2.55),  # m (2.55 m: the widest legal vehicle)
    "spring_track": (0.3, 2.55),  # m
    "bellow_area": (0.005, 0.3),  # m², one side
    "brake_gain": (1.0, 100.0),  # N m per kPa, one wheel end
}
# Optional [[axle]] keys (an extension of INTERFACE.md §3, docs/vertical.md): the air
# spring's rate at ride height and the dampers' coefficients, one side, from the
# suspension's datasheet. Given all three, the vertical forces add the dampers' force,
# which the bellow pressure does not contain; absent, they are left out.
AXLE_DAMPER_LIMITS: dict[str, tuple[float, float]] = {
    "spring_rate": (1.0e4, 1.0e7),  # N/m, one side at ride height
    "damper_bump": (0.0, 5.0e5),  # N s/m, one side, compression
    "damper_rebound": (0.0, 5.0e5),  # N s/m, one side, extension
}
AXLE_DAMPER_KEYS = tuple(AXLE_DAMPER_LIMITS)
# Optional [tractor] and [trailer] key (an extension of INTERFACE.md §3, docs/model.md § 1):
# the unit's share of the aerodynamic drag, Cd·A. Absent, 0: no drag, which the hitch
# force then carries (≈ 1 kN at 80 km/h behind a box trailer).
DRAG_AREA = (0.0, 15.0)  # m²; 0 allowed
UNIT_OPTIONAL: dict[str, tuple[float, float]] = {"drag_area": DRAG_AREA}  # key: limits; absent = 0
WHEELBASE = (2.5, 7.0)  # m, tractor cog_to_front_axle + cog_to_rear_axle
KINGPIN_TO_AXLE_GROUP = (3.0, 14.0)  # m, trailer hitch_to_cog + cog_to_axle_group
HITCH_BEHIND_REAR_AXLE = 1.5  # m, the fifth wheel at most this far behind the rear axle
RADIUS_OF_GYRATION = (0.5, 8.0)  # m, sqrt(yaw_inertia / mass) of either unit
SENSOR_AHEAD_OF_FRONT_AXLE = 2.0  # m, tractor: front overhang
SENSOR_BEHIND_REAR_AXLE = 2.0  # m, tractor: rear overhang
SENSOR_AHEAD_OF_KINGPIN = 2.0  # m, trailer: front overhang
SENSOR_BEHIND_AXLE_GROUP = 6.0  # m, trailer: rear overhang
SENSOR_HALF_WIDTH = 1.3  # m, |y|
SENSOR_HEIGHT = (0.0, 4.0)  # m above the ground (4 m: the tallest legal vehicle)
AXLE_POSITION_TOL = 0.001  # m, front/rear position against the unit geometry
AXLE_GROUP_TOL = 0.02  # m, mean trailer axle position against cog_to_axle_group
RATE_HZ = (10.0, 1000.0)
ESTIMATOR_METHODS = ("super_twisting", "smo", "kalman", "least_squares")
#: [estimator] trailer_load: "adopt" the trailer the bellows weigh when it is not the
#: config's (estimator/payload.py), or keep the "config"'s and call a mismatch a fault.
TRAILER_LOADS = ("adopt", "config")
#: [estimator] tuning keys: (name, plausible range, unit). The ranges are an order of
#: magnitude or so around the defaults: wider than any truck needs, narrow enough to
#: catch a unit mistake (kN for N, ms for s).
ESTIMATOR_TUNING = (
    ("roll_gradient", (0.02, 1.0), "rad/g"),
    ("tyre_trail", (0.0, 0.3), "m"),
    ("cornering_coefficient", (1.0, 20.0), "1/rad"),
    ("observer_k1", (10.0, 1.0e6), "N^0.5/s"),
    ("observer_k3", (1.0e3, 1.0e8), "N/s^2"),
    ("smo_k_min", (1.0e3, 1.0e8), "N/s"),
    ("smo_k_rel", (0.0, 1.0e3), "1/s"),
    ("smo_tau", (0.0, 1.0), "s"),
)
#: [estimator] hitch_x_weight: 0 (the tractor's x balance alone) .. 1 (the trailer's).
HITCH_X_WEIGHT = (0.0, 1.0)
REALTIME_PRIORITY = (0, 99)  # SCHED_FIFO priorities; 0 = normal scheduling
SEGMENT_SECONDS = (10.0, 86400.0)
FLEET_AXLE_LOAD = (1000.0, 30000.0)  # kg: [fleet] legal axle limits and the wear reference axle
FLEET_OVERLOAD_WINDOW = (0.0, 60.0)  # s; 0 = every cycle's load on its own
BITRATES = (10000, 20000, 50000, 100000, 125000, 250000, 500000, 800000, 1000000)
ADDRESS = (0, 253)  # 254 is the null address, 255 the global one
NAME_IDENTITY = (0, 2**21 - 1)

TRACTOR_AXLES = ("front", "rear")
TRAILER_AXLES = ("trailer1", "trailer2", "trailer3")
AXLE_NAMES = TRACTOR_AXLES + TRAILER_AXLES
UNITS = ("tractor", "trailer")

# ----------------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class BusConfig:
    interface: str = "socketcan"
    channel: str | int = "can0"
    bitrate: int = 500000
    transmit: bool = True
    preferred_address: int = 0xA0
    name_identity: int = 1
    sensor_node_address: int | None = None


@dataclass(frozen=True)
class EstimatorConfig:
    """The estimator's own constants (docs/tuning.md: what each is and how to choose it
    for another truck). Only ``rate_hz`` is in INTERFACE.md §3; the rest are proposed
    there. Defaults: ``tyrewatch.estimator.core.EstimatorParams``'s, the values the bundled
    scenarios were tuned with."""

    rate_hz: float = 100.0
    method: str = "super_twisting"  # super_twisting | smo | kalman | least_squares
    roll_gradient: float = 0.16  # rad per g: the prior of the learned roll gradient
    tyre_trail: float = 0.045  # m
    cornering_coefficient: float = 5.5  # 1/rad, an axle's cornering stiffness per N of load
    observer_k1: float = 3.0e3  # super-twisting, N^½/s
    observer_k3: float = 2.0e5  # super-twisting, N/s²
    smo_k_min: float = 2.0e5  # variable-gain SMO, N/s
    smo_k_rel: float = 25.0  # variable-gain SMO, 1/s
    smo_tau: float = 0.02  # variable-gain SMO's equivalent-value filter, s
    trailer_load: str = "adopt"  # adopt | config
    # The trailer's x balance's share in the hitch's x row, 0..1; None: M1²/(M1² + M2²)
    # (docs/model.md § 2, docs/tuning.md).
    hitch_x_weight: float | None = None


@dataclass(frozen=True)
class DaemonConfig:
    """How ``tyrewatch run`` treats the computer it runs on (not in INTERFACE.md §3 yet:
    proposed there). ``realtime_priority`` 0 keeps the normal scheduler; 1..99 asks for
    SCHED_FIFO at that priority. ``cpu_affinity`` empty: any CPU. ``segment_seconds``:
    an hour by default, because an MCAP writer keeps each chunk's index in memory until
    its file closes (≈ 3.6 MB an hour): a daemon up for months needs its files closed."""

    realtime_priority: int = 0
    cpu_affinity: tuple[int, ...] = ()
    segment_seconds: float | None = 3600.0


@dataclass(frozen=True)
class FleetConfig:
    """The trip figures of ``tyrewatch batch`` (docs/fleet.md; not in INTERFACE.md §3 yet:
    proposed there). Axle loads in kg, as the law and weighbridge tickets state them: the
    legal limit of the front, the rear (drive) and each trailer axle, and the reference
    axle of the fourth-power wear law (18 000 lb, 80 kN). ``overload_window``: the axle
    load is averaged over this many seconds before it is compared with its limit, since
    the limits are static loads and every bump exceeds them for a moment."""

    front_axle_limit: float = 10000.0
    rear_axle_limit: float = 11500.0
    trailer_axle_limit: float = 8000.0
    overload_window: float = 1.0
    wear_reference_load: float = 8165.0


@dataclass(frozen=True)
class TractorConfig:
    mass: float
    yaw_inertia: float
    cog_to_front_axle: float
    cog_to_rear_axle: float
    cog_to_hitch: float
    steering_ratio: float
    cog_height: float
    sensor_position: tuple[float, float, float]
    rolling_resistance: float
    wheel_radius: float
    front_wheel_inertia: float
    rear_wheel_inertia: float
    driveline_inertia: float
    engine_reference_torque: float
    final_drive_ratio: float
    driveline_efficiency: float
    drag_area: float = 0.0  # m², optional (DRAG_AREA)


@dataclass(frozen=True)
class TrailerConfig:
    mass: float
    yaw_inertia: float
    hitch_to_cog: float
    cog_to_axle_group: float
    cog_height: float
    sensor_position: tuple[float, float, float]
    rolling_resistance: float
    wheel_radius: float
    wheel_inertia: float
    drag_area: float = 0.0  # m², optional (DRAG_AREA)


@dataclass(frozen=True)
class AxleConfig:
    name: str
    unit: str
    position: float
    mass: float
    roll_inertia: float
    track: float
    spring_track: float
    bellow_area: float
    brake_gain: float
    spring_rate: float | None = None
    damper_bump: float | None = None
    damper_rebound: float | None = None


@dataclass(frozen=True)
class StaticLoads:
    """Static vertical loads on level ground at rest, N.

    ``axle``: tyre load of each axle (both sides), by axle name; ``wheel``: the same per
    wheel end (half of it; the CoGs are on the centre line); ``kingpin``: the trailer's
    load on the fifth wheel. The trailer's axles share their load equally (their air
    springs are connected), as the simulator assumes.
    """

    axle: dict[str, float]
    wheel: dict[str, float]
    kingpin: float


@dataclass(frozen=True)
class Config:
    bus: BusConfig
    estimator: EstimatorConfig
    tractor: TractorConfig
    trailer: TrailerConfig
    axles: tuple[AxleConfig, ...]
    source_text: str = field(repr=False)
    daemon: DaemonConfig = DaemonConfig()
    fleet: FleetConfig = FleetConfig()
    path: Path | None = None

    def axle(self, name: str) -> AxleConfig | None:
        """The axle called ``name`` (front, rear, trailer1..3), or None if not fitted."""
        for a in self.axles:
            if a.name == name:
                return a
        return None

    @property
    def trailer_axles(self) -> tuple[AxleConfig, ...]:
        return tuple(a for a in self.axles if a.unit == "trailer")

    def static_loads(self) -> StaticLoads:
        """The static axle, wheel-end and king-pin loads this vehicle implies."""
        tr, tl = self.tractor, self.trailer
        front, rear, each, kingpin = static_axle_loads(
            tr.mass, tr.cog_to_front_axle, tr.cog_to_rear_axle, tr.cog_to_hitch,
            tl.mass, tl.hitch_to_cog, tl.cog_to_axle_group, len(self.trailer_axles))
        axle = {"front": front, "rear": rear}
        axle.update({a.name: each for a in self.trailer_axles})
        return StaticLoads(axle=axle, wheel={k: v / 2 for k, v in axle.items()}, kingpin=kingpin)


def static_axle_loads(m1: float, lf: float, lr: float, lh: float,
                      m2: float, lft: float, lrt: float, n_trailer_axles: int,
                      ) -> tuple[float, float, float, float]:
    """(front, rear, each trailer axle, king pin) static tyre loads in N.

    Whole-unit masses at their CoGs; the trailer's load rests on the king pin and the
    centre of its axle group (moments about the king pin), the tractor's on its two
    axles with the king-pin load at the fifth wheel, ``lh`` behind its CoG.
    """
    w1, w2 = m1 * G, m2 * G
    kingpin = w2 * lrt / (lft + lrt)
    group = w2 - kingpin
    rear = (w1 * lf + kingpin * (lf + lh)) / (lf + lr)
    front = w1 + kingpin - rear
    return front, rear, group / max(n_trailer_axles, 1), kingpin


# ---------------------------------------------------------------------------- errors


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a config: the key it is about and what is wrong.

    ``key`` is a dotted path (``tractor.mass``, ``axle[3].track``,
    ``trailer.sensor_position[2]``), a table name, or "" for the file as a whole
    (unreadable, not UTF-8, TOML syntax).
    """

    key: str
    message: str

    def __str__(self) -> str:
        return f"{self.key}: {self.message}" if self.key else self.message


class ConfigError(Exception):
    """The config file cannot be used: ``problems`` lists every reason found."""

    def __init__(self, problems: list[Problem], path: Path | str | None = None) -> None:
        self.problems = list(problems)
        self.path = path
        where = f"{path}: " if path is not None else ""
        n = len(self.problems)
        first = str(self.problems[0]) if self.problems else "invalid"
        more = f" (and {n - 1} more problem{'s' if n > 2 else ''})" if n > 1 else ""
        super().__init__(f"{where}{first}{more}")

    def lines(self) -> list[str]:
        """One line per problem, ``FILE: key: message``."""
        where = f"{self.path}: " if self.path is not None else ""
        return [f"{where}{p}" for p in self.problems]


class ConfigFileError(ConfigError):
    """The file could not be read at all (missing, a folder, no permission)."""


# ------------------------------------------------------------------------- checking


def _num(x: float) -> str:
    return f"{x:g}"


class _Table:
    """Reads one TOML table against its fields, recording problems under ``prefix``."""

    def __init__(self, problems: list[Problem], prefix: str, raw: Any) -> None:
        self.problems = problems
        self.prefix = prefix
        self.values: dict[str, Any] = {}
        self.bad: set[str] = set()
        self.invalid = not isinstance(raw, dict)
        if self.invalid:  # one problem for the table, not one per key it lacks
            self.problem("", f"must be a table, not {_type_name(raw)}")
            raw = {}
        self.raw: dict[str, Any] = raw
        self.known: list[str] = []

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if name else self.prefix

    def problem(self, name: str, message: str) -> None:
        self.problems.append(Problem(self.key(name), message))

    def _get(self, name: str, default: Any, required: bool) -> tuple[bool, Any]:
        self.known.append(name)
        if name in self.raw:
            return True, self.raw[name]
        if required:
            if not self.invalid:
                self.problem(name, "missing (required)")
            self.bad.add(name)
        else:
            self.values[name] = default
        return False, None

    def number(self, name: str, limits: tuple[float, float] | None = None, unit: str = "",
               required: bool = True, default: float | None = None, zero_ok: bool = False) -> None:
        present, value = self._get(name, default, required)
        if not present:
            return
        problem = _check_number(value, limits, unit, zero_ok)
        if problem:
            self.problem(name, problem)
            self.bad.add(name)
        else:
            self.values[name] = float(value)

    def integer(self, name: str, limits: tuple[int, int] | None = None, required: bool = True,
                default: int | None = None, choices: tuple[int, ...] | None = None) -> None:
        present, value = self._get(name, default, required)
        if not present:
            return
        if isinstance(value, bool) or not isinstance(value, int):
            self.problem(name, f"must be an integer, not {_type_name(value)} {_show(value)}")
        elif choices is not None and value not in choices:
            self.problem(name, f"{value} is not one of {', '.join(map(str, choices))}")
        elif limits is not None and not limits[0] <= value <= limits[1]:
            self.problem(name, f"{value} is out of range {limits[0]}..{limits[1]}")
        else:
            self.values[name] = value
            return
        self.bad.add(name)

    def boolean(self, name: str, default: bool) -> None:
        present, value = self._get(name, default, False)
        if not present:
            return
        if isinstance(value, bool):
            self.values[name] = value
        else:
            self.problem(name, f"must be true or false, not {_type_name(value)} {_show(value)}")
            self.bad.add(name)

    def string(self, name: str, required: bool = True, default: str | None = None,
               choices: tuple[str, ...] | None = None) -> None:
        present, value = self._get(name, default, required)
        if not present:
            return
        if not isinstance(value, str):
            self.problem(name, f"must be a string, not {_type_name(value)} {_show(value)}")
        elif choices is not None and value not in choices:
            self.problem(name, f"{value!r} is not one of {', '.join(map(repr, choices))}")
        elif not value:
            self.problem(name, "must not be empty")
        else:
            self.values[name] = value
            return
        self.bad.add(name)

    def vector3(self, name: str) -> None:
        present, value = self._get(name, None, True)
        if not present:
            return
        if not isinstance(value, list) or len(value) != 3:
            self.problem(name, f"must be an array of 3 numbers [x, y, z], not {_show(value)}")
            self.bad.add(name)
            return
        ok = True
        for i, v in enumerate(value):
            problem = _check_number(v, None, "")
            if problem:
                self.problem(f"{name}[{i}]", problem)
                ok = False
        if ok:
            self.values[name] = tuple(float(v) for v in value)
        else:
            self.bad.add(name)

    def path(self, name: str, required: bool = True, default: Path | None = None) -> None:
        """A path inside the state directory (see :func:`confined_path`)."""
        present, value = self._get(name, default, required)
        if not present:
            return
        try:
            self.values[name] = confined_path(value)
        except ValueError as exc:
            self.problem(name, str(exc))
            self.bad.add(name)

    def ok(self, *names: str) -> bool:
        """All of ``names`` were read and valid (so a cross-check may use them)."""
        return all(n in self.values and n not in self.bad for n in names)

    def unknown_keys(self) -> None:
        for name in self.raw:
            if name not in self.known:
                hint = difflib.get_close_matches(name, self.known, n=1)
                hint_text = f" (did you mean {hint[0]!r}?)" if hint else ""
                self.problem(_key_text(name), f"unknown key{hint_text}")


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _key_text(name: str) -> str:
    """A key from the file as it can be printed: a quoted TOML key may hold anything,
    terminal escape sequences included, and problems go to a terminal or the journal."""
    return name if _BARE_KEY.fullmatch(name) else json.dumps(name)


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "array"
    if isinstance(value, dict):
        return "table"
    return type(value).__name__  # TOML dates and times


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _check_number(value: Any, limits: tuple[float, float] | None, unit: str,
                  zero_ok: bool = False) -> str | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"must be a number, not {_type_name(value)} {_show(value)}"
    try:
        value = float(value)  # a TOML integer has any number of digits
    except OverflowError:
        return f"{_show(value)} is too large for a number"
    if not math.isfinite(value):
        return f"{_show(value)} is not a finite number"
    if limits is not None:
        low, high = limits
        u = f" {unit}" if unit else ""
        if low == 0.0 and not zero_ok and not 0.0 < value <= high:
            return f"{_num(value)}{u} is out of range: must be more than 0 and at most {_num(high)}{u}"
        if not low <= value <= high:
            return f"{_num(value)}{u} is out of range {_num(low)}..{_num(high)}{u}"
    return None


_UNITS = {
    "mass": "kg", "yaw_inertia": "kg m²", "roll_inertia": "kg m²",
    "front_wheel_inertia": "kg m²", "rear_wheel_inertia": "kg m²", "driveline_inertia": "kg m²",
    "wheel_inertia": "kg m²", "engine_reference_torque": "N m", "brake_gain": "N m/kPa",
    "bellow_area": "m²", "steering_ratio": "", "final_drive_ratio": "", "driveline_efficiency": "",
    "rolling_resistance": "",
    "spring_rate": "N/m", "damper_bump": "N s/m", "damper_rebound": "N s/m", "drag_area": "m²",
}
# Coefficients that may be exactly zero (a lossless tyre is an idealisation, not an error).
_ZERO_ALLOWED = {"rolling_resistance"}


def _read_limited(table: _Table, limits: Mapping[str, tuple[float, float]], name: str) -> None:
    table.number(name, limits[name], _UNITS.get(name, "m"), zero_ok=name in _ZERO_ALLOWED)


def _read_bus(problems: list[Problem], raw: Any) -> _Table:
    t = _Table(problems, "bus", raw)
    d = BusConfig()
    present, value = t._get("interface", d.interface, False)
    if present:
        if not isinstance(value, str) or not value:
            t.problem("interface", f"must be a python-can interface name, not {_show(value)}")
            t.bad.add("interface")
        else:
            valid = _can_interfaces()
            if valid and value not in valid:
                hint = difflib.get_close_matches(value, sorted(valid), n=1)
                t.problem("interface", f"{value!r} is not a python-can interface"
                          + (f" (did you mean {hint[0]!r}?)" if hint else
                             f"; one of {', '.join(sorted(valid))}"))
                t.bad.add("interface")
            else:
                t.values["interface"] = value
    present, value = t._get("channel", d.channel, False)
    if present:
        # Printable: the channel is shown in summaries and the journal.
        name_ok = isinstance(value, str) and value != "" and value.isprintable() and len(value) <= 128
        number_ok = isinstance(value, int) and not isinstance(value, bool) and value >= 0
        if name_ok or number_ok:
            t.values["channel"] = value
        else:
            t.problem("channel", f"must be a channel name (or number), not {_show(value)}")
            t.bad.add("channel")
    t.integer("bitrate", required=False, default=d.bitrate, choices=BITRATES)
    t.boolean("transmit", d.transmit)
    t.integer("preferred_address", ADDRESS, required=False, default=d.preferred_address)
    t.integer("name_identity", NAME_IDENTITY, required=False, default=d.name_identity)
    t.integer("sensor_node_address", ADDRESS, required=False, default=None)
    t.unknown_keys()
    sa = t.values.get("sensor_node_address")
    if sa is not None and t.ok("preferred_address", "sensor_node_address") \
            and sa == t.values["preferred_address"]:
        t.problem("sensor_node_address", f"0x{sa:02X} is also bus.preferred_address; "
                  "tyrewatch and the sensor node need different addresses")
    return t


def _can_interfaces() -> frozenset[str]:
    try:
        from can.interfaces import VALID_INTERFACES
    except ImportError:  # pragma: no cover - python-can is a dependency
        return frozenset()
    return frozenset(VALID_INTERFACES)


def _read_estimator(problems: list[Problem], raw: Any) -> _Table:
    t = _Table(problems, "estimator", raw)
    d = EstimatorConfig()
    t.number("rate_hz", RATE_HZ, "Hz", required=False, default=d.rate_hz)
    t.string("method", required=False, default=d.method, choices=ESTIMATOR_METHODS)
    t.string("trailer_load", required=False, default=d.trailer_load, choices=TRAILER_LOADS)
    for name, limits, unit in ESTIMATOR_TUNING:
        t.number(name, limits, unit, required=False, default=getattr(d, name))
    t.number("hitch_x_weight", HITCH_X_WEIGHT, "", required=False, default=None, zero_ok=True)
    t.unknown_keys()
    return t


def _read_daemon(problems: list[Problem], raw: Any) -> _Table:
    t = _Table(problems, "daemon", raw)
    d = DaemonConfig()
    t.integer("realtime_priority", REALTIME_PRIORITY, required=False, default=d.realtime_priority)
    present, value = t._get("cpu_affinity", d.cpu_affinity, False)
    if present:
        if (isinstance(value, list) and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c < 1024
                                            for c in value)):
            t.values["cpu_affinity"] = tuple(value)
        else:
            t.problem("cpu_affinity", f"must be an array of CPU numbers, not {_show(value)}")
            t.bad.add("cpu_affinity")
    t.number("segment_seconds", SEGMENT_SECONDS, "s", required=False, default=d.segment_seconds)
    t.unknown_keys()
    return t


def _read_fleet(problems: list[Problem], raw: Any) -> _Table:
    t = _Table(problems, "fleet", raw)
    d = FleetConfig()
    for key in ("front_axle_limit", "rear_axle_limit", "trailer_axle_limit", "wear_reference_load"):
        t.number(key, FLEET_AXLE_LOAD, "kg", required=False, default=getattr(d, key))
    t.number("overload_window", FLEET_OVERLOAD_WINDOW, "s", required=False, default=d.overload_window,
             zero_ok=True)
    t.unknown_keys()
    return t


def _read_unit(problems: list[Problem], name: str, raw: Any,
               limits: Mapping[str, tuple[float, float]], keys: tuple[str, ...]) -> _Table:
    t = _Table(problems, name, raw)
    for key in keys:
        if key == "sensor_position":
            t.vector3(key)
        elif key in UNIT_OPTIONAL:
            t.number(key, UNIT_OPTIONAL[key], _UNITS[key], required=False, default=0.0, zero_ok=True)
        else:
            _read_limited(t, limits, key)
    t.unknown_keys()
    return t


def _check_gyration(t: _Table) -> None:
    if t.ok("mass", "yaw_inertia"):
        k = math.sqrt(t.values["yaw_inertia"] / t.values["mass"])
        low, high = RADIUS_OF_GYRATION
        if not low <= k <= high:
            t.problem("yaw_inertia", f"{_num(t.values['yaw_inertia'])} kg m² with mass "
                      f"{_num(t.values['mass'])} kg is a radius of gyration of {k:.2f} m, "
                      f"outside {_num(low)}..{_num(high)} m (units?)")


def _check_sensor(t: _Table, x_range: tuple[float, float] | None, where: str) -> None:
    if not t.ok("sensor_position"):
        return
    x, y, z = t.values["sensor_position"]
    if x_range is not None and not x_range[0] <= x <= x_range[1]:
        t.problem("sensor_position[0]", f"x = {_num(x)} m is outside the {where} "
                  f"({x_range[0]:.2f}..{x_range[1]:.2f} m from its CoG)")
    if abs(y) > SENSOR_HALF_WIDTH:
        t.problem("sensor_position[1]", f"y = {_num(y)} m is outside the vehicle "
                  f"(|y| at most {_num(SENSOR_HALF_WIDTH)} m)")
    if not SENSOR_HEIGHT[0] <= z <= SENSOR_HEIGHT[1]:
        t.problem("sensor_position[2]", f"z = {_num(z)} m is outside the vehicle "
                  f"({_num(SENSOR_HEIGHT[0])}..{_num(SENSOR_HEIGHT[1])} m above the ground)")


def _check_tractor(t: _Table) -> None:
    v = t.values
    _check_gyration(t)
    if t.ok("cog_to_front_axle", "cog_to_rear_axle"):
        wb = v["cog_to_front_axle"] + v["cog_to_rear_axle"]
        if not WHEELBASE[0] <= wb <= WHEELBASE[1]:
            t.problem("cog_to_rear_axle", f"wheelbase cog_to_front_axle + cog_to_rear_axle = "
                      f"{wb:.3f} m is outside {_num(WHEELBASE[0])}..{_num(WHEELBASE[1])} m")
    if t.ok("cog_to_rear_axle", "cog_to_hitch") and \
            v["cog_to_hitch"] > v["cog_to_rear_axle"] + HITCH_BEHIND_REAR_AXLE:
        t.problem("cog_to_hitch", f"{_num(v['cog_to_hitch'])} m puts the fifth wheel "
                  f"{v['cog_to_hitch'] - v['cog_to_rear_axle']:.2f} m behind the rear axle "
                  f"(at most {_num(HITCH_BEHIND_REAR_AXLE)} m)")
    x_range = None
    if t.ok("cog_to_front_axle", "cog_to_rear_axle"):
        x_range = (-(v["cog_to_rear_axle"] + SENSOR_BEHIND_REAR_AXLE),
                   v["cog_to_front_axle"] + SENSOR_AHEAD_OF_FRONT_AXLE)
    _check_sensor(t, x_range, "tractor")


def _check_trailer(t: _Table) -> None:
    v = t.values
    _check_gyration(t)
    if t.ok("hitch_to_cog", "cog_to_axle_group"):
        d = v["hitch_to_cog"] + v["cog_to_axle_group"]
        if not KINGPIN_TO_AXLE_GROUP[0] <= d <= KINGPIN_TO_AXLE_GROUP[1]:
            t.problem("cog_to_axle_group", f"king pin to axle group hitch_to_cog + "
                      f"cog_to_axle_group = {d:.3f} m is outside "
                      f"{_num(KINGPIN_TO_AXLE_GROUP[0])}..{_num(KINGPIN_TO_AXLE_GROUP[1])} m")
    x_range = None
    if t.ok("hitch_to_cog", "cog_to_axle_group"):
        x_range = (-(v["cog_to_axle_group"] + SENSOR_BEHIND_AXLE_GROUP),
                   v["hitch_to_cog"] + SENSOR_AHEAD_OF_KINGPIN)
    _check_sensor(t, x_range, "trailer")


_TRACTOR_KEYS = tuple(f.name for f in fields(TractorConfig))
_TRAILER_KEYS = tuple(f.name for f in fields(TrailerConfig))


def _read_axles(problems: list[Problem], raw: Any) -> list[_Table]:
    if raw is None:
        problems.append(Problem("axle", "missing: one [[axle]] table per axle is required "
                                "(front, rear, trailer1 and optionally trailer2, trailer3)"))
        return []
    if not isinstance(raw, list):
        problems.append(Problem("axle", f"must be an array of tables ([[axle]]), not {_type_name(raw)}"))
        return []
    if not raw:  # `axle = []`: no table to find the axle set's problems in, so say it here
        problems.append(Problem("axle", "empty: one [[axle]] table per axle is required "
                                "(front, rear, trailer1 and optionally trailer2, trailer3)"))
        return []
    tables = []
    for i, item in enumerate(raw, start=1):
        t = _Table(problems, f"axle[{i}]", item)
        t.string("name", choices=AXLE_NAMES)
        t.string("unit", choices=UNITS)
        for key in AXLE_LIMITS:
            _read_limited(t, AXLE_LIMITS, key)
        for key, limits in AXLE_DAMPER_LIMITS.items():
            t.number(key, limits, _UNITS[key], required=False, default=None)
        t.unknown_keys()
        v = t.values
        given = [k for k in AXLE_DAMPER_KEYS if k in t.raw]
        if given and len(given) < len(AXLE_DAMPER_KEYS):
            missing = [k for k in AXLE_DAMPER_KEYS if k not in t.raw]
            t.problem(missing[0], f"missing: {', '.join(given)} given, so "
                      f"{' and '.join(missing)} must be too (the damper term needs all three)")
        if t.ok("name", "unit"):
            expected = "tractor" if v["name"] in TRACTOR_AXLES else "trailer"
            if v["unit"] != expected:
                t.problem("unit", f"{v['unit']!r}, but axle {v['name']!r} is on the {expected}")
        if t.ok("track", "spring_track") and v["spring_track"] > v["track"]:
            t.problem("spring_track", f"{_num(v['spring_track'])} m is wider than the track "
                      f"{_num(v['track'])} m")
        tables.append(t)
    return tables


def _check_axle_set(problems: list[Problem], axles: list[_Table]) -> bool:
    """Names and order; True when the set is exactly front, rear, trailer1..N."""
    if not axles:
        return False
    if any(t.values.get("name") is None for t in axles):
        return False  # already reported
    names: list[str] = [t.values["name"] for t in axles]
    ok = True
    first: dict[str, int] = {}
    for i, n in enumerate(names, start=1):
        if n in first:
            problems.append(Problem(f"axle[{i}].name", f"{n!r} again (already axle[{first[n]}])"))
            ok = False
        else:
            first[n] = i
    for n in TRACTOR_AXLES:
        if n not in first:
            problems.append(Problem("axle", f"no {n!r} axle: the tractor needs 'front' and 'rear'"))
            ok = False
    fitted = [n for n in TRAILER_AXLES if n in first]
    if not fitted:
        problems.append(Problem("axle", "no trailer axle: the trailer needs 'trailer1' "
                                "and optionally 'trailer2', 'trailer3'"))
        ok = False
    elif fitted != list(TRAILER_AXLES[:len(fitted)]):
        missing = [n for n in TRAILER_AXLES[:TRAILER_AXLES.index(fitted[-1])] if n not in first]
        problems.append(Problem("axle", f"{fitted[-1]!r} without {', '.join(map(repr, missing))}: "
                                "trailer axles are numbered 1, 2, 3 from the front"))
        ok = False
    if ok:
        expected = list(AXLE_NAMES[:2 + len(fitted)])
        if names != expected:
            for i, (n, e) in enumerate(zip(names, expected, strict=True), start=1):
                if n != e:
                    problems.append(Problem(f"axle[{i}].name", f"{n!r} where {e!r} belongs: list the "
                                            f"axles front to rear ({', '.join(expected)})"))
                    break
            ok = False
    return ok


def _check_axle_geometry(problems: list[Problem], axles: list[_Table], tractor: _Table,
                         trailer: _Table) -> None:
    by_name = {t.values["name"]: t for t in axles}
    tv, lv = tractor.values, trailer.values
    front, rear = by_name["front"], by_name["rear"]
    if front.ok("position") and tractor.ok("cog_to_front_axle") and \
            abs(front.values["position"] - tv["cog_to_front_axle"]) > AXLE_POSITION_TOL:
        front.problem("position", f"{_num(front.values['position'])} m, but "
                      f"tractor.cog_to_front_axle = {_num(tv['cog_to_front_axle'])} m "
                      f"(the front axle is at +cog_to_front_axle)")
    if rear.ok("position") and tractor.ok("cog_to_rear_axle") and \
            abs(rear.values["position"] + tv["cog_to_rear_axle"]) > AXLE_POSITION_TOL:
        rear.problem("position", f"{_num(rear.values['position'])} m, but "
                     f"tractor.cog_to_rear_axle = {_num(tv['cog_to_rear_axle'])} m "
                     f"(the rear axle is at -cog_to_rear_axle)")
    group = [t for t in axles if t.values["name"] in TRAILER_AXLES]
    if not all(t.ok("position") for t in group):
        return
    positions = [t.values["position"] for t in group]
    mean = sum(positions) / len(positions)
    if trailer.ok("cog_to_axle_group") and abs(mean + lv["cog_to_axle_group"]) > AXLE_GROUP_TOL:
        group[0].problem("position", f"the trailer axles' mean position is {mean:.4f} m, but "
                         f"trailer.cog_to_axle_group = {_num(lv['cog_to_axle_group'])} m "
                         f"(mean must be -cog_to_axle_group within {AXLE_GROUP_TOL * 100:g} cm)")
    radius = lv.get("wheel_radius") if trailer.ok("wheel_radius") else None
    for a, b in itertools.pairwise(group):
        gap = a.values["position"] - b.values["position"]
        if gap <= 0:
            b.problem("position", f"{_num(b.values['position'])} m is not behind "
                      f"{a.values['name']} ({_num(a.values['position'])} m): list axles front to rear")
        elif radius is not None and gap < 2 * radius:
            b.problem("position", f"{gap:.3f} m behind {a.values['name']}: less than two wheel "
                      f"radii ({2 * radius:g} m), the tyres would overlap")


def _check_masses_and_loads(problems: list[Problem], axles: list[_Table], tractor: _Table,
                            trailer: _Table) -> None:
    for unit, table in (("tractor", tractor), ("trailer", trailer)):
        names = TRACTOR_AXLES if unit == "tractor" else TRAILER_AXLES
        masses = [t.values["mass"] for t in axles if t.values["name"] in names and t.ok("mass")]
        if table.ok("mass") and masses and sum(masses) >= table.values["mass"]:
            table.problem("mass", f"{_num(table.values['mass'])} kg is not more than the "
                          f"{unit}'s axle masses ({_num(sum(masses))} kg); mass is the whole unit")
    tv, lv = tractor.values, trailer.values
    if not (tractor.ok("mass", "cog_to_front_axle", "cog_to_rear_axle", "cog_to_hitch")
            and trailer.ok("mass", "hitch_to_cog", "cog_to_axle_group")):
        return
    n = sum(1 for t in axles if t.values["name"] in TRAILER_AXLES)
    front, rear, each, _ = static_axle_loads(
        tv["mass"], tv["cog_to_front_axle"], tv["cog_to_rear_axle"], tv["cog_to_hitch"],
        lv["mass"], lv["hitch_to_cog"], lv["cog_to_axle_group"], n)
    loads = {"front": front, "rear": rear} | {name: each for name in TRAILER_AXLES}
    for t in axles:
        name = t.values["name"]
        if t.ok("mass") and loads[name] <= t.values["mass"] * G:
            t.problem("", f"the static load of axle {name!r} ({loads[name] / 1000:.1f} kN) "
                      f"does not exceed its own weight ({t.values['mass'] * G / 1000:.1f} kN): "
                      "check the unit's CoG, hitch and axle distances")


_TOP = ("bus", "estimator", "daemon", "fleet", "tractor", "trailer", "axle")


def _validate(data: dict[str, Any]) -> tuple[list[Problem], Callable[[], tuple]]:
    problems: list[Problem] = []
    for name in data:
        if name not in _TOP:
            hint = difflib.get_close_matches(name, _TOP, n=1)
            kind = "table" if isinstance(data[name], dict | list) else "key"
            hint_text = f" (did you mean {hint[0]!r}?)" if hint else ""
            problems.append(Problem(_key_text(name), f"unknown {kind}{hint_text}"))
    bus = _read_bus(problems, data.get("bus", {}))
    estimator = _read_estimator(problems, data.get("estimator", {}))
    daemon = _read_daemon(problems, data.get("daemon", {}))
    fleet = _read_fleet(problems, data.get("fleet", {}))
    missing_unit = []
    for unit in ("tractor", "trailer"):
        if unit not in data:
            problems.append(Problem(unit, f"missing: the [{unit}] table is required"))
            missing_unit.append(unit)
    tractor = _read_unit(problems, "tractor", data.get("tractor", {}), TRACTOR_LIMITS, _TRACTOR_KEYS)
    trailer = _read_unit(problems, "trailer", data.get("trailer", {}), TRAILER_LIMITS, _TRAILER_KEYS)
    if missing_unit:  # one problem per missing table, not one per missing key
        problems[:] = [p for p in problems
                       if not any(p.key.startswith(f"{u}.") and p.message == "missing (required)"
                                  for u in missing_unit)]
    _check_tractor(tractor)
    _check_trailer(trailer)
    axles = _read_axles(problems, data.get("axle"))
    if _check_axle_set(problems, axles):
        _check_axle_geometry(problems, axles, tractor, trailer)
        _check_masses_and_loads(problems, axles, tractor, trailer)

    def build() -> tuple:
        return (BusConfig(**bus.values), EstimatorConfig(**estimator.values),
                TractorConfig(**tractor.values), TrailerConfig(**trailer.values),
                tuple(AxleConfig(**t.values) for t in axles), DaemonConfig(**daemon.values),
                FleetConfig(**fleet.values))

    return problems, build


_POSITION = re.compile(r"\(at line (\d+), column (\d+)\)$")


# ------------------------------------------------------------------------------ paths

DEFAULT_STATE_DIRECTORY = Path("/var/lib/tyrewatch")


def state_directory() -> Path:
    """Where the daemon keeps its files: systemd's ``StateDirectory=`` (``$STATE_DIRECTORY``,
    the first of a colon-separated list), else ``DEFAULT_STATE_DIRECTORY``."""
    first = os.environ.get("STATE_DIRECTORY", "").split(":")[0]
    return Path(first) if first else DEFAULT_STATE_DIRECTORY


def confined_path(value: Any, state_dir: Path | None = None) -> Path:
    """A path from the config as a path inside the state directory, or ValueError saying
    why it is not one: not a non-empty string, a NUL, a ``..`` part, an absolute path
    elsewhere, or a symbolic link (at any level) that leads out. Relative paths are
    relative to the state directory. No config key holds a path yet (INTERFACE.md
    section 3); one that does reads it through ``_Table.path``, which uses this, so that a
    config can never point the daemon's writes at a file outside its own directory."""
    base = (state_dir if state_dir is not None else state_directory()).resolve()
    if not isinstance(value, str) or not value or "\0" in value:
        raise ValueError(f"must be a path inside the state directory {base}, not {_show(value)}")
    path = Path(value)
    if ".." in path.parts:
        raise ValueError(f"{value!r}: '..' is not allowed (paths stay inside {base})")
    full = path if path.is_absolute() else base / path
    if not full.is_relative_to(base):
        raise ValueError(f"{value!r} is outside the state directory {base}")
    # resolve() follows every symbolic link on the way, existing or not yet created.
    if not full.resolve().is_relative_to(base):
        raise ValueError(f"{value!r} leads outside the state directory {base} through a symbolic link")
    return full.resolve()


MAX_CONFIG_BYTES = 1 << 20  # a config is a few kB: a larger file is something else (or a device)
MAX_FILE_PROBLEMS = 10  # syntax errors, bytes that are not UTF-8: listed up to this many


def _parse_toml(text: str) -> tuple[dict[str, Any] | None, list[Problem]]:
    """The TOML document, or None and its syntax errors. tomllib stops at the first: the
    line is then blanked (a table header replaced by a table of its own, so the keys
    under it do not land in the table above) and parsing goes on while the errors move
    down the file; an error at or before the last one is that one's consequence."""
    lines = text.split("\n")
    problems: list[Problem] = []
    last = 0
    while True:
        try:
            data = tomllib.loads("\n".join(lines))
        except tomllib.TOMLDecodeError as exc:
            message = str(exc)
            m = _POSITION.search(message)
            if m is None:
                problems.append(Problem("", f"TOML syntax error: {message}"))
                return None, problems
            line = int(m[1])
            if line <= last:
                return None, problems
            problems.append(Problem("", f"TOML syntax error at line {m[1]}, column {m[2]}: "
                                        f"{message[:m.start()].strip()}"))
            if len(problems) >= MAX_FILE_PROBLEMS or line > len(lines):
                return None, problems
            last = line
            lines[line - 1] = f"[syntax-error-{line}]" if lines[line - 1].lstrip().startswith("[") else ""
            continue
        except RecursionError:
            problems.append(Problem("", "arrays or inline tables nested too deeply"))
            return None, problems
        except ValueError:  # an integer of more digits than Python converts (4300)
            problems.append(Problem("", f"an integer of more than {sys.get_int_max_str_digits()} digits"))
            return None, problems
        return (None if problems else data), problems


def parse_config(text: str, path: Path | str | None = None) -> Config:
    """Validate config ``text`` (the contents of a file at ``path``, if any)."""
    return _parse(text, path, [])


def _parse(text: str, path: Path | str | None, problems: list[Problem]) -> Config:
    """As parse_config, with the problems reading the file already found."""
    data, syntax = _parse_toml(text)
    problems = problems + syntax
    if data is None:
        raise ConfigError(problems, path)
    found, build = _validate(data)
    problems += found
    if problems:
        raise ConfigError(problems, path)
    bus, estimator, tractor, trailer, axles, daemon, fleet = build()
    return Config(bus=bus, estimator=estimator, tractor=tractor, trailer=trailer, axles=axles,
                  daemon=daemon, fleet=fleet, source_text=text, path=Path(path) if path is not None else None)


def load_config(path: Path | str) -> Config:
    """Read and validate the config file at ``path``.

    Raises :class:`ConfigError` with every problem found; bytes that are not UTF-8 and
    TOML syntax errors are problems with key "" (after a syntax error only further syntax
    errors are looked for). A missing, unreadable or oversized (``MAX_CONFIG_BYTES``) file
    raises :class:`ConfigFileError` (a ``ConfigError``) with one problem. The file is only
    ever opened read-only.
    """
    try:
        raw = _read_file(Path(path))
    except OSError as exc:
        raise ConfigFileError([Problem("", f"cannot read: {exc.strerror or exc}")], path) from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigFileError([Problem("", f"larger than {MAX_CONFIG_BYTES // 1024} KiB: not a config file")],
                              path)
    try:
        text, problems = raw.decode("utf-8"), []
    except UnicodeDecodeError:
        # Every other problem too: the bad bytes are most often in a comment.
        text, problems = raw.decode("utf-8", errors="replace"), _encoding_problems(raw)
    return _parse(text, path, problems)


def _read_file(path: Path) -> bytes:
    """At most MAX_CONFIG_BYTES + 1 bytes of ``path``, opened read-only. Not blocking on
    open: a FIFO with no writer reads as empty instead of holding the start for ever."""
    fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
        os.set_blocking(fd, True)
        chunks: list[bytes] = []
        n = 0
        while n <= MAX_CONFIG_BYTES and (chunk := os.read(fd, 1 << 16)):
            chunks.append(chunk)
            n += len(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


def _encoding_problems(raw: bytes) -> list[Problem]:
    problems: list[Problem] = []
    pos = 0
    while True:
        try:
            raw[pos:].decode("utf-8")
            return problems
        except UnicodeDecodeError as exc:
            at = pos + exc.start
            if len(problems) == MAX_FILE_PROBLEMS:
                problems.append(Problem("", "more bytes that are not UTF-8 after these"))
                return problems
            line = raw.count(b"\n", 0, at) + 1
            column = at - (raw.rfind(b"\n", 0, at) + 1) + 1
            problems.append(Problem("", f"not UTF-8 text: byte 0x{raw[at]:02X} at line {line}, "
                                        f"column {column}"))
            pos = pos + exc.end
