"""What a run of the estimator did, accumulated one cycle at a time.

``tyrewatch replay`` prints it at the end; the daemon and ``tyrewatch diag`` can feed
the same :class:`Summary` from their own cycles. Everything is counted in estimator
cycles, so times are cycles × period: a replayed log and a live run of the same
traffic give the same figures.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from tyrewatch.estimator.core import (
    ROUGH_ROAD_KPA,
    ROUGHNESS_NAMES,
    TRAILER_ADOPTED,
    TRAILER_REFUSED,
    Estimate,
    State,
)
from tyrewatch.j1939.codec import STALE_BIT
from tyrewatch.names import OUTPUT_NAMES

FORCE_NAMES = tuple(n for n in OUTPUT_NAMES if not n.startswith("ltr_"))
LTR_NAMES = tuple(n for n in OUTPUT_NAMES if n.startswith("ltr_"))
# Peak-force rows of the report: fx and fy per unit (INTERFACE.md section 2 order),
# then the wheel loads left / right per axle.
_FORCE_ROWS = (
    ("fx", ("fx_front", "fx_rear", "fx_trailer", "fx_hitch")),
    ("fy", ("fy_front", "fy_rear", "fy_trailer", "fy_hitch")),
)
_WHEEL_ROWS = (("front", "rear"), ("trailer1", "trailer2"), ("trailer3",))
_STALE_PER_LINE = 5
_ERRATIC_PER_LINE = 3


@dataclass
class Peak:
    """The largest magnitude an output reached while valid: its signed value and when."""

    value: float
    t_ns: int


class Summary:
    """Cycles, states, stale inputs and peak outputs of a run of the estimator."""

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.cycles = 0
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.states: Counter[State] = Counter()
        self.stale_cycles: dict[str, int] = dict.fromkeys(STALE_BIT, 0)
        # Cycles each input was found wrong by the plausibility checks (DM1's FMI 2).
        self.erratic_cycles: Counter[str] = Counter()
        self.peaks: dict[str, Peak] = {}
        # Per axle, cycles with its bellows' roughness above the rough-road gate.
        self.rough_cycles: dict[str, int] = dict.fromkeys(ROUGHNESS_NAMES, 0)
        # The trailer the estimator computed with: the config's (mass kg, king pin to CoG
        # m), and each adoption or refusal of the bellows' weighing: (t_ns, state, kg, m).
        self.trailer_configured: tuple[float, float] | None = None
        self.trailer_events: list[tuple[int, int, float, float]] = []
        self._trailer_state = -1
        self._trailer_adoptions = 0.0

    def add(self, t_ns: int, estimate: Estimate, erratic: Iterable[str] = ()) -> None:
        """One estimator cycle at ``t_ns``; ``erratic``: the inputs ("GROUP.Signal") the
        plausibility checks find wrong in it (``Pipeline.erratic_names``)."""
        for name in erratic:
            self.erratic_cycles[name] += 1
        if self.first_ns is None:
            self.first_ns = t_ns
        self.last_ns = t_ns
        self.cycles += 1
        self.states[State(estimate.state)] += 1
        stale = int(estimate.stale)
        if stale:
            for group, bit in STALE_BIT.items():
                if stale >> bit & 1:
                    self.stale_cycles[group] += 1
        diagnostics = estimate.diagnostics
        weighing = diagnostics.get("trailer_weighing")
        if weighing is not None:
            self._note_trailer(t_ns, int(weighing), diagnostics)
        # Only while the road is judged rough (the median axle, ``Plausibility.rough_road``):
        # one noisy bellow raises its own axle's roughness, which is the sensor, not the road.
        if diagnostics.get("rough_road", 0.0) == 1.0:
            for name in ROUGHNESS_NAMES:
                if diagnostics.get(name, 0.0) > ROUGH_ROAD_KPA:
                    self.rough_cycles[name] += 1
        peaks = self.peaks
        for name, value in estimate.values.items():
            if value is None or value != value:  # not valid, or NaN
                continue
            peak = peaks.get(name)
            if peak is None or abs(value) > abs(peak.value):
                peaks[name] = Peak(float(value), t_ns)

    def _note_trailer(self, t_ns: int, state: int, diagnostics: Mapping[str, float]) -> None:
        adoptions = diagnostics.get("trailer_adoptions", 0.0)
        if state == self._trailer_state and adoptions == self._trailer_adoptions:
            return
        mass = diagnostics.get("trailer_mass", math.nan)
        lft = diagnostics.get("trailer_hitch_to_cog", math.nan)
        if self.trailer_configured is None:
            self.trailer_configured = (mass, lft)
        # An adoption is a new count; a refusal a new state (a weighing that keeps the
        # trailer adopted before returns to "adopted" without a new count).
        if adoptions != self._trailer_adoptions:
            self.trailer_events.append((t_ns, TRAILER_ADOPTED, mass, lft))
        elif state == TRAILER_REFUSED:
            self.trailer_events.append((t_ns, TRAILER_REFUSED, mass, lft))
        self._trailer_state, self._trailer_adoptions = state, adoptions

    @property
    def seconds(self) -> float:
        """Time covered: one period per cycle."""
        return self.cycles * self.period_ns / 1e9

    def fraction(self, cycles: int) -> float:
        return cycles / self.cycles if self.cycles else 0.0

    def stale_seconds(self, group: str) -> float:
        return self.stale_cycles[group] * self.period_ns / 1e9

    @property
    def valid_fraction(self) -> float:
        return self.fraction(self.states[State.VALID])

    def since_start(self, t_ns: int) -> float:
        return (t_ns - (self.first_ns or 0)) / 1e9

    def lines(self) -> list[str]:
        """The estimate part of the report: validity, stale and erratic inputs, rough road, the trailer
        weighed, peaks (≤ 16 lines, and one for every three inputs found erratic)."""
        if not self.cycles:
            return ["  estimator    no cycle ran"]
        others = ", ".join(f"{s.name.lower()} {100 * self.fraction(self.states[s]):.1f} %"
                           for s in State if s != State.VALID and self.states[s])
        out = [f"  validity     valid {100 * self.valid_fraction:.1f} % of {self.cycles} cycles"
               + (f" ({others})" if others else "")]
        groups = list(STALE_BIT)
        for i in range(0, len(groups), _STALE_PER_LINE):
            label = "stale s (%)" if i == 0 else ""
            out.append(f"  {label:<12} " + "  ".join(
                f"{g} {self.stale_seconds(g):.2f} ({100 * self.fraction(self.stale_cycles[g]):.1f})"
                for g in groups[i:i + _STALE_PER_LINE]))
        if self.erratic_cycles:
            # Arriving, in range, and wrong: why the validity above is what it is, when no
            # group was stale (docs/reliability.md).
            found = sorted(self.erratic_cycles.items())
            for i in range(0, len(found), _ERRATIC_PER_LINE):
                label = "erratic s(%)" if i == 0 else ""
                out.append(f"  {label:<12} " + "  ".join(
                    f"{name} {c * self.period_ns / 1e9:.2f} ({100 * self.fraction(c):.1f})"
                    for name, c in found[i:i + _ERRATIC_PER_LINE]))
        rough = {n.removeprefix("bellow_roughness_"): c for n, c in self.rough_cycles.items() if c}
        if rough:
            # The wheel loads there miss the axles' hop, which no bellow pressure contains.
            out.append("  rough road   s (%) " + "  ".join(
                f"{axle} {c * self.period_ns / 1e9:.2f} ({100 * self.fraction(c):.1f})"
                for axle, c in rough.items()))
            out.append("               the wheel loads there miss the axles' hop, which the bellow pressures "
                       "do not carry (docs/vertical.md)")
        out += self._trailer_lines()
        ltr = [f"{n[4:]} {self._peak(n, 1.0, '.3f')}" for n in LTR_NAMES]
        out.append("  peak |LTR|   " + "   ".join(ltr))
        out.append("  peak forces  kN, the largest magnitude while valid (at s from the start)")
        for label, names in _FORCE_ROWS:
            out.append(f"    {label}  " + "   ".join(
                f"{n.split('_', 1)[1]} {self._peak(n, 1e-3, '.1f')}" for n in names))
        for i, axles in enumerate(_WHEEL_ROWS):
            label = "fz  left / right  " if i == 0 else ""
            out.append(f"    {label:<18}" + "   ".join(
                f"{a} {self._peak(f'fz_{a}_left', 1e-3, '.1f')} / {self._peak(f'fz_{a}_right', 1e-3, '.1f')}"
                for a in axles if f"fz_{a}_left" in OUTPUT_NAMES))
        return out

    def _trailer_lines(self) -> list[str]:
        """What the bellows' weighing of the trailer changed (nothing: no line)."""
        out: list[str] = []
        for t_ns, state, mass, lft in self.trailer_events[-3:]:
            label = "trailer" if not out else ""
            head = f"  {label:<12} weighed by its bellows at {self.since_start(t_ns):.2f} s: "
            if state == TRAILER_ADOPTED:
                out.append(head + f"{mass:.0f} kg, CoG {lft:.2f} m behind the king pin, adopted")
            else:
                out.append(head + "no trailer fits these loads with the configured tractor (its mass? a "
                           "bellow?), not adopted")
        if out and self.trailer_configured is not None:
            mass, lft = self.trailer_configured
            out.append(f"               the config's: {mass:.0f} kg, CoG {lft:.2f} m behind the king pin "
                       "(docs/model.md § 4)")
        return out

    def _peak(self, name: str, scale: float, fmt: str) -> str:
        p = self.peaks.get(name)
        if p is None:
            return "never valid"
        return f"{p.value * scale:{fmt}} ({self.since_start(p.t_ns):.2f})"


def decoder_lines(frames_read: int, decoded: Mapping[str, int], rejected: Mapping[str, int]) -> list[str]:
    """Frames read and decoded, and the decoder's rejections by kind (its counters)."""
    n_decoded = sum(decoded.values())
    problems = ", ".join(f"{k} {v}" for k, v in sorted(rejected.items(), key=lambda kv: (-kv[1], kv[0])) if v)
    return [f"  frames       {frames_read} read, {n_decoded} decoded",
            f"  rejected     {problems or 'none'}"]
