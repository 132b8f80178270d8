"""J1939-73 DM1 and its J1939-21 BAM transport (INTERFACE.md section 2, docs/j1939.md).

Payloads are worked out by hand in the comments (bytes from 1); the single-frame layout
is checked against the DBC's DM1 message through cantools.
"""

from __future__ import annotations

import can
import pytest

from tyrewatch.estimator.inputs import GROUPS
from tyrewatch.j1939 import STALE_BIT, database
from tyrewatch.j1939.dm1 import (
    INPUT_SPNS,
    OCCURRENCE_MAX,
    PGN_DM1,
    PROPRIETARY_SPN_FIRST,
    PROPRIETARY_SPN_LAST,
    Dm1,
    Dm1Source,
    Dtc,
    input_dtcs,
    proprietary_spn,
)
from tyrewatch.j1939.transport import Outbox, bam

# DM1 (PGN 0xFECA, PDU2) from 0xA0 at priority 6: 6 << 26 | 0xFECA << 8 | 0xA0
DM1_FROM_A0 = 0x18FECAA0
# TP.CM and TP.DT (PDU1 to global) at priority 7: 7 << 26 | 0xEC << 16 | 0xFF << 8 | 0xA0, ...
TP_CM_FROM_A0 = 0x1CECFFA0
TP_DT_FROM_A0 = 0x1CEBFFA0


def hexbytes(msg: can.Message) -> str:
    return bytes(msg.data).hex(" ").upper()


def frames(msgs: list[can.Message]) -> list[tuple[int, str]]:
    return [(m.arbitration_id, hexbytes(m)) for m in msgs]


# --------------------------------------------------------------------- single frame


def test_empty_dm1():
    out = Dm1(0xA0).update([], 7.0)
    # B1 lamps off (00), B2 flash "do not flash" (11 x 4 = FF), B3-6 SPN 0 FMI 0 CM 0 OC 0, B7-8 FF FF
    assert frames(out) == [(DM1_FROM_A0, "00 FF 00 00 00 00 FF FF")]
    assert out[0].timestamp == 7.0 and out[0].is_extended_id and out[0].dlc == 8


def test_one_dtc():
    out = Dm1(0xA0).update([Dtc(1808, 9)], 0.0)
    # SPN 1808 = 0x00710: B3 0x10, B4 0x07, B5 (0 << 5) | FMI 9 = 0x09, B6 CM 0 | OC 1 = 0x01
    assert frames(out) == [(DM1_FROM_A0, "00 FF 10 07 09 01 FF FF")]


def test_one_proprietary_dtc_uses_the_high_spn_bits():
    out = Dm1(0xA0).update([Dtc(520448, 19)], 0.0)
    # SPN 520448 = 0x7F100: B3 0x00, B4 0xF1, B5 (0x7 << 5) | 19 = 0xF3, B6 OC 1
    assert frames(out) == [(DM1_FROM_A0, "00 FF 00 F1 F3 01 FF FF")]


def test_single_frame_is_the_dbc_dm1_message():
    dm1 = database().group("DM1")
    assert dm1.pgn == PGN_DM1 and dm1.priority == 6
    (msg,) = Dm1(0xA0).update([Dtc(520448, 19)], 0.0)
    assert dm1.message.decode(bytes(msg.data), decode_choices=False) == {
        "ProtectLampStatus": 0, "AmberWarningLampStatus": 0, "RedStopLampStatus": 0,
        "MalfunctionIndicatorLampStatus": 0, "FlashProtectLamp": 3, "FlashAmberWarningLamp": 3,
        "FlashRedStopLamp": 3, "FlashMalfunctionIndicatorLamp": 3, "SPNLow": 0xF100, "FMI": 19,
        "SPNHigh": 7, "OccurrenceCount": 1, "SPNConversionMethod": 0, "Reserved": 0xFFFF}


# ----------------------------------------------------------------------------- BAM


def test_two_dtcs_go_by_bam_with_50_ms_between_packets():
    out = Dm1(0xA0).update([Dtc(1808, 9), Dtc(1807, 9)], 10.0)
    # data: lamps 00 FF, SPN 1807 = 0x70F FMI 9 OC 1 (0F 07 09 01), SPN 1808 (10 07 09 01): 10 bytes
    # TP.CM_BAM: control 32 (0x20), size 10 (0A 00), 2 packets, FF, PGN 65226 = 00 FE CA -> CA FE 00
    # TP.DT 1: sequence 1 + data bytes 1-7; TP.DT 2: sequence 2 + bytes 8-10 + 4 x FF padding
    assert frames(out) == [
        (TP_CM_FROM_A0, "20 0A 00 02 FF CA FE 00"),
        (TP_DT_FROM_A0, "01 00 FF 0F 07 09 01 10"),
        (TP_DT_FROM_A0, "02 07 09 01 FF FF FF FF"),
    ]
    assert [m.timestamp for m in out] == pytest.approx([10.0, 10.05, 10.10], abs=1e-9)


def test_stale_vdc2_is_four_dtcs_in_three_packets():
    out = Dm1(0xA0).update(input_dtcs(1 << STALE_BIT["VDC2"]), 0.0)
    # 2 + 4 x 4 = 18 bytes = 0x12, 3 packets; SPNs 1807-1810 = 0x70F-0x712, FMI 9, OC 1
    assert frames(out) == [
        (TP_CM_FROM_A0, "20 12 00 03 FF CA FE 00"),
        (TP_DT_FROM_A0, "01 00 FF 0F 07 09 01 10"),
        (TP_DT_FROM_A0, "02 07 09 01 11 07 09 01"),
        (TP_DT_FROM_A0, "03 12 07 09 01 FF FF FF"),
    ]
    assert [m.timestamp for m in out] == pytest.approx([0.0, 0.05, 0.10, 0.15], abs=1e-9)


def test_bam_reassembles_and_checks_its_limits():
    data = bytes(range(20))
    out = bam(0xFECA, data, 0x80, 1.0, interval=0.2)
    assert hexbytes(out[0]) == "20 14 00 03 FF CA FE 00" and out[0].arbitration_id == 0x1CECFF80
    assert b"".join(bytes(m.data[1:]) for m in out[1:])[:20] == data
    assert [m.data[0] for m in out[1:]] == [1, 2, 3]
    assert [m.timestamp for m in out] == pytest.approx([1.0, 1.2, 1.4, 1.6])
    with pytest.raises(ValueError):
        bam(0xFECA, bytes(8), 0x80, 0.0)  # fits one frame
    with pytest.raises(ValueError):
        bam(0xFECA, bytes(1786), 0x80, 0.0)  # more than 255 packets
    with pytest.raises(ValueError):
        bam(0xFECA, bytes(9), 0x80, 0.0, interval=0.01)  # J1939-21: 50..200 ms
    with pytest.raises(ValueError):
        bam(0xFECA, bytes(9), 0xFE, 0.0)  # from the null address


def test_a_long_bam_delays_the_next_dm1_until_it_is_out():
    every = input_dtcs(0x3FF, {"TRLR_DYN": ["ArticulationAngle"]})
    assert len(every) == 33  # every required signal stale, and the optional one in error
    d = Dm1(0xA0)
    first = d.update(every, 0.0)
    # 2 + 33 x 4 = 134 bytes -> 20 packets, the last at 20 x 50 ms = 1.0 s
    assert hexbytes(first[0]) == "20 86 00 14 FF CA FE 00" and len(first) == 21
    assert first[-1].timestamp == pytest.approx(1.0)
    second = d.update(every, 1.0)
    assert second[0].timestamp == pytest.approx(1.05)  # one packet interval after the last
    assert d.update([], 3.0)[0].timestamp == 3.0


def test_outbox_releases_frames_at_their_time():
    box = Outbox()
    box.push(Dm1(0xA0).update([Dtc(1807, 9), Dtc(1808, 9)], 0.0))
    assert frames(box.due(0.0)) == [(TP_CM_FROM_A0, "20 0A 00 02 FF CA FE 00")]
    assert box.due(0.049) == [] and len(box) == 2
    assert [m.data[0] for m in box.due(1.0)] == [1, 2]
    box.push(Dm1(0xA0).update([Dtc(1807, 9), Dtc(1808, 9)], 2.0))
    assert box.clear() == 3 and box.due(9.0) == []


# -------------------------------------------------------------- occurrence counts


def test_occurrence_count_counts_activations_and_saturates():
    d, dtc = Dm1(0xA0), Dtc(1808, 9)
    assert hexbytes(d.update([dtc], 0.0)[0]) == "00 FF 10 07 09 01 FF FF"
    assert hexbytes(d.update([dtc], 1.0)[0]) == "00 FF 10 07 09 01 FF FF"  # the same occurrence
    assert hexbytes(d.update([], 2.0)[0]) == "00 FF 00 00 00 00 FF FF"
    assert hexbytes(d.update([dtc], 3.0)[0]) == "00 FF 10 07 09 02 FF FF"  # re-activated
    for _ in range(200):
        d.observe([])
        d.observe([dtc])
    assert d.occurrences[dtc] == OCCURRENCE_MAX == 126
    # B6: CM 0 | OC 126 = 0x7E (127 would mean "not available")
    assert hexbytes(d.update([dtc], 4.0)[0]) == "00 FF 10 07 09 7E FF FF"
    assert d.occurrences == {dtc: 126}


def test_dtc_field_ranges():
    assert Dtc(0x7FFFF, 31).encode(126) == bytes((0xFF, 0xFF, 0xFF, 0x7E))
    for bad in (Dtc(1 << 19, 9), Dtc(100, 32)):
        with pytest.raises(ValueError):
            bad.encode(1)


# ------------------------------------------------------------------------ schedule


def test_poll_sends_once_a_second_on_the_grid():
    d = Dm1(0xA0)
    assert len(d.poll(0.0)) == 1
    assert d.poll(0.5) == [] and d.poll(0.99) == []
    assert len(d.poll(1.0)) == 1
    assert len(d.poll(2.01)) == 1  # a late cycle
    assert d.poll(2.99) == [] and len(d.poll(3.0)) == 1  # still due on the whole second
    assert len(d.poll(10.0)) == 1  # after a stall: from now on
    assert d.poll(10.99) == [] and len(d.poll(11.0)) == 1


def test_no_address_no_frames():
    d = Dm1(None)
    assert d.update([Dtc(1808, 9)], 0.0) == [] and d.poll(1.0) == []
    assert d.occurrences == {Dtc(1808, 9): 1}  # counting goes on
    d.source_address = 0x85
    assert [m.arbitration_id for m in d.poll(2.0)] == [0x18FECA85]


# -------------------------------------------------------------------- input DTCs


def test_stale_groups_map_to_fmi_9_of_their_signals():
    assert input_dtcs(0) == frozenset()
    assert input_dtcs(1 << 2) == {Dtc(513, 9)}  # EEC1: actual engine percent torque
    assert input_dtcs(1 << 3) == {Dtc(526, 9)}  # ETC2: actual gear ratio
    assert input_dtcs(1 << 1) == {Dtc(s, 9) for s in (1592, 1593, 1594, 1595)}
    assert input_dtcs(1 << 4) == {Dtc(s, 9) for s in (1091, 1092, 1093, 1094)}
    assert input_dtcs(1 << 5) == {Dtc(s, 9) for s in (1725, 1726, 1727, 1728)}
    # TRLR_DYN: yaw rate, lateral, longitudinal acceleration; the articulation angle is
    # optional (n/a when no hitch-angle sensor is fitted) and is not required
    assert input_dtcs(1 << 6) == {Dtc(520448, 9), Dtc(520449, 9), Dtc(520450, 9)}
    assert input_dtcs(1 << 9) == {Dtc(520496, 9), Dtc(520497, 9), Dtc(520498, 9)}
    assert len(input_dtcs(0x3FF)) == 32


def test_error_values_map_to_fmi_19_which_replaces_fmi_9():
    assert input_dtcs(1 << 0, {"VDC2": ["YawRate"]}) == {
        Dtc(1807, 9), Dtc(1808, 19), Dtc(1809, 9), Dtc(1810, 9)}
    assert input_dtcs(0, {"TRLR_DYN": ["ArticulationAngle"]}) == {Dtc(520451, 19)}
    assert input_dtcs(0, {"EEC1": ["EngineSpeed"], "CCVS1": ["WheelBasedVehicleSpeed"]}) == frozenset()


def test_erratic_inputs_map_to_fmi_2_beside_their_other_dtcs():
    # The plausibility checks' findings: (group, DBC signal), as Plausibility.erratic.
    assert input_dtcs(0, erratic=[("VDC2", "YawRate")]) == {Dtc(1808, 2)}
    assert input_dtcs(0, erratic=[("TRLR_SUSP1", "Axle1LeftBellowPressure"),
                                  ("ASC4", "BellowPressRearAxleLeft")]) == {Dtc(520480, 2), Dtc(1727, 2)}
    # A stale group's FMI 9 and an error value's FMI 19 are other failures: both stay.
    assert input_dtcs(1 << 0, {"VDC2": ["SteerWheelAngle"]}, [("VDC2", "YawRate")]) == {
        Dtc(1807, 19), Dtc(1808, 9), Dtc(1808, 2), Dtc(1809, 9), Dtc(1810, 9)}
    # A signal with no SPN of ours is no DTC.
    assert input_dtcs(0, erratic=[("EEC1", "EngineSpeed"), ("NOPE", "Nothing")]) == frozenset()


def test_stale_bits_are_the_estimators_groups():
    assert {g: bit for g, (bit, _) in GROUPS.items()} == STALE_BIT
    assert set(INPUT_SPNS) == set(GROUPS)


def test_standard_spns_are_the_dbcs():
    db = database()
    for group, spns in INPUT_SPNS.items():
        for signal, spn in spns.items():
            dbc_spn = db.group(group).signal(signal).spn
            if group.startswith("TRLR_"):
                assert dbc_spn is None and PROPRIETARY_SPN_FIRST <= spn <= PROPRIETARY_SPN_LAST
            else:
                assert dbc_spn == spn, (group, signal)
    every = [spn for spns in INPUT_SPNS.values() for spn in spns.values()]
    assert len(every) == len(set(every))


def test_proprietary_spn_rule():
    # 520192 + 16 x PS + field: TRLR_DYN (0xFF10) field 0 = 520192 + 256 = 520448
    assert proprietary_spn(0xFF10, 0) == 520448
    assert proprietary_spn(0xFF13, 2) == 520498
    assert proprietary_spn(0xFF00, 0) == PROPRIETARY_SPN_FIRST
    assert proprietary_spn(0xFFFF, 15) == PROPRIETARY_SPN_LAST
    for pgn, field in ((0xFEFF, 0), (0xFF10, 16)):
        with pytest.raises(ValueError):
            proprietary_spn(pgn, field)


def test_dm1_source_for_the_daemon():
    src = Dm1Source(0xA0)
    out = src.update(0.0, 1 << 2, ["VDC2"])  # EEC1 stale, VDC2 fields in error
    assert src.active_count() == 5
    # 2 + 5 x 4 = 22 bytes = 0x16 in 4 packets
    assert frames(out[:1]) == [(TP_CM_FROM_A0, "20 16 00 04 FF CA FE 00")]
    assert src.dm1.active == {Dtc(513, 9), *(Dtc(s, 19) for s in (1807, 1808, 1809, 1810))}
    assert src.update(1.0, 0, {"VDC2": ["YawRate"]})[0].data[2:6] == bytes((0x10, 0x07, 19, 1))
    assert frames(src.update(2.0, 0)) == [(DM1_FROM_A0, "00 FF 00 00 00 00 FF FF")]
    # 1727 = 0x06BF: BF 06, then SPN bits 16-18 (0) and FMI 2, occurrence 1
    assert frames(src.update(3.0, 0, (), [("ASC4", "BellowPressRearAxleLeft")])) == [
        (DM1_FROM_A0, "00 FF BF 06 02 01 FF FF")]
