"""The J1939 codec (INTERFACE.md sections 1 and 2).

Payloads and identifiers are computed by hand in the comments (bytes numbered from 1,
little-endian); they are deliberately not produced with cantools or the codec itself.
"""

from __future__ import annotations

import math
import random
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from tyrewatch.config import BusConfig
from tyrewatch.j1939 import (
    GLOBAL,
    INPUT_GROUPS,
    OUTPUT_GROUPS,
    OUTPUT_NAMES,
    REJECTIONS,
    SENSOR_NODE_GROUPS,
    STALE_BIT,
    STATES,
    InputDecoder,
    OutputEncoder,
    database,
    make_id,
    parse_id,
)

NAN = math.nan


def frame(can_id: int, payload: str | bytes, t: float = 0.0, **kw) -> can.Message:
    data = bytes.fromhex(payload) if isinstance(payload, str) else payload
    return can.Message(timestamp=t, arbitration_id=can_id, is_extended_id=kw.pop("is_extended_id", True),
                       data=data, **kw)


def same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-12, abs=1e-12)


def hexbytes(msg: can.Message) -> str:
    return bytes(msg.data).hex(" ").upper()


# ----------------------------------------------------------------- identifiers


def test_identifiers_and_pdu1_destination():
    # RQST (PGN 59904 = 0xEA00, PDU1) from 0x17 to 0xA0 at priority 6:
    # 6 << 26 | 0xEA << 16 | 0xA0 << 8 | 0x17 = 0x18EAA017
    assert make_id(59904, 0x17, 6, 0xA0) == 0x18EAA017
    assert parse_id(0x18EAA017) == (6, 59904, 0x17, 0xA0)
    assert parse_id(0x18EAFF17).destination == GLOBAL and parse_id(0x18EAFF17).pgn == 59904
    # PDU2: PS is part of the PGN, the destination is global
    assert parse_id(0x0CFE6E0B) == (3, 65134, 0x0B, GLOBAL)
    assert make_id(0xFF40, 0xA0) == 0x18FF40A0
    # data page 1: 0x1FE6E is a different PGN
    assert parse_id(0x19FE6E0B).pgn == 0x1FE6E
    with pytest.raises(ValueError):
        make_id(0xEA12, 0x17)  # a PDU1 PGN has no low byte


def test_database_pgn_index():
    db = database()
    assert db.by_pgn[0xF009].name == "VDC2"
    assert db.by_pgn[59904].name == "RQST" and db.group("RQST").pdu1
    assert db.group("AC").pgn == 60928 and db.group("DM1").pgn == 65226
    assert db.group("HRW").priority == 2 and db.group("HRW").source == 0x0B
    assert db.group("TRLR_DYN").signal("ArticulationAngle").raw_max == 0xFAFF
    expected = {"VDC2": 61449, "HRW": 65134, "EEC1": 61444, "ETC2": 61445, "EBC3": 65197,
                "ASC4": 65112, "CCVS1": 65265, "TRLR_DYN": 65296, "TRLR_WS": 65297,
                "TRLR_SUSP1": 65298, "TRLR_SUSP2": 65299, "TFE_LAT": 65344, "TFE_LON": 65345,
                "TFE_FZ1": 65346, "TFE_FZ2": 65347, "TFE_FZ3": 65348, "TFE_STATUS": 65349}
    assert {n: db.group(n).pgn for n in expected} == expected


def test_contract_constants_match_the_dbc_and_interface():
    db = database()
    names = [s.name for g in OUTPUT_GROUPS for s in db.group(g).signals if s.name != "Reserved"]
    assert tuple(names) == OUTPUT_NAMES
    choices = db.group("TFE_STATUS").message.get_signal_by_name("state").choices
    assert tuple(str(choices[i]) for i in range(5)) == STATES
    assert STALE_BIT == {"VDC2": 0, "HRW": 1, "EEC1": 2, "ETC2": 3, "EBC3": 4, "ASC4": 5,
                         "TRLR_DYN": 6, "TRLR_WS": 7, "TRLR_SUSP1": 8, "TRLR_SUSP2": 9}
    assert set(INPUT_GROUPS) == set(STALE_BIT) | {"CCVS1"}


# ----------------------------------------------------------------- input groups

# (identifier, payload, expected values (all signals of the group), expected errors)
INPUTS = [
    (
        0x18F0090B,  # VDC2 from the brake controller
        # B1-2 0x7D00 = 32000: 32000/1024 - 31.374 = -0.124 rad; B3 = 32 | 1 << 6 = 0x60
        # B4-5 0x8000: 4 - 3.92 = 0.08 rad/s; B6-7 0x7E00 = 32256: 15.75 - 15.687 = 0.063
        # B8 130: 13.0 - 12.5 = 0.5 m/s²
        "00 7D 60 00 80 00 7E 82",
        {"SteerWheelAngle": -0.124, "SteerWheelTurnCounter": 0.0, "SteerWheelAngleSensorType": 1.0,
         "YawRate": 0.08, "LateralAcceleration": 0.063, "LongitudinalAcceleration": 0.5},
        (),
    ),
    (
        0x08FE6E0B,  # HRW, priority 2
        # 0x3C00 = 15360 / 256 = 60.0 km/h; 0xFE12 error; 0x3C40 = 60.25; 0xFFFF n/a
        "00 3C 12 FE 40 3C FF FF",
        {"FrontAxleLeftWheelSpeed": 60.0, "FrontAxleRightWheelSpeed": NAN,
         "RearAxleLeftWheelSpeed": 60.25, "RearAxleRightWheelSpeed": NAN},
        ("FrontAxleRightWheelSpeed",),
    ),
    (
        0x0CF00400,  # EEC1 from the engine
        # B1 0xF1: torque mode 1, high-resolution torque 15 (n/a); B2 0xFE error;
        # B3 0xAF = 175 - 125 = 50 %; B4-5 0x2EE0 = 12000 * 0.125 = 1500 rpm;
        # B6 0x11 = 17; B7 low nibble 0 (starter mode); B8 0xFF n/a
        "F1 FE AF E0 2E 11 F0 FF",
        {"EngineTorqueMode": 1.0, "ActlEngPrcntTorqueHighResolution": NAN,
         "DriversDemandEngPercentTorque": NAN, "ActualEnginePercentTorque": 50.0,
         "EngineSpeed": 1500.0, "SrcAddrssOfCntrllngDvcForEngCtrl": 17.0, "EngineStarterMode": 0.0,
         "EngineDemandPercentTorque": NAN},
        ("DriversDemandEngPercentTorque",),
    ),
    (
        0x18F00503,  # ETC2 from the transmission
        # B1 0x88 = 136 - 125 = 11; B2-3 0x0C1C = 3100 * 0.001 = 3.1; B4 0xFB = 251 (park:
        # above the valid range, not a gear); B5-8 n/a
        "88 1C 0C FB FF FF FF FF",
        {"TransmissionSelectedGear": 11.0, "TransmissionActualGearRatio": 3.1,
         "TransmissionCurrentGear": NAN, "TransmissionRequestedRange": NAN,
         "TransmissionCurrentRange": NAN},
        (),
    ),
    (
        0x18FEAD0B,  # EBC3: B1..B4 20, 21, 0, 250 (the largest valid) × 5 kPa; B5-8 n/a
        "14 15 00 FA FF FF FF FF",
        {"BrkApplPressFrontAxleLeftWheel": 100.0, "BrkApplPressFrontAxleRightWheel": 105.0,
         "BrkApplPressRearAxle1LeftWheel": 0.0, "BrkApplPressRearAxle1RightWheel": 1250.0,
         "BrkApplPressRearAxle2LeftWheel": NAN, "BrkApplPressRearAxle2RightWheel": NAN,
         "BrkApplPressRearAxle3LeftWheel": NAN, "BrkApplPressRearAxle3RightWheel": NAN},
        (),
    ),
    (
        0x18FE582F,  # ASC4: 0x1388 = 5000 × 0.1 = 500 kPa; 0x1403 = 512.3; 0x1F40 = 800; 1 = 0.1
        "88 13 03 14 40 1F 01 00",
        {"BellowPressFrontAxleLeft": 500.0, "BellowPressFrontAxleRight": 512.3,
         "BellowPressRearAxleLeft": 800.0, "BellowPressRearAxleRight": 0.1},
        (),
    ),
    (
        0x18FEF100,  # CCVS1: B1 0xF4 = 00 01 11 11 (LSB first: 0, 1, n/a, n/a);
        # B2-3 0x5580 = 21888 / 256 = 85.5 km/h; B4 0x14 = 00 01 01 00 (0, 1, 1, 0);
        # B5 0xFF n/a ×4; B6 0x50 = 80 km/h; B7 0xFF: PTO 31 n/a, states 7 n/a; B8 n/a ×4
        "F4 80 55 14 FF 50 FF FF",
        {"TwoSpeedAxleSwitch": 0.0, "ParkingBrakeSwitch": 1.0, "CruiseCtrlPauseSwitch": NAN,
         "ParkBrakeReleaseInhibitRq": NAN, "WheelBasedVehicleSpeed": 85.5, "CruiseCtrlActive": 0.0,
         "CruiseCtrlEnableSwitch": 1.0, "BrakeSwitch": 1.0, "ClutchSwitch": 0.0,
         "CruiseCtrlSetSwitch": NAN, "CruiseCtrlCoastSwitch": NAN, "CruiseCtrlResumeSwitch": NAN,
         "CruiseCtrlAccelerateSwitch": NAN, "CruiseCtrlSetSpeed": 80.0, "PTOGovernorState": NAN,
         "CruiseCtrlStates": NAN, "EngineIdleIncrementSwitch": NAN, "EngineIdleDecrementSwitch": NAN,
         "EngineTestModeSwitch": NAN, "EngineShutdownOverrideSwitch": NAN},
        (),
    ),
    (
        0x18FF10A1,  # TRLR_DYN: 0x770A = 30474; 0x717F = 29055; 0x817F = 33151; 0xFFFF no hitch sensor
        "0A 77 7F 71 7F 81 FF FF",
        {"TrailerYawRate": 30474 / 8192 - 3.92, "TrailerLateralAcceleration": 29055 / 2048 - 15.687,
         "TrailerLongitudinalAcceleration": 33151 / 2048 - 15.687, "ArticulationAngle": NAN},
        (),
    ),
    (
        0x18FF11A1,  # TRLR_WS: 0x3200 = 50 km/h; 0x3240 = 50.25; 0xFAFF the largest valid; 0xFB00 reserved
        "00 32 40 32 FF FA 00 FB",
        {"Axle1LeftWheelSpeed": 50.0, "Axle1RightWheelSpeed": 50.25,
         "Axle2LeftWheelSpeed": 0xFAFF / 256, "Axle2RightWheelSpeed": NAN},
        (),
    ),
    (
        0x18FF12A1,  # TRLR_SUSP1: 0x1194 = 450.0 kPa; 0x11CB = 455.5; 0xFEFF error; 0 = 0.0
        "94 11 CB 11 FF FE 00 00",
        {"Axle1LeftBellowPressure": 450.0, "Axle1RightBellowPressure": 455.5,
         "Axle2LeftBellowPressure": NAN, "Axle2RightBellowPressure": 0.0},
        ("Axle2LeftBellowPressure",),
    ),
    (
        0x18FF13A1,  # TRLR_SUSP2: 450.0, 455.5 kPa; 0x04B0 = 1200 × 0.1 = 120 kPa; reserved 0xFFFF
        "94 11 CB 11 B0 04 FF FF",
        {"Axle3LeftBellowPressure": 450.0, "Axle3RightBellowPressure": 455.5,
         "TrailerBrakePressure": 120.0, "Reserved": NAN},
        (),
    ),
]


@pytest.mark.parametrize(("can_id", "payload", "values", "errors"), INPUTS,
                         ids=[database().by_pgn[parse_id(c[0]).pgn].name for c in INPUTS])
def test_decode_input_groups(can_id, payload, values, errors):
    dec = InputDecoder()
    d = dec.decode(frame(can_id, payload, t=12.5))
    assert d is not None, dec.counters
    ident = parse_id(can_id)
    assert (d.pgn, d.source, d.priority, d.timestamp) == (ident.pgn, ident.source, ident.priority, 12.5)
    assert d.values.keys() == values.keys()
    for name, value in values.items():
        assert same(d.values[name], value), (name, d.values[name], value)
    assert d.errors == errors
    assert all(isinstance(v, float) for v in d.values.values())
    assert not dec.counters and dec.decoded == {d.name: 1}


def test_not_available_and_error_ranges_are_nan():
    dec = InputDecoder()
    for raw16 in (0xFB00, 0xFDFF, 0xFE00, 0xFEFF, 0xFF00, 0xFFFF):
        lo, hi = raw16 & 0xFF, raw16 >> 8
        d = dec.decode(frame(0x0CFE6E0B, bytes([lo, hi, 0xFF, 0xFA, 0, 0, 0, 0])))
        assert math.isnan(d.values["FrontAxleLeftWheelSpeed"]), hex(raw16)
        assert d.values["FrontAxleRightWheelSpeed"] == 0xFAFF / 256
        assert d.values["RearAxleLeftWheelSpeed"] == 0.0
        assert ("FrontAxleLeftWheelSpeed" in d.errors) == (0xFE00 <= raw16 <= 0xFEFF)
    for raw8, nan in ((0xFA, False), (0xFB, True), (0xFE, True), (0xFF, True)):
        d = dec.decode(frame(0x18FEAD0B, bytes([raw8] + [0] * 7)))
        assert math.isnan(d.values["BrkApplPressFrontAxleLeftWheel"]) == nan
        assert ("BrkApplPressFrontAxleLeftWheel" in d.errors) == (raw8 == 0xFE)


# ------------------------------------------------------------ rejected frames


VDC2 = "00 7D 60 00 80 00 7E 82"


@pytest.mark.parametrize(
    ("message", "key"),
    [
        (frame(0x18F0090B, VDC2, is_error_frame=True), "error_frame"),
        (can.Message(arbitration_id=0x18F0090B, is_extended_id=True, is_remote_frame=True, dlc=8),
         "remote"),
        (frame(0x0F009, VDC2, is_extended_id=False), "standard_id"),
        (frame(0x123, VDC2, is_extended_id=False), "standard_id"),
        (frame(0x18F0090B, "00 7D 60 00 80 00 7E"), "short_dlc"),
        (frame(0x18F0090B, ""), "short_dlc"),
        # A DLC that disagrees with the data: the shorter of the two is what the frame holds
        # (found by tests/test_fuzz_frames.py: a DLC of 3 over 8 bytes was decoded).
        (frame(0x18F0090B, VDC2, dlc=3), "short_dlc"),
        (frame(0x18F0090B, "00 7D 60", dlc=8), "short_dlc"),
        (frame(0x18F0090B, VDC2, t=math.nan), "bad_timestamp"),  # (was accepted)
        (frame(0x18F0090B, VDC2, t=-math.inf), "bad_timestamp"),
        (frame(0x18FEF200, VDC2), "unknown_pgn"),  # PGN 65266, not in the DBC
        (frame(0x19F0090B, VDC2), "unknown_pgn"),  # data page 1: PGN 0x1F009
        (frame(0x18EF10A1, VDC2), "unknown_pgn"),  # proprietary A (PDU1) to 0x10, not 0xFF10
        (frame(0x18EAA017, "00 EE 00"), "not_input"),  # RQST to us for Address Claimed
        (frame(0x18EEFF17, VDC2), "not_input"),  # someone's Address Claimed
        (frame(0x18FECA0B, VDC2), "not_input"),  # another ECU's DM1
        (frame(0x18FF40A0, VDC2), "own_output"),  # our TFE_LAT, echoed
        (frame(0x18FF4517, VDC2), "own_pgn_foreign_source"),  # TFE_STATUS from 0x17
        (frame(0x2FFFFFFFF, VDC2), "standard_id"),  # not a 29-bit identifier
    ],
    ids=lambda x: x if isinstance(x, str) else "",
)
def test_malformed_frames_are_counted(message, key):
    dec = InputDecoder()
    assert dec.decode(message) is None
    assert dec.counters == {key: 1}
    assert key in REJECTIONS
    assert not dec.decoded


def test_longer_frames_decode():
    dec = InputDecoder()
    d = dec.decode(frame(0x18F0090B, VDC2 + " 11 22 33 44", is_fd=True))
    assert d is not None and same(d.values["YawRate"], 0.08)
    d = dec.decode(frame(0x18F0090B, VDC2 + " 11 22", dlc=8))  # 10 bytes behind a DLC of 8
    assert d is not None and same(d.values["YawRate"], 0.08)


def test_a_frame_is_counted_once():
    """Accepted or rejected, never both (found by tests/test_fuzz_frames.py: a frame whose
    data was not bytes was counted as decoded, then as malformed when decoding raised)."""
    dec = InputDecoder()
    for bad in ("abcdefgh", [0] * 8, None):
        m = frame(0x18F0090B, VDC2)
        m.data = bad
        assert dec.decode(m) is None
    m = frame(0x18F0090B, VDC2)
    m.arbitration_id = float(0x18F0090B)  # equal to an accepted identifier, but no int
    assert dec.decode(frame(0x18F0090B, VDC2)) is not None and dec.decode(m) is None
    assert dec.decoded == {"VDC2": 1} and dec.counters == {"malformed": 4}


def test_any_priority_and_source():
    dec = InputDecoder()
    for priority in range(8):
        d = dec.decode(frame(make_id(0xF009, 0x33, priority), VDC2))
        assert d is not None and d.priority == priority and d.source == 0x33
    assert not dec.counters and dec.decoded == {"VDC2": 8}


def test_pinned_source():
    dec = InputDecoder.for_bus(BusConfig(sensor_node_address=0xA1))
    assert dec.decode(frame(0x18FF10A2, "00 80 00 80 00 80 FF FF")) is None
    assert dec.counters == {"wrong_source": 1}
    d = dec.decode(frame(0x18FF10A1, "00 80 00 80 00 80 FF FF"))
    assert d is not None and same(d.values["TrailerYawRate"], 4 - 3.92)
    assert dec.decode(frame(0x0CFF10A2, "00 80 00 80 00 80 FF FF")) is None
    assert dec.counters == {"wrong_source": 2}
    assert dec.seen_sources[0xFF10] == {0xA1, 0xA2}
    # only the sensor node's groups are pinned
    assert dec.decode(frame(0x18F00977, VDC2)) is not None
    with pytest.raises(ValueError, match="not an input group"):
        InputDecoder({"TFE_LAT": 0xA1})
    assert set(InputDecoder.for_bus(BusConfig())._plans) >= {0xFF10}
    assert all(p.pinned is None for p in InputDecoder.for_bus(BusConfig())._plans.values())
    assert SENSOR_NODE_GROUPS == ("TRLR_DYN", "TRLR_WS", "TRLR_SUSP1", "TRLR_SUSP2")


def test_conflicting_source_first_one_wins_until_it_falls_silent():
    dec = InputDecoder(source_timeout=1.0)
    hrw = "00 3C 00 3C 00 3C 00 3C"
    assert dec.decode(frame(0x08FE6E0B, hrw, t=0.0)).source == 0x0B
    assert dec.decode(frame(0x08FE6E33, hrw, t=0.5)) is None
    assert dec.counters == {"conflicting_source": 1}
    assert dec.decode(frame(0x08FE6E0B, hrw, t=0.6)) is not None
    assert dec.seen_sources[0xFE6E] == {0x0B, 0x33} and dec.active_sources[0xFE6E] == 0x0B
    assert dec.decode(frame(0x08FE6E33, hrw, t=1.5)) is None  # 0x0B silent for 0.9 s only
    assert dec.decode(frame(0x08FE6E33, hrw, t=1.7)).source == 0x33  # silent 1.1 s: taken over
    assert dec.decode(frame(0x08FE6E0B, hrw, t=1.8)) is None
    assert dec.counters == {"conflicting_source": 3}
    # other groups are independent
    assert dec.decode(frame(0x18F00933, VDC2, t=1.9)) is not None
    never = InputDecoder(source_timeout=None)
    never.decode(frame(0x08FE6E0B, hrw, t=0.0))
    assert never.decode(frame(0x08FE6E33, hrw, t=100.0)) is None
    dec.reset()
    assert not dec.counters and not dec.active_sources and not dec.decoded


def test_short_frame_does_not_choose_the_source():
    dec = InputDecoder()
    assert dec.decode(frame(0x08FE6E33, "00 3C")) is None
    assert dec.decode(frame(0x08FE6E0B, "00 3C 00 3C 00 3C 00 3C")) is not None
    assert dec.counters == {"short_dlc": 1}


def test_never_raises():
    dec = InputDecoder({"TRLR_WS": 0xA1})
    rng = random.Random(5)
    pgns = [0xF009, 0xFE6E, 0xF004, 0xF005, 0xFEAD, 0xFE58, 0xFEF1, 0xFF10, 0xFF11, 0xFF12, 0xFF13,
            0xFF40, 0xEA00, 0xEE00]
    for _ in range(3000):
        pgn = rng.choice(pgns) if rng.random() < 0.8 else rng.randrange(0x40000)
        if (pgn >> 8) & 0xFF < 240:
            pgn &= 0x3FF00
        data = bytes(rng.randrange(256) for _ in range(rng.choice([0, 1, 3, 7, 8, 8, 8, 12])))
        msg = can.Message(arbitration_id=make_id(pgn, rng.randrange(256), rng.randrange(8)),
                          is_extended_id=rng.random() < 0.95, is_remote_frame=rng.random() < 0.03,
                          is_error_frame=rng.random() < 0.03, data=data, timestamp=rng.random())
        d = dec.decode(msg)
        if d is not None:
            assert all(isinstance(v, float) for v in d.values.values())
    assert dec.decode(None) is None and dec.counters["malformed"] == 1
    assert sum(dec.decoded.values()) + sum(dec.counters.values()) == 3001


# ------------------------------------------------------------------- outputs


def test_output_frames_exact_bytes():
    enc = OutputEncoder()
    values = {
        # (12340 + 320000) / 10 = 33234 = 0x81D2; (-5000 + 320000) / 10 = 31500 = 0x7B0C
        "fy_front": 12340.0, "fy_rear": -5000.0, "fy_trailer": None, "fy_hitch": NAN,
        # -1230 → 31877 = 0x7C85; 8000 → 32800 = 0x8020; 400 kN → 72000 > 0xFAFF: n/a; -320 kN → 0
        "fx_front": -1230.0, "fx_rear": 8000, "fx_trailer": 400000.0, "fx_hitch": -320000.0,
        # 30000 / 2 = 15000 = 0x3A98; 128510 → 0xFAFF; 2 → 1; 0 → 0
        "fz_front_left": 30000.0, "fz_front_right": 128510.0, "fz_rear_left": 2.0, "fz_rear_right": 0.0,
        # trailer axles 1-2 not given at all → n/a
        # 30000 → 0x3A98; 45002 → 22501 = 0x57E5; (0.3 + 1.25) / 0.01 = 155 = 0x9B; -0.42 → 83 = 0x53
        "fz_trailer3_left": 30000.0, "fz_trailer3_right": 45002.0, "ltr_tractor": 0.3, "ltr_trailer": -0.42,
        "state": "valid",  # ignored
    }
    frames = enc.encode(values, timestamp=3.25)
    assert [f.arbitration_id for f in frames] == [0x18FF40A0, 0x18FF41A0, 0x18FF42A0, 0x18FF43A0, 0x18FF44A0]
    assert [hexbytes(f) for f in frames] == [
        "D2 81 0C 7B FF FF FF FF",
        "85 7C 20 80 FF FF 00 00",
        "98 3A FF FA 01 00 00 00",
        "FF FF FF FF FF FF FF FF",
        "98 3A E5 57 9B 53 FF FF",
    ]
    assert all(f.is_extended_id and f.dlc == 8 and f.timestamp == 3.25 and not f.is_rx for f in frames)


@pytest.mark.parametrize(
    ("name", "value", "raw"),
    [
        ("fy_front", 322550.0, 0xFAFF),  # the largest valid value
        ("fy_front", 322560.0, 0xFFFF),  # one step above: not available
        ("fy_front", -320004.0, 0),  # rounds to the smallest valid value
        ("fy_front", -320010.0, 0xFFFF),
        ("fy_front", math.inf, 0xFFFF),
        ("fy_front", -math.inf, 0xFFFF),
        ("fy_front", 0.0, 32000),
        ("fz_front_left", -1.0, 0),  # rounds to 0 (half to even)
        ("fz_front_left", -3.0, 0xFFFF),
        ("ltr_tractor", 1.25, 250),
        ("ltr_tractor", 1.3, 0xFF),
        ("ltr_tractor", -1.25, 0),
        ("ltr_tractor", NAN, 0xFF),
        ("ltr_tractor", None, 0xFF),
    ],
)
def test_output_range_limits(name, value, raw):
    db = database()
    group = next(g for g in OUTPUT_GROUPS if name in [s.name for s in db.group(g).signals])
    frames = dict(zip(OUTPUT_GROUPS, OutputEncoder().encode({name: value}), strict=True))
    decoded = db.group(group).message.decode(bytes(frames[group].data), scaling=False, decode_choices=False)
    assert decoded[name] == raw


def test_output_source_address_and_round_trip():
    enc = OutputEncoder(source_address=0x2B)
    values = {n: (i * 1234.5 - 10000 if not n.startswith("ltr") else 0.01 * i - 0.1)
              for i, n in enumerate(OUTPUT_NAMES)}
    values = {n: (abs(v) if n.startswith("fz") else v) for n, v in values.items()}
    frames = enc.encode(values)
    assert [parse_id(f.arbitration_id) for f in frames] == [
        (6, pgn, 0x2B, GLOBAL) for pgn in (65344, 65345, 65346, 65347, 65348)]
    db = database()
    for f in frames:
        group = db.by_pgn[parse_id(f.arbitration_id).pgn]
        for k, v in group.message.decode(bytes(f.data)).items():
            if k != "Reserved":
                assert abs(v - values[k]) <= group.signal(k).scale / 2 + 1e-9, k
    with pytest.raises(ValueError):
        OutputEncoder(source_address=0xFE)


def test_status_frame():
    enc = OutputEncoder()
    # B1 = state 3 | rollover 2 << 4 | reserved bits 7-8 as 1s = 0x23 | 0xC0 = 0xE3
    # B2-3 0x0241 (VDC2, TRLR_DYN, TRLR_SUSP2); B4 7; B5 = 12 | 0xF0; B6-8 reserved 0xFF
    stale = 1 << STALE_BIT["VDC2"] | 1 << STALE_BIT["TRLR_DYN"] | 1 << STALE_BIT["TRLR_SUSP2"]
    msg = enc.encode_status(3, 2, stale, 7, 12, timestamp=1.0)
    assert msg.arbitration_id == 0x18FF45A0
    assert hexbytes(msg) == "E3 41 02 07 FC FF FF FF"
    # saturation at 250 = 0xFA; the counter wraps: 17 → 1, -1 → 15
    assert hexbytes(enc.encode_status(2, 0, 0, 1000, 17)) == "C2 00 00 FA F1 FF FF FF"  # 2 | 0xC0
    assert hexbytes(enc.encode_status(0, 1, 0x3FF, -5, -1)) == "D0 FF 03 00 FF FF FF FF"
    for bad in ((5, 0, 0, 0, 0), (0, 3, 0, 0, 0), (0, 0, 0x400, 0, 0), (-1, 0, 0, 0, 0)):
        with pytest.raises(ValueError):
            enc.encode_status(*bad)


# ---------------------------------------------------------- a whole recording


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("codec_dlc")
    subprocess.run([sys.executable, "-m", "tyrewatch", "simulate", "dlc", "--duration", "3",
                    "--out", str(out), "--quiet"], check=True, timeout=300)
    return out / "drive.log"


def test_simulator_recording_decodes(recording: Path):
    messages = list(can.LogReader(str(recording)))
    assert len(messages) > 1500
    dec = InputDecoder.for_bus(BusConfig(sensor_node_address=0xA1))
    decoded = [dec.decode(m) for m in messages]
    assert not dec.counters, dec.counters
    assert all(d is not None for d in decoded)
    assert set(dec.decoded) == set(INPUT_GROUPS)
    assert 290 <= dec.decoded["VDC2"] <= 301 and 28 <= dec.decoded["ETC2"] <= 31
    expected_sources = {database().group(n).pgn: {database().group(n).source} for n in INPUT_GROUPS}
    assert dec.seen_sources == expected_sources
    hrw = [d.values for d in decoded if d.name == "HRW"]
    for key in ("FrontAxleLeftWheelSpeed", "FrontAxleRightWheelSpeed",
                "RearAxleLeftWheelSpeed", "RearAxleRightWheelSpeed"):
        speeds = [v[key] for v in hrw]
        assert all(57.0 < s < 63.0 for s in speeds), key
        assert sum(speeds) / len(speeds) == pytest.approx(60.0, abs=1.0)
    ws = [d.values["Axle1LeftWheelSpeed"] for d in decoded if d.name == "TRLR_WS"]
    assert sum(ws) / len(ws) == pytest.approx(60.0, abs=1.0)
    # the fields the simulated truck does not have are missing, never numbers
    vdc2 = next(d for d in decoded if d.name == "VDC2")
    assert math.isnan(vdc2.values["SteerWheelTurnCounter"])
    assert all(math.isfinite(d.values["YawRate"]) for d in decoded if d.name == "VDC2")
    assert all(math.isfinite(d.values["ArticulationAngle"]) for d in decoded if d.name == "TRLR_DYN")
    timestamps = [d.timestamp for d in decoded]
    assert timestamps == sorted(timestamps)


def test_decode_cost(recording: Path, capsys: pytest.CaptureFixture[str]):
    """Not a benchmark (that is bench/), a guard against an accidental 10× slowdown."""
    messages = list(can.LogReader(str(recording)))
    best = math.inf
    for _ in range(5):
        dec = InputDecoder()
        start = time.perf_counter()
        for m in messages:
            dec.decode(m)
        best = min(best, (time.perf_counter() - start) / len(messages))
    with capsys.disabled():
        print(f"\n  InputDecoder: {best * 1e6:.1f} µs per frame ({len(messages)} frames)")
    assert best < 300e-6
