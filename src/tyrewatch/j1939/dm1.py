"""J1939-73 DM1 (active diagnostic trouble codes, PGN 65226): tyrewatch's missing inputs.

A DTC names the SPN of an input signal the estimator uses and a failure mode (FMI):

* FMI 9 *abnormal update rate*: no valid value for three of the group's cycles (the
  TFE_STATUS stale bit) — frames stopped, or they carry "not available". J1939-73's
  FMI 9 is data not received at the rate the controller requires, which is what a
  stale input is; inputs.py already treats n/a like a frame that never came.
* FMI 19 *received network data in error*: the sender put the J1939 error indicator
  (0xFE, 0xFExx) in the field (``Decoded.errors``) — J1939-73 defines FMI 19 as exactly
  that. It replaces FMI 9 for the same SPN: the sender has said why the value is missing.
* FMI 2 *data erratic*: values that arrive, in range and on time, and that the
  estimator's plausibility checks find wrong (``estimator/plausibility.py``: stuck, too
  noisy, against the wheels, the sibling bellows, the yaw rates), for as long as the
  checks hold the finding. Beside any FMI 9 or 19 of the same SPN: a different failure.
  FMI 13 (out of calibration) is a fault of the sensor's calibration, which tyrewatch
  cannot see.

Lamps: all off, always. tyrewatch is an estimator that commands nothing, so no input it
misses makes the truck unsafe to drive; lighting the amber lamp whenever a trailer
without the sensor node is hitched would teach drivers to ignore it. Flash bits 11 (do
not flash). The DTCs still tell a diagnostic tool what is missing.

Frames (J1939-73, DTC conversion method version 4, CM = 0): bytes 1-2 lamps, then 4
bytes per DTC — SPN bits 0-7, SPN bits 8-15, SPN bits 16-18 in the top 3 bits with the
FMI below, the occurrence count (7 bits, saturating at 126; 127 = n/a) with CM in bit 8.
No DTC: SPN = FMI = OC = 0. One DTC (or none): a single 8-byte frame padded with
0xFF 0xFF. Two or more: a BAM (:mod:`tyrewatch.j1939.transport`).

SPNs: the standard SPNs of the signals (J1939-71); the TRLR_* groups are proprietary
and have none, so they get SPNs of the proprietary range 520192-524287 by the rule
``520192 + 16 × PS + field`` (PS: the PGN's low byte, field: the 16-bit field's number
from 0) — the range holds exactly 256 × 16 SPNs, one per field of every proprietary B
group. docs/j1939.md proposes this for the contract.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

import can

from tyrewatch.j1939 import transport
from tyrewatch.j1939.codec import STALE_BIT, make_id

PGN_DM1 = 65226  # 0xFECA
PRIORITY = 6  # J1939-73 default priority of DM1
PERIOD = 1.0  # s

FMI_DATA_ERRATIC = 2
FMI_ABNORMAL_UPDATE_RATE = 9
FMI_NETWORK_DATA_IN_ERROR = 19
OCCURRENCE_MAX = 126  # 127 is "not available"
SPN_MAX = (1 << 19) - 1

LAMPS_OFF = b"\x00\xff"  # four lamps off (00), four flash fields "do not flash" (11)
NO_DTC = b"\x00\x00\x00\x00"
PADDING = b"\xff\xff"

PROPRIETARY_SPN_FIRST = 520192
PROPRIETARY_SPN_LAST = 524287


def proprietary_spn(pgn: int, field: int) -> int:
    """tyrewatch's SPN for field ``field`` (0..15) of proprietary B group ``pgn``."""
    if not 0xFF00 <= pgn <= 0xFFFF or not 0 <= field < 16:
        raise ValueError(f"PGN {pgn:#x} field {field}: only fields 0..15 of PGNs 0xFF00..0xFFFF")
    return PROPRIETARY_SPN_FIRST + 16 * (pgn & 0xFF) + field


def _fields(pgn: int, *names: str) -> dict[str, int]:
    return {name: proprietary_spn(pgn, i) for i, name in enumerate(names)}


#: Input group → {signal the estimator uses: its SPN}; the signals inputs.py maps.
INPUT_SPNS: dict[str, dict[str, int]] = {
    "VDC2": {"SteerWheelAngle": 1807, "YawRate": 1808, "LateralAcceleration": 1809,
             "LongitudinalAcceleration": 1810},
    "HRW": {"FrontAxleLeftWheelSpeed": 1592, "FrontAxleRightWheelSpeed": 1593,
            "RearAxleLeftWheelSpeed": 1594, "RearAxleRightWheelSpeed": 1595},
    "EEC1": {"ActualEnginePercentTorque": 513},
    "ETC2": {"TransmissionActualGearRatio": 526},
    "EBC3": {"BrkApplPressFrontAxleLeftWheel": 1091, "BrkApplPressFrontAxleRightWheel": 1092,
             "BrkApplPressRearAxle1LeftWheel": 1093, "BrkApplPressRearAxle1RightWheel": 1094},
    "ASC4": {"BellowPressFrontAxleLeft": 1725, "BellowPressFrontAxleRight": 1726,
             "BellowPressRearAxleLeft": 1727, "BellowPressRearAxleRight": 1728},
    "TRLR_DYN": _fields(0xFF10, "TrailerYawRate", "TrailerLateralAcceleration",
                        "TrailerLongitudinalAcceleration", "ArticulationAngle"),
    "TRLR_WS": _fields(0xFF11, "Axle1LeftWheelSpeed", "Axle1RightWheelSpeed", "Axle2LeftWheelSpeed",
                       "Axle2RightWheelSpeed"),
    "TRLR_SUSP1": _fields(0xFF12, "Axle1LeftBellowPressure", "Axle1RightBellowPressure",
                          "Axle2LeftBellowPressure", "Axle2RightBellowPressure"),
    "TRLR_SUSP2": _fields(0xFF13, "Axle3LeftBellowPressure", "Axle3RightBellowPressure",
                          "TrailerBrakePressure"),
}
#: Signals that may be absent by design (n/a when no hitch-angle sensor is fitted, the
#: angle then integrated from the yaw rates): a stale group is no DTC for them, an error
#: value still is.
OPTIONAL_SIGNALS = frozenset({("TRLR_DYN", "ArticulationAngle")})


class Dtc(NamedTuple):
    """A diagnostic trouble code: SPN and FMI (the occurrence count is :class:`Dm1`'s)."""

    spn: int
    fmi: int

    def encode(self, occurrence: int) -> bytes:
        """The 4 DTC bytes (conversion method version 4, CM = 0)."""
        if not 0 <= self.spn <= SPN_MAX or not 0 <= self.fmi <= 31:
            raise ValueError(f"DTC SPN {self.spn} FMI {self.fmi}: SPN must be 0..{SPN_MAX}, FMI 0..31")
        if not 0 <= occurrence <= 127:
            raise ValueError(f"occurrence count {occurrence}: must be 0..127")
        return bytes((self.spn & 0xFF, (self.spn >> 8) & 0xFF, (self.spn >> 16) << 5 | self.fmi, occurrence))


def input_dtcs(stale_bits: int, errors: Mapping[str, Iterable[str]] | None = None,
               erratic: Iterable[tuple[str, str]] = ()) -> frozenset[Dtc]:
    """The DTCs of the inputs: ``stale_bits`` the TFE_STATUS stale-input field (FMI 9 for
    every required signal of a stale group), ``errors`` group → signals received with the
    error indicator (FMI 19, which replaces FMI 9 for that SPN), ``erratic`` the (group,
    signal) the plausibility checks find wrong (FMI 2). Signals the estimator does not
    use are no DTC."""
    dtcs = {Dtc(spn, FMI_DATA_ERRATIC) for spn in (INPUT_SPNS.get(g, {}).get(s) for g, s in erratic)
            if spn is not None}
    in_error: set[int] = set()
    for group, signals in (errors or {}).items():
        spns = INPUT_SPNS.get(group, {})
        in_error.update(spns[s] for s in signals if s in spns)
    dtcs.update(Dtc(spn, FMI_NETWORK_DATA_IN_ERROR) for spn in in_error)
    for group, bit in STALE_BIT.items():
        if stale_bits >> bit & 1:
            dtcs.update(Dtc(spn, FMI_ABNORMAL_UPDATE_RATE) for signal, spn in INPUT_SPNS[group].items()
                        if (group, signal) not in OPTIONAL_SIGNALS and spn not in in_error)
    return frozenset(dtcs)


class Dm1:
    """The DM1 of one source address: active DTCs, their occurrence counts, the frames.

    :meth:`observe` the active DTCs as often as they are known (every estimator cycle, so
    that a short fault still counts as an occurrence); :meth:`poll` each cycle returns a
    DM1 once per ``period``; :meth:`update` is both at once. ``source_address`` None
    (no address claimed, or listen only) sends nothing. A BAM's frames are stamped with
    their send times, in the future: hold them in a :class:`transport.Outbox`, and drop
    them when the address changes. A DM1 never starts before the previous one's last
    packet, plus a packet interval, has gone.
    """

    def __init__(self, source_address: int | None = 0xA0, *, period: float = PERIOD,
                 packet_interval: float = transport.INTERVAL_MIN, priority: int = PRIORITY) -> None:
        self.source_address = source_address
        self.period = period
        self.packet_interval = packet_interval
        self.priority = priority
        self.active: frozenset[Dtc] = frozenset()
        self.occurrences: dict[Dtc, int] = {}  # every DTC ever active (a DM2 would list the rest)
        self._next_due: float | None = None
        self._free_at = float("-inf")  # when the previous DM1's last packet is out

    def observe(self, active: Iterable[Dtc]) -> None:
        """The DTCs active now; each one that was not counts one more occurrence."""
        now = frozenset(active)
        for dtc in now - self.active:
            self.occurrences[dtc] = min(self.occurrences.get(dtc, 0) + 1, OCCURRENCE_MAX)
        self.active = now

    def payload(self) -> bytes:
        """The DM1 data: lamps, then every active DTC by SPN and FMI (or the no-DTC code)."""
        if not self.active:
            return LAMPS_OFF + NO_DTC
        return LAMPS_OFF + b"".join(d.encode(self.occurrences[d]) for d in sorted(self.active))

    def frames(self, t: float) -> list[can.Message]:
        """The DM1 of the active DTCs, starting at ``t`` (or when the previous one is out)."""
        if self.source_address is None:
            return []
        start = max(t, self._free_at)
        data = self.payload()
        if len(data) <= 6:
            self._free_at = start
            can_id = make_id(PGN_DM1, self.source_address, self.priority)
            return [can.Message(timestamp=start, arbitration_id=can_id, is_extended_id=True, dlc=8,
                                data=data + PADDING, is_rx=False)]
        frames = transport.bam(PGN_DM1, data, self.source_address, start, interval=self.packet_interval)
        self._free_at = frames[-1].timestamp + self.packet_interval
        return frames

    def poll(self, t: float) -> list[can.Message]:
        """The DM1 when one is due (the first poll, then every ``period``), else nothing."""
        due = self._next_due
        if due is not None and t < due:
            return []
        # Keep to the 1 s grid unless a whole period was missed (e.g. the loop stalled).
        if due is None or t - due >= self.period:
            self._next_due = t + self.period
        else:
            self._next_due = due + self.period
        return self.frames(t)

    def update(self, active: Iterable[Dtc], t: float) -> list[can.Message]:
        """:meth:`observe` then :meth:`frames`: for a caller that knows the DTCs once a second."""
        self.observe(active)
        return self.frames(t)


class Dm1Source:
    """The daemon's DM1, fed once a second with what the estimate knows.

    ``update(t, stale_bits, errors, erratic)``: ``stale_bits`` the TFE_STATUS stale-input
    field; ``errors`` the input groups received with the error indicator in the fields
    the estimator uses (every such field gets FMI 19), or a mapping group → the signals
    in error (only those); ``erratic`` the (group, signal) the plausibility checks find
    wrong (FMI 2). Frames as :meth:`Dm1.frames`, from ``source_address``.
    """

    def __init__(self, source_address: int | None = 0xA0, **options: Any) -> None:
        self.dm1 = Dm1(source_address, **options)

    def update(self, t: float, stale_bits: int, errors: Iterable[str] | Mapping[str, Iterable[str]] = (),
               erratic: Iterable[tuple[str, str]] = ()) -> list[can.Message]:
        in_error: Mapping[str, Iterable[str]] = errors if isinstance(errors, Mapping) else {
            group: INPUT_SPNS.get(group, {}).keys() for group in errors}
        return self.dm1.update(input_dtcs(stale_bits, in_error, erratic), t)

    def active_count(self) -> int:
        return len(self.dm1.active)
