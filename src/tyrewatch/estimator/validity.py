"""Step 4: when an estimate may be called valid (TFE_STATUS state, per-output validity).

States (INTERFACE.md section 2): starting → converging → valid, and degraded / fault:

- starting: some input group has never been seen;
- converging: everything is fresh, but for less than ``converge_time`` since it became
  so (the differentiator and the observer need ~0.1-0.3 s from a cold start or after a
  gap), or the observer's residual is still large;
- valid: every input fresh, converged, and the plausibility gates pass;
- degraded: an input group is stale (no valid frame for three of its cycles) or a
  plausibility gate fails; the outputs that do not depend on it stay valid;
- fault: a core group (VDC2, HRW, EEC1, TRLR_DYN) has been stale for ``fault_time``,
  the estimate is not finite, or the inputs contradict the configured vehicle.

A group with a signal the plausibility checks find erratic counts as stale here (its
outputs blanked, a core group's fault after ``fault_time``), though the TFE_STATUS stale
field does not show it (DM1 names the signal).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import lru_cache
from types import MappingProxyType

from tyrewatch.estimator.inputs import GROUPS

BIT = {g: bit for g, (bit, _) in GROUPS.items()}
CORE = ("VDC2", "HRW", "EEC1", "TRLR_DYN")

WHEELS = tuple(f"{a}_{s}" for a in ("front", "rear", "trailer1", "trailer2", "trailer3")
               for s in ("left", "right"))

# Which input groups each output needs (a stale group makes these outputs n/a).
_LATERAL = ("VDC2", "HRW", "TRLR_DYN", "TRLR_WS")
_LONGITUDINAL = ("VDC2", "HRW", "EEC1", "ETC2", "EBC3", "TRLR_DYN", "TRLR_WS", "TRLR_SUSP2")
DEPENDS: dict[str, tuple[str, ...]] = {
    **{n: _LONGITUDINAL for n in ("fx_front", "fx_rear", "fx_trailer", "fx_hitch")},
    **{n: _LATERAL for n in ("fy_front", "fy_rear", "fy_trailer", "fy_hitch")},
    **{f"fz_{a}_{s}": (*_LATERAL, "ASC4") for a in ("front", "rear") for s in ("left", "right")},
    **{f"fz_trailer{i}_{s}": (*_LATERAL, "TRLR_SUSP1", "TRLR_SUSP2") for i in (1, 2, 3)
       for s in ("left", "right")},
    "ltr_tractor": (*_LATERAL, "ASC4"),
    "ltr_trailer": (*_LATERAL, "TRLR_SUSP1", "TRLR_SUSP2"),
}


_DEPENDS_BITS = {name: sum(1 << BIT[g] for g in deps) for name, deps in DEPENDS.items()}
CORE_BITS = sum(1 << BIT[g] for g in CORE)


def mask(stale_bits: int) -> dict[str, bool]:
    """Output name → still valid given the stale input groups."""
    return dict(cached_mask(stale_bits))


@lru_cache(maxsize=256)
def cached_mask(stale_bits: int) -> Mapping[str, bool]:
    """``mask`` shared between calls (every cycle asks, and the answer depends on the
    stale bits alone): read-only."""
    return MappingProxyType({name: not stale_bits & bits for name, bits in _DEPENDS_BITS.items()})


class Validity:
    """The state machine; ``update`` once per cycle."""

    def __init__(self, converge_time: float = 0.3, fault_time: float = 1.0):
        self.converge_time = converge_time
        self.fault_time = fault_time
        self.state = 0  # State.STARTING
        self._healthy_since: float | None = None
        self._core_stale_since: float | None = None

    def update(self, t: float, seen_all: bool, stale_bits: int, converged: bool,
               plausible: bool, finite: bool, consistent: bool = True) -> int:
        """``consistent`` False: the inputs contradict the configured vehicle (its masses
        against the bellows, plausibility.py), which no waiting mends: fault."""
        if stale_bits & CORE_BITS:
            self._core_stale_since = t if self._core_stale_since is None else self._core_stale_since
        else:
            self._core_stale_since = None
        healthy = seen_all and stale_bits == 0 and finite
        if healthy:
            self._healthy_since = t if self._healthy_since is None else self._healthy_since
        else:
            self._healthy_since = None
        if not seen_all:
            self.state = 0
        elif not finite or not consistent or (self._core_stale_since is not None
                                              and t - self._core_stale_since >= self.fault_time):
            self.state = 4
        elif stale_bits:
            self.state = 3
        elif (self._healthy_since is None or t - self._healthy_since < self.converge_time
              or not converged):
            self.state = 1
        elif not plausible:
            self.state = 3
        else:
            self.state = 2
        return self.state


def outputs_valid(state: int, stale_bits: int) -> Mapping[str, bool]:
    """Per-output validity: nothing before ``valid``; in ``degraded`` what the stale
    groups do not feed (nothing when a plausibility gate failed with every input
    fresh); nothing in ``fault``. Read-only, shared between calls."""
    if state == 2:
        return _ALL_VALID
    if state == 3 and stale_bits:
        return cached_mask(stale_bits)
    return _NONE_VALID


_ALL_VALID: Mapping[str, bool] = MappingProxyType(dict.fromkeys(DEPENDS, True))
_NONE_VALID: Mapping[str, bool] = MappingProxyType(dict.fromkeys(DEPENDS, False))


def finite(values: Mapping[str, float | None]) -> bool:
    return all(v is not None and math.isfinite(v) for v in values.values())
