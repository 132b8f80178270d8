"""The trip summary on small inputs whose figures are worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tyrewatch.config import FleetConfig, G
from tyrewatch.fleet.summary import (
    FIELDS,
    Limits,
    dynamic_load_coefficient,
    overload_events,
    trip_summary,
)
from tyrewatch.sim.output import AXLE_NAMES, ESTIMATE_NAMES

PERIOD_NS = 10_000_000  # 100 Hz
T0 = 1_767_225_600_000_000_000
FREF = 80_000.0  # N


def limits(**overrides: float) -> Limits:
    base = Limits(axle_limit=dict.fromkeys(AXLE_NAMES, 98_100.0), overload_window=1.0, wear_reference=FREF,
                  caution=0.6, warning=0.8)
    return Limits(**{**base.__dict__, **overrides})


def columns(n: int, **given: np.ndarray | float) -> dict[str, np.ndarray]:
    """``n`` valid cycles of a truck at rest with every wheel end at 40 kN (an axle at
    Fref), speed 10 m/s, unless ``given`` says otherwise (a number fills the column)."""
    cols: dict[str, np.ndarray] = {"time_ns": T0 + PERIOD_NS * np.arange(n, dtype=np.int64)}
    for name in ESTIMATE_NAMES:
        cols[name] = np.full(n, 40_000.0 if name.startswith("fz_") else 0.0)
    cols["state"] = np.array(["valid"] * n, dtype=object)
    cols["rollover"] = np.zeros(n, dtype=np.int8)
    cols["speed"] = np.full(n, 10.0)
    for name, value in given.items():
        cols[name] = np.full(n, value) if np.isscalar(value) else np.asarray(value)
    return cols


def test_every_field_is_in_the_row_and_times_are_whole_periods():
    row = trip_summary(columns(301), PERIOD_NS, limits())
    assert list(row) == [f.name for f in FIELDS]
    assert row["cycles"] == 301 and row["duration_s"] == 3.01
    assert row["start_ns"] == T0 and row["end_ns"] == T0 + 300 * PERIOD_NS
    assert row["distance_m"] == pytest.approx(301 * 0.01 * 10.0)
    assert row["valid_pct"] == 100.0


def test_the_trailer_the_trip_ran_with():
    """The last cycle's trailer mass, and whether the bellows' weighing replaced the
    config's (estimator/payload.py adopts at ≈ 1 s); estimates from before the weighing
    have no such column."""
    kept = trip_summary(columns(200, trailer_mass=30_000.0), PERIOD_NS, limits())
    assert (kept["trailer_mass"], kept["trailer_adopted"]) == (30_000.0, False)
    weighed = np.r_[np.full(101, 30_000.0), np.full(99, 19_550.0)]
    adopted = trip_summary(columns(200, trailer_mass=weighed), PERIOD_NS, limits())
    assert (adopted["trailer_mass"], adopted["trailer_adopted"]) == (19_550.0, True)
    old = trip_summary(columns(200), PERIOD_NS, limits())
    assert old["trailer_mass"] is None and old["trailer_adopted"] is None


def test_wear_index_is_the_fourth_power_of_load_over_fref_times_dt():
    # front axle: 1 s at Fref, then 0.5 s at 2 Fref → 1 × 1.0 + 16 × 0.5 = 9 s;
    # the distance-weighted figure at 10 m/s: 9 s × 10 m/s = 90 m = 0.09 km.
    wheel = np.r_[np.full(100, FREF / 2), np.full(50, FREF)]
    row = trip_summary(columns(150, fz_front_left=wheel, fz_front_right=wheel), PERIOD_NS, limits())
    assert row["wear_front"] == pytest.approx(9.0, rel=1e-12)
    assert row["esal_km_front"] == pytest.approx(0.09, rel=1e-12)
    # every other axle stayed at Fref for 1.5 s
    assert row["wear_rear"] == pytest.approx(1.5, rel=1e-12)
    assert row["wear"] == pytest.approx(9.0 + 4 * 1.5, rel=1e-12)
    assert row["load_mean_front"] == pytest.approx((100 * FREF + 50 * 2 * FREF) / 150)
    assert row["load_peak_front"] == 2 * FREF and row["load_peak_front_t_s"] == 1.0


def test_wear_skips_cycles_where_a_wheel_is_not_valid_and_esal_km_those_without_speed():
    wheel = np.full(100, FREF / 2)
    wheel[:40] = np.nan  # 0.4 s not valid
    speed = np.full(100, 10.0)
    speed[90:] = np.nan
    row = trip_summary(columns(100, fz_rear_left=wheel, speed=speed), PERIOD_NS, limits())
    assert row["wear_rear"] == pytest.approx(0.6, rel=1e-12)
    assert row["esal_km_rear"] == pytest.approx(0.5 * 10.0 / 1000, rel=1e-12)
    assert row["distance_m"] == pytest.approx(9.0)


def test_overload_events_on_a_crafted_axle_load():
    """Limit 98.1 kN, averaged over 1 s (100 cycles). 3 s at 90 kN, 2 s at 110 kN, 1 s
    at 90 kN, a 0.1 s bump to 130 kN, 1 s at 90 kN. In the 110 kN block the 1 s mean
    is 90 + 0.2 j kN after j cycles of it: over 98.1 from j = 41 (to j = 200), and after
    it 110 − 0.2 i: over until i = 59. So one event of 160 + 59 = 219 cycles; the bump
    lifts the mean to 94 kN only: no event."""
    load = np.r_[np.full(300, 90e3), np.full(200, 110e3), np.full(100, 90e3), np.full(10, 130e3),
                 np.full(100, 90e3)]
    assert overload_events(load, 98_100.0, 100) == (1, 219)
    front = {"fz_front_left": load / 2, "fz_front_right": load / 2}
    row = trip_summary(columns(len(load), **front), PERIOD_NS, limits())
    assert row["overloads_front"] == 1 and row["overload_s_front"] == 2.19
    assert row["overloads_rear"] == 0 and row["overloads"] == 1
    # Compared cycle by cycle (window 0), the bump is an event of its own.
    assert overload_events(load, 98_100.0, 1) == (2, 210)
    row = trip_summary(columns(len(load), **front), PERIOD_NS, limits(overload_window=0.0))
    assert row["overloads_front"] == 2 and row["overload_s_front"] == 2.1


def test_an_invalid_cycle_interrupts_the_average_and_the_event():
    load = np.full(400, 110e3)
    load[200] = np.nan
    # the window must hold 100 valid cycles: over for cycles 99..199 and 300..399
    assert overload_events(load, 98_100.0, 100) == (2, 101 + 100)
    assert overload_events(np.full(50, 110e3), 98_100.0, 100) == (0, 0)  # never a full window
    assert overload_events(np.array([]), 98_100.0, 100) == (0, 0)


def test_limits_from_the_fleet_table_in_newtons():
    lim = Limits.from_config(FleetConfig(front_axle_limit=7100.0, trailer_axle_limit=9000.0,
                                         wear_reference_load=10000.0, overload_window=2.5))
    assert lim.axle_limit["front"] == 7100.0 * G and lim.axle_limit["rear"] == 11500.0 * G
    assert lim.axle_limit["trailer3"] == 9000.0 * G
    assert lim.wear_reference == 10000.0 * G and lim.overload_window == 2.5
    assert (lim.caution, lim.warning) == (0.6, 0.8)  # the estimator's RolloverMonitor


def test_dynamic_load_coefficient_is_std_over_mean():
    assert dynamic_load_coefficient(np.array([90.0, 110.0] * 50)) == pytest.approx(0.1)
    assert dynamic_load_coefficient(np.array([5.0, np.nan, 5.0])) == 0.0
    assert dynamic_load_coefficient(np.array([np.nan, 3.0])) is None
    fz = np.array([30e3, 50e3] * 20)
    row = trip_summary(columns(40, fz_trailer2_right=fz), PERIOD_NS, limits())
    assert row["dyn_load_coef_trailer2_right"] == pytest.approx(0.25)
    assert row["dyn_load_coef_front_left"] == 0.0


def test_ltr_peaks_percentiles_and_time_above_thresholds():
    n = 101
    tractor = -np.arange(n) / 100  # 0 … −1.00, the peak at the last cycle
    trailer = np.full(n, 0.7)
    trailer[10] = np.nan
    rollover = np.r_[np.zeros(50), np.ones(30), np.full(21, 2)].astype(np.int8)
    row = trip_summary(columns(n, ltr_tractor=tractor, ltr_trailer=trailer, rollover=rollover),
                       PERIOD_NS, limits())
    assert row["peak_ltr_tractor"] == -1.0 and row["peak_ltr_tractor_t_s"] == 1.0
    assert row["p99_ltr_tractor"] == pytest.approx(0.99)
    assert row["peak_ltr_trailer"] == 0.7 and row["peak_ltr_trailer_t_s"] == 0.0
    assert row["peak_abs_ltr"] == 1.0 and row["peak_abs_ltr_t_s"] == 1.0
    # the larger |LTR| is 0.7 up to cycle 70 (cycle 10: the tractor's 0.1), then the tractor's
    worst = np.maximum(np.arange(n) / 100, 0.7)
    worst[10] = 0.1
    assert row["p99_abs_ltr"] == pytest.approx(np.percentile(worst, 99))
    assert row["ltr_caution_s"] == 1.0  # all but cycle 10 are ≥ 0.6
    assert row["ltr_warning_s"] == 0.21  # cycles 80..100
    assert row["rollover_caution_s"] == 0.51 and row["rollover_warning_s"] == 0.21


def test_nothing_valid_and_axles_not_fitted():
    nan = np.full(20, np.nan)
    cols = columns(20, **{n: nan for n in ESTIMATE_NAMES}, speed=nan,
                   state=np.array(["converging"] * 20, dtype=object))
    row = trip_summary(cols, PERIOD_NS, limits(), axles=("front", "rear", "trailer1"))
    assert row["valid_pct"] == 0.0 and row["distance_m"] == 0.0 and row["peak_abs_ltr"] is None
    assert row["load_mean_front"] is None and row["wear_front"] is None and row["overloads_front"] == 0
    assert row["overloads_trailer3"] is None and row["dyn_load_coef_trailer3_left"] is None
    assert trip_summary(columns(0), PERIOD_NS, limits())["duration_s"] == 0.0
    assert not any(isinstance(v, float) and math.isnan(v) for v in row.values())
