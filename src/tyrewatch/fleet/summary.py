"""The trip summary of one recording, from its estimates: pure numpy, numbers in, numbers out.

``trip_summary(columns, period_ns, limits, axles)`` takes the columns of an estimates
table (``tyrewatch.fleet.estimates``: a dict of arrays will do, NaN where not valid)
and returns one flat row, every field of :data:`FIELDS` (None where there is nothing
to say, e.g. an axle that is not fitted or never valid). docs/fleet.md defines each.

Definitions, all over the estimator's cycles (period ``dt``) and, unless said, only the
cycles where the value in question is valid:

- axle load: left + right wheel-end vertical force of the axle (N), valid when both are;
- peak LTR: the signed LTR of the largest |LTR| and its time from the first cycle;
  p99: the 99th percentile of |LTR| (linear interpolation); ``*_abs_ltr``: of the
  larger |LTR| of the two units at each cycle;
- time above a rollover threshold: cycles whose larger |LTR| is at or above it, × dt
  (the estimator's own thresholds, as its rollover field rises); ``rollover_*_s`` is
  the time the rollover field itself said caution or more / warning (with its hysteresis);
- overload event: a maximal run of cycles in which the axle load averaged over the
  last ``overload_window`` seconds (all of those cycles valid) exceeds the legal limit;
- wear index: Σ (axle load / Fref)⁴ × dt, in s (the fourth-power law, over time); the
  ESAL-km figure weights each cycle by the distance driven in it instead, Σ (load /
  Fref)⁴ × speed × dt / 1000;
- dynamic load coefficient: std / mean of one wheel end's vertical force (population std).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tyrewatch.config import FleetConfig, G
from tyrewatch.estimator.vertical import RolloverMonitor
from tyrewatch.sim.output import AXLE_NAMES

UNITS = ("tractor", "trailer")
SIDES = ("left", "right")


@dataclass(frozen=True)
class Field:
    name: str
    kind: str  # "int", "float", "str", "bool"
    unit: str
    what: str


def _trip_fields() -> tuple[Field, ...]:
    f = [
        Field("cycles", "int", "", "estimator cycles replayed"),
        Field("start_ns", "int", "ns", "time of the first cycle (since the Unix epoch)"),
        Field("end_ns", "int", "ns", "time of the last cycle"),
        Field("duration_s", "float", "s", "cycles × period"),
        Field("distance_m", "float", "m", "Σ speed × period over the cycles with a speed"),
        Field("valid_pct", "float", "%", "share of cycles in the valid state"),
        Field("trailer_mass", "float", "kg", "the trailer's mass at the last cycle: the config's, or as its "
              "bellows weighed it"),
        Field("trailer_adopted", "bool", "", "whether the bellows' weighing replaced the config's trailer"),
    ]
    for u in UNITS:
        f += [Field(f"peak_ltr_{u}", "float", "", f"ltr_{u} at its largest magnitude (signed)"),
              Field(f"peak_ltr_{u}_t_s", "float", "s", "its time from the first cycle"),
              Field(f"p99_ltr_{u}", "float", "", f"99th percentile of |ltr_{u}|")]
    f += [Field("peak_abs_ltr", "float", "", "largest |LTR| of either unit"),
          Field("peak_abs_ltr_t_s", "float", "s", "its time from the first cycle"),
          Field("p99_abs_ltr", "float", "", "99th percentile of the larger |LTR| of the two units"),
          Field("ltr_caution_s", "float", "s", "time with the larger |LTR| ≥ the caution threshold"),
          Field("ltr_warning_s", "float", "s", "time with the larger |LTR| ≥ the warning threshold"),
          Field("rollover_caution_s", "float", "s", "time the rollover field said caution or warning"),
          Field("rollover_warning_s", "float", "s", "time the rollover field said warning")]
    for a in AXLE_NAMES:
        f += [Field(f"load_mean_{a}", "float", "N", f"mean {a} axle load"),
              Field(f"load_peak_{a}", "float", "N", f"largest {a} axle load"),
              Field(f"load_peak_{a}_t_s", "float", "s", "its time from the first cycle"),
              Field(f"overloads_{a}", "int", "", f"overload events of the {a} axle"),
              Field(f"overload_s_{a}", "float", "s", f"time the {a} axle's averaged load was over its limit"),
              Field(f"wear_{a}", "float", "s", f"pavement-wear index of the {a} axle, Σ (load/Fref)⁴ dt"),
              Field(f"esal_km_{a}", "float", "km", "the same weighted by distance, Σ (load/Fref)⁴ v dt")]
    f += [Field("overloads", "int", "", "overload events of all axles"),
          Field("wear", "float", "s", "wear index of all axles"),
          Field("esal_km", "float", "km", "ESAL-km of all axles")]
    for a in AXLE_NAMES:
        for s in SIDES:
            f.append(Field(f"dyn_load_coef_{a}_{s}", "float", "", f"std / mean of fz_{a}_{s}"))
    return tuple(f)


FIELDS: tuple[Field, ...] = _trip_fields()


@dataclass(frozen=True)
class Limits:
    """The thresholds of the summary, in N and s."""

    axle_limit: Mapping[str, float]  # N, legal load per axle name
    overload_window: float  # s
    wear_reference: float  # N, Fref
    caution: float  # |LTR|
    warning: float

    @classmethod
    def from_config(cls, fleet: FleetConfig) -> Limits:
        # The estimator's own thresholds, so the summary moves with any retuning of vertical.py.
        caution, warning = RolloverMonitor().thresholds
        trailer = fleet.trailer_axle_limit * G
        return cls(axle_limit={"front": fleet.front_axle_limit * G, "rear": fleet.rear_axle_limit * G,
                               "trailer1": trailer, "trailer2": trailer, "trailer3": trailer},
                   overload_window=fleet.overload_window, wear_reference=fleet.wear_reference_load * G,
                   caution=caution, warning=warning)


def trip_summary(columns: Mapping[str, np.ndarray], period_ns: int, limits: Limits,
                 axles: Sequence[str] = AXLE_NAMES) -> dict[str, Any]:
    """The summary row of one recording's estimates; ``axles``: those fitted (the others'
    fields are None)."""
    out: dict[str, Any] = dict.fromkeys(f.name for f in FIELDS)
    t_ns = np.asarray(columns["time_ns"], dtype=np.int64)
    n = len(t_ns)
    dt = period_ns / 1e9
    out["cycles"] = n

    def seconds(cycles: int) -> float:
        return cycles * period_ns / 1e9  # exact for whole periods, where cycles × dt is not

    out["duration_s"] = seconds(n)
    if n == 0:
        return out
    t0 = int(t_ns[0])
    out["start_ns"], out["end_ns"] = t0, int(t_ns[-1])

    def when(k: int) -> float:
        return (int(t_ns[k]) - t0) / 1e9

    def col(name: str) -> np.ndarray:
        return np.asarray(columns[name], dtype=np.float64)

    speed = col("speed")
    moving = np.isfinite(speed)
    out["distance_m"] = float(speed[moving].sum() * dt)
    out["valid_pct"] = 100.0 * np.count_nonzero(np.asarray(columns["state"]) == "valid") / n
    # Estimates written before the trailer was weighed have no such column: None.
    mass = col("trailer_mass") if "trailer_mass" in columns else np.full(1, np.nan)
    if np.isfinite(mass[-1]):
        out["trailer_mass"] = float(mass[-1])
        out["trailer_adopted"] = bool(np.any(mass != mass[0]))

    worst = np.full(n, np.nan)
    for u in UNITS:
        ltr = col(f"ltr_{u}")
        mag = np.abs(ltr)
        if np.isfinite(mag).any():
            k = int(np.nanargmax(mag))
            out[f"peak_ltr_{u}"], out[f"peak_ltr_{u}_t_s"] = float(ltr[k]), when(k)
            out[f"p99_ltr_{u}"] = float(np.percentile(mag[np.isfinite(mag)], 99))
        worst = np.fmax(worst, mag)  # fmax: the other unit's value where one is NaN
    ok = np.isfinite(worst)
    if ok.any():
        k = int(np.nanargmax(worst))
        out["peak_abs_ltr"], out["peak_abs_ltr_t_s"] = float(worst[k]), when(k)
        out["p99_abs_ltr"] = float(np.percentile(worst[ok], 99))
    with np.errstate(invalid="ignore"):  # NaN compares false: not valid, not above
        out["ltr_caution_s"] = seconds(int(np.count_nonzero(worst >= limits.caution)))
        out["ltr_warning_s"] = seconds(int(np.count_nonzero(worst >= limits.warning)))
    rollover = np.asarray(columns["rollover"])
    out["rollover_caution_s"] = seconds(int(np.count_nonzero(rollover >= 1)))
    out["rollover_warning_s"] = seconds(int(np.count_nonzero(rollover >= 2)))

    window = max(1, round(limits.overload_window / dt))
    totals = {"overloads": 0, "wear": 0.0, "esal_km": 0.0}
    for a in AXLE_NAMES:
        if a not in axles:
            continue
        fz = {s: col(f"fz_{a}_{s}") for s in SIDES}
        load = fz["left"] + fz["right"]
        ok = np.isfinite(load)
        events, over = overload_events(load, limits.axle_limit[a], window)
        out[f"overloads_{a}"], out[f"overload_s_{a}"] = events, seconds(over)
        totals["overloads"] += events
        if ok.any():
            k = int(np.nanargmax(load))
            out[f"load_mean_{a}"] = float(load[ok].mean())
            out[f"load_peak_{a}"], out[f"load_peak_{a}_t_s"] = float(load[k]), when(k)
            ratio4 = (load / limits.wear_reference) ** 4
            wear = float(ratio4[ok].sum() * dt)
            both = ok & moving
            esal_km = float((ratio4[both] * speed[both]).sum() * dt / 1000.0)
            out[f"wear_{a}"], out[f"esal_km_{a}"] = wear, esal_km
            totals["wear"] += wear
            totals["esal_km"] += esal_km
        for s in SIDES:
            out[f"dyn_load_coef_{a}_{s}"] = dynamic_load_coefficient(fz[s])
    out.update(totals)
    return out


def overload_events(load: np.ndarray, limit: float, window: int) -> tuple[int, int]:
    """(events, cycles over): runs of cycles whose load, averaged over the last
    ``window`` cycles (all valid), is above ``limit``."""
    load = np.asarray(load, dtype=np.float64)
    if window <= 1:
        with np.errstate(invalid="ignore"):
            over = load > limit
    else:
        valid = np.isfinite(load)
        sums = np.concatenate(([0.0], np.cumsum(np.where(valid, load, 0.0))))
        counts = np.concatenate(([0], np.cumsum(valid)))
        over = np.zeros(len(load), dtype=bool)
        if len(load) >= window:
            total = sums[window:] - sums[:-window]
            full = (counts[window:] - counts[:-window]) == window
            over[window - 1:] = full & (total / window > limit)
    events = int(np.count_nonzero(over[1:] & ~over[:-1])) + int(bool(len(over)) and bool(over[0]))
    return events, int(np.count_nonzero(over))


def dynamic_load_coefficient(fz: np.ndarray) -> float | None:
    """std / mean of the valid values (None with fewer than two, or a mean of 0)."""
    x = np.asarray(fz, dtype=np.float64)
    x = x[np.isfinite(x)]
    if len(x) < 2 or x.mean() == 0.0:
        return None
    return float(x.std() / x.mean())
