"""The fault injectors (tyrewatch.faults) and a bounded part of the fault campaign
(bench/fault_campaign.py, docs/reliability.md): for each fault, what the estimator says
(state, DM1) and that it is never valid while wrong beyond the campaign's threshold.

The campaign's cases run on the first 12 s of the shared dlc simulation (the double
lane change is at 4-9.5 s): faults start at 3 s and last 5 s, so the manoeuvre is inside
the fault and 4 s are left to recover. A case costs ≈ 1 s of CPU.
"""

from __future__ import annotations

import importlib.util
import itertools
import math
import re
import statistics
import sys
from pathlib import Path

import can
import pytest

from tyrewatch import faults
from tyrewatch.config import load_config
from tyrewatch.estimator import payload
from tyrewatch.j1939.codec import database, make_id, parse_id

ROOT = Path(__file__).resolve().parents[1]
T0 = 1_767_225_600.0


def _bench():
    spec = importlib.util.spec_from_file_location("fault_campaign", ROOT / "bench" / "fault_campaign.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


# ---------------------------------------------------------------------- injectors

def _frames(n: int = 200, period: float = 0.01, group: str = "VDC2", source: int = 0x0B) -> list[can.Message]:
    """``n`` frames of ``group`` with every signal at a mid-range raw value."""
    g = database().group(group)
    data = bytes(g.length)
    for s in g.signals:
        data = faults._set_raw(data, s, s.raw_max // 2)
    return [can.Message(timestamp=T0 + k * period, arbitration_id=make_id(g.pgn, source), is_extended_id=True,
                        data=data) for k in range(n)]


def _mixed(n: int = 200) -> list[can.Message]:
    out = _frames(n, 0.01, "VDC2") + _frames(n // 2, 0.02, "HRW")
    return sorted(out, key=lambda m: m.timestamp)


def _value(msg: can.Message, group: str, signal: str) -> float:
    sig = database().group(group).signal(signal)
    return faults.physical(faults.raw_field(msg.data, sig), sig)


def test_injectors_never_modify_their_input():
    frames = _mixed()
    before = [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in frames]
    for out in (faults.drop_random(frames, 0.5), faults.jitter(frames, 0.002),
                faults.clock_jump(frames, T0, 1.0),
                faults.change_source(frames, ["VDC2"], 0x0C), faults.stuck(frames, "VDC2", "YawRate"),
                faults.bias(frames, "VDC2", "YawRate", 0.1), faults.noisy(frames, "VDC2", "YawRate", 0.1),
                faults.not_available(frames, "VDC2", "YawRate"), faults.second_source(frames, "VDC2", 0x0C)):
        assert out is not frames
    assert [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in frames] == before


def test_drop_random_is_seeded_windowed_and_about_the_fraction():
    frames = _frames(10_000)
    out = faults.drop_random(frames, 0.05, seed=3)
    # Binomial(10 000, 0.05): σ ≈ 22 frames, so ±100 is 4.5 σ.
    assert abs((len(frames) - len(out)) - 500) < 100
    assert out == faults.drop_random(frames, 0.05, seed=3)
    assert faults.drop_random(frames, 0.0) == frames and faults.drop_random(frames, 1.0) == []
    windowed = faults.drop_random(frames, 1.0, start=T0 + 10.0, end=T0 + 20.0)
    assert len(windowed) == len(frames) - 1000
    assert all(not T0 + 10.0 <= m.timestamp < T0 + 20.0 for m in windowed)
    only_hrw = faults.drop_random(_mixed(), 1.0, groups=["HRW"])
    assert {parse_id(m.arbitration_id).pgn for m in only_hrw} == {database().group("VDC2").pgn}
    with pytest.raises(ValueError):
        faults.drop_random(frames, 1.5)


def test_drop_window_and_bursts():
    frames = _frames(300)  # 3 s at 10 ms
    out = faults.drop_window(frames, T0 + 1.0, T0 + 1.5)
    assert len(out) == 250
    bursts = faults.drop_bursts(frames, 0.2, 1.0)  # 0.2 s of each second from the first frame
    assert len(bursts) == 300 - 3 * 20
    assert all((m.timestamp - T0 + 1e-9) % 1.0 >= 0.2 for m in bursts)
    with pytest.raises(ValueError):
        faults.drop_bursts(frames, 2.0, 1.0)


def test_jitter_moves_each_frame_by_at_most_its_amplitude_and_keeps_time_order():
    frames = _frames(1000)
    out = faults.jitter(frames, 0.002, seed=1)
    assert len(out) == len(frames)
    assert all(a.timestamp <= b.timestamp for a, b in itertools.pairwise(out))
    # A 10 ms cycle cannot be reordered by ±2 ms: the k-th frame is still the k-th.
    assert all(abs(m.timestamp - T0 - 0.01 * k) <= 0.002 + 1e-9 for k, m in enumerate(out))
    again = faults.jitter(frames, 0.002, seed=1)
    assert [m.timestamp for m in again] == [m.timestamp for m in out]
    unsorted = faults.jitter(frames, 0.006, seed=1, resort=False)
    assert any(a.timestamp > b.timestamp for a, b in itertools.pairwise(unsorted))


def test_clock_jump_shifts_every_frame_from_its_instant():
    frames = _frames(100)
    out = faults.clock_jump(frames, T0 + 0.5, -5.0)
    assert [m.timestamp for m in out[:50]] == [m.timestamp for m in frames[:50]]
    assert all(math.isclose(b.timestamp, a.timestamp - 5.0)
               for a, b in zip(frames[50:], out[50:], strict=True))


def test_change_source_and_second_source():
    frames = _mixed()
    out = faults.change_source(frames, ["VDC2"], 0x0C, start=T0 + 1.0)
    for m in out:
        ident = parse_id(m.arbitration_id)
        vdc2 = ident.pgn == database().group("VDC2").pgn
        assert ident.source == (0x0C if vdc2 and m.timestamp >= T0 + 1.0 else 0x0B)
    two = faults.second_source(frames, "VDC2", 0x0C, signals={"YawRate": lambda _t, v: v + 0.5}, lead=0.005)
    second = [m for m in two if parse_id(m.arbitration_id).source == 0x0C]
    assert len(second) == 200 + 1  # a copy of each, and one more before the first
    assert second[0].timestamp < min(m.timestamp for m in frames)
    first = next(m for m in two if parse_id(m.arbitration_id).source == 0x0B)
    assert _value(second[1], "VDC2", "YawRate") == pytest.approx(_value(first, "VDC2", "YawRate") + 0.5,
                                                                 abs=1 / 8192)
    assert all(a.timestamp <= b.timestamp for a, b in itertools.pairwise(two))


def test_signal_faults_change_that_field_only():
    frames = _frames(100)
    g = database().group("VDC2")
    other = [s for s in g.signals if s.name != "YawRate"]

    def others(ms):
        return [[faults.raw_field(m.data, s) for s in other] for m in ms]

    base = _value(frames[0], "VDC2", "YawRate")
    start = T0 + 0.5
    stuck = faults.modify_signal(frames, "VDC2", "YawRate", lambda t, v: v + (t - T0), start=start)
    held = faults.stuck(stuck, "VDC2", "YawRate", start=start)
    assert {_value(m, "VDC2", "YawRate") for m in held[50:]} == {_value(stuck[50], "VDC2", "YawRate")}
    assert _value(held[40], "VDC2", "YawRate") == base
    biased = faults.bias(frames, "VDC2", "YawRate", 0.05)
    assert all(_value(m, "VDC2", "YawRate") == pytest.approx(base + 0.05, abs=0.5 / 8192) for m in biased)
    noisy = faults.noisy(frames * 20, "VDC2", "YawRate", 0.01, seed=2)
    sd = statistics.pstdev(_value(m, "VDC2", "YawRate") for m in noisy)
    assert 0.009 < sd < 0.011  # 2000 samples: the sample σ is within 2 % (±5 σ of its own spread)
    na = faults.not_available(frames, "VDC2", "YawRate", start=start)
    assert all(math.isnan(_value(m, "VDC2", "YawRate")) for m in na[50:])
    assert faults.raw_field(na[60].data, g.signal("YawRate")) == 0xFFFF
    for out in (held, biased, na):
        assert others(out) == others(frames)
    # A field already missing stays missing (a faulty sensor does not bring it back).
    assert all(math.isnan(_value(m, "VDC2", "YawRate")) for m in faults.bias(na, "VDC2", "YawRate", 1.0)[50:])
    # Saturation, not wrap-around: the raw field clips to its valid range.
    assert _value(faults.bias(frames, "VDC2", "YawRate", 100.0)[0], "VDC2", "YawRate") == pytest.approx(
        faults.physical(g.signal("YawRate").raw_max, g.signal("YawRate")))
    assert faults.extra_noise(1.0, 10.0) == pytest.approx(math.sqrt(99.0))
    with pytest.raises(KeyError):
        faults.bias(frames, "VDC2", "NoSuchSignal", 1.0)


def test_scale_mass():
    cfg = load_config(ROOT / "config" / "dlc.toml")
    wrong = faults.scale_mass(cfg, "trailer", 1.2)
    assert wrong.trailer.mass == pytest.approx(1.2 * cfg.trailer.mass)
    assert wrong.tractor == cfg.tractor and wrong.trailer.yaw_inertia == cfg.trailer.yaw_inertia
    with pytest.raises(ValueError):
        faults.scale_mass(cfg, "dolly", 1.2)


# ---------------------------------------------------------------------- the campaign, bounded

SECONDS = 12.0  # of the dlc recording: the lane change is at 4-9.5 s
FAULT_S = 5.0  # from the onset at 3 s: over the whole manoeuvre, 4 s left to recover


@pytest.fixture(scope="module")
def campaign(simulated):
    bench = _bench()
    sc = bench.load_scenario(simulated("dlc"), "dlc", seconds=SECONDS)
    by_name = {f.name: f for f in bench.catalogue()}
    results = {}

    def run(name: str, diag: bool = False):
        if name not in results:
            results[name] = bench.run_case(sc, by_name[name], with_diag=diag, seconds=FAULT_S)
        return results[name]

    return bench, sc, run


def _case(campaign, name, diag=False):
    bench, _, run = campaign
    r = run(name, diag)
    # Never valid while wrong beyond the campaign's threshold (bench/fault_campaign.py:
    # an output's 0.5 s RMS error over the fault-free run's by more than its whole
    # release-target budget) for longer than the checks may take to gather evidence.
    assert r.wrong_s <= bench.ALLOWED_WRONG_S, (name, r.wrong_s, r.wrong_outputs)
    return r


def _near(a: float, b: float, points: float) -> bool:
    return a <= b + points


@pytest.mark.parametrize("name", ["loss 1 %", "jitter ±2 ms"])
def test_light_loss_and_jitter_change_nothing(campaign, name):
    r = _case(campaign, name)
    # 1 % loss makes a group stale only when 3 frames in a row are lost (p ≈ 1e-6 a
    # frame); ±2 ms moves no frame out of its 10 ms cycle's window.
    assert r.valid_share == 1.0 and r.new_dtcs == []
    lat, base = r.accuracy["lateral"]
    # The differentiator sees a lost sample's gap: 0.2 points of the peak is 4 % of the
    # fault-free 5.6 % RMS; measured ≤ 0.03 points.
    assert _near(lat, base, 0.2), (lat, base)


@pytest.mark.parametrize(("name", "least"), [("loss 5 %", 0.85), ("loss 20 %", 0.4)])
def test_heavy_loss_degrades_and_stays_accurate_while_valid(campaign, name, least):
    r = _case(campaign, name)
    # Stale groups (3 lost in a row) blank the estimate and it converges again in
    # 0.3 s: measured 93 % and 62 % valid; the bounds leave a sixth for other seeds.
    assert r.valid_share >= least
    lat, base = r.accuracy["lateral"]
    lon, lon_base = r.accuracy["longitudinal"]
    # While valid it is the fault-free estimate's accuracy within a point (measured 0.1)
    # laterally, 2 points longitudinally (measured 0.9: the fx peaks are small).
    assert _near(lat, base, 1.0) and _near(lon, lon_base, 2.0), (lat, base, lon, lon_base)


def test_bursts_and_a_blackout_are_seen_at_once_and_left_in_a_third_of_a_second(campaign):
    r = _case(campaign, "loss bursts 0.2 s / 1 s")
    # A burst is seen 3 cycles after its first lost frame (the stale rule), left after
    # the 0.3 s converge time: 0.2 + 0.3 s of each second not valid → ≈ 50 % valid.
    assert r.detect_s <= 0.05 and 0.3 <= r.valid_share <= 0.6
    b = _case(campaign, "blackout 1 s")
    # Degraded for the second (less the 30 ms before it is seen), not a fault: a core
    # group's fault needs it stale for a whole second.
    assert b.detect_s <= 0.05 and re.search(r"D (0\.9\d|1\.0\d)", b.timeline) and "F" not in b.timeline
    assert b.valid_share >= (FAULT_S - 1.0 - 0.35) / FAULT_S - 0.02
    assert "1808/9 (VDC2.YawRate)" in b.new_dtcs  # DM1: every input's FMI 9


@pytest.mark.parametrize(("name", "dtc", "within"), [
    ("yaw rate stuck", "1808/2", 0.6),  # the stuck check: 0.5 s of one value
    ("yaw rate bias +0.06", "1808/2", 0.3),  # against the front wheels: 4× the limit, τ 0.2 s
    ("yaw rate n/a", "1808/9", 0.05),  # stale after three 10 ms cycles
    ("trailer yaw rate stuck", "520448/2", 0.6),
    ("trailer yaw rate noise ×10", "520448/2", 0.3),  # the noise check's 0.5 s mean square
    ("steering n/a", "1807/9", 0.05),
])
def test_a_wrong_gyro_or_steering_blanks_the_estimate(campaign, name, dtc, within):
    r = _case(campaign, name)
    assert r.detect_s is not None and r.detect_s <= within, r.detect_s
    assert any(d.startswith(dtc) for d in r.new_dtcs), r.new_dtcs
    # A core input in doubt for 1 s is a fault; it ends when the sensor does (recovery
    # measured ≤ 2.6 s: the finding's 1 s hold, the filters' settling, 0.3 s converging).
    assert "F" in r.timeline and r.recover_s is not None and r.recover_s <= 3.0


@pytest.mark.parametrize(("name", "dtc"), [("wheel speed FL bias +3", "1592/2"),
                                           ("wheel speed FL noise ×10", "1592/2"),
                                           ("trailer wheel speed bias +3", "520464/2")])
def test_a_wrong_wheel_speed_is_named_and_left_out(campaign, name, dtc):
    r = _case(campaign, name)
    assert any(d.startswith(dtc) for d in r.new_dtcs), r.new_dtcs
    # Only the wheel is named: the gyros are judged against wheels just checked, so a
    # wheel's error is not blamed on the yaw rate (1808/2, 520448/2; it was, for ≤ 2.5 s,
    # before the checks ran on frame arrival and the wheels first).
    assert not any(d.startswith(("1808/", "520448/")) for d in r.new_dtcs), r.new_dtcs
    # Left out of its axle's speed, the estimate goes on from the other wheel.
    assert r.valid_share >= 0.95 and r.timeline == "V", (r.valid_share, r.timeline)


def test_a_stuck_hitch_angle_sensor_is_replaced_by_the_yaw_rates(campaign):
    r = _case(campaign, "articulation stuck")
    assert r.valid_share == 1.0 and "520451/2 (TRLR_DYN.ArticulationAngle)" in r.new_dtcs
    lat, base = r.accuracy["lateral"]
    assert _near(lat, base, 0.5), (lat, base)  # θ integrated from the yaw rates: measured +0.0
    a = _case(campaign, "articulation sensor fails (n/a)")
    assert a.valid_share == 1.0 and _near(a.accuracy["lateral"][0], base, 0.5)


@pytest.mark.parametrize(("name", "dtc"), [("bellow RL stuck", "1727/2"), ("bellow RL n/a", "1727/9"),
                                           ("trailer bellow stuck", "520480/2"),
                                           ("trailer bellow bias +100", "520480/2"),
                                           # the bellows' noise check (it was valid while
                                           # wrong for 1.5 s: docs/reliability.md, item 4)
                                           ("bellow RL noise ×10", "1727/2"),
                                           ("trailer bellow noise ×10", "520480/2")])
def test_a_wrong_bellow_blanks_its_units_wheel_loads_only(campaign, name, dtc):
    r = _case(campaign, name, diag=name == "bellow RL stuck")
    assert any(d.startswith(dtc) for d in r.new_dtcs), r.new_dtcs
    # Degraded, never fault: the forces stay valid (measured lateral within 0.6 points
    # of the fault-free run, with the roll from the lagged γ·a_y for the tractor's).
    assert "D" in r.timeline and "F" not in r.timeline
    lat, base = r.accuracy["lateral"]
    assert _near(lat, base, 1.5), (lat, base)
    if name == "bellow RL stuck":
        assert any("ASC4" in p for p in r.diag), r.diag  # diag: one value held ≥ 3 s


@pytest.mark.xfail(strict=True, reason="docs/reliability.md: a tractor bellow's offset has nothing to be "
                   "compared with (one per side and axle); 0.5 bar stays valid while fz_rear_left is "
                   "≈ 3.7 kN (7.7 % of static) off")
def test_a_tractor_bellow_offset_is_found(campaign):
    _case(campaign, "bellow RL bias +50")


@pytest.mark.xfail(strict=True, reason="docs/reliability.md: 0.5 bar on a trailer bellow is within what "
                   "its siblings differ by on a road (≤ 33 kPa after the 0.3 s low-pass)")
def test_a_small_trailer_bellow_offset_is_found(campaign):
    _case(campaign, "trailer bellow bias +50")


def test_two_senders_of_vdc2(campaign):
    second = _case(campaign, "VDC2 second source, heard second")
    # The decoder keeps the first source: the other's frames are counted and dropped.
    assert second.valid_share == 1.0 and second.rejected.get("conflicting_source", 0) > 0
    first = _case(campaign, "VDC2 second source, heard first")
    # Heard first, the wrong one is used, and its yaw rate (+0.05 rad/s) contradicts the
    # wheels: never valid.
    assert first.valid_share == 0.0 and "1808/2 (VDC2.YawRate)" in first.new_dtcs
    pinned = _case(campaign, "TRLR_DYN second source, node pinned")
    assert pinned.rejected.get("wrong_source", 0) > 0 and pinned.new_dtcs == []


def test_a_sender_that_changes_its_address(campaign):
    r = _case(campaign, "sensor node address change")
    # Followed once the old address has been silent for the decoder's 1 s, then 0.3 s
    # converging.
    assert r.recover_s is not None and r.recover_s <= 1.5
    pinned = _case(campaign, "sensor node address change, pinned")
    assert pinned.recover_s is None and pinned.timeline.endswith("F")  # the config says 0xA1
    assert pinned.rejected.get("wrong_source", 0) > 0


@pytest.mark.parametrize("name", ["clock jump +5 s", "clock jump −5 s", "clock jump −0.1 s"])
def test_clock_jumps(campaign, name):
    r = _case(campaign, name)
    # Forward: a 5 s silence (fault), then converging. Back: the frames older than the
    # last of their group are dropped, and the estimate converges again (0.3 s).
    assert r.recover_s is not None and r.recover_s <= (5.0 + 0.5 if "+5" in name else 0.5)
    if "−" in name:
        assert r.rejected.get("time_went_back", 0) > 0


@pytest.mark.parametrize("name", ["tractor mass −20 % in config", "tractor mass +20 % in config"])
def test_a_wrong_tractor_mass_in_the_config_is_a_fault(campaign, name):
    """The trailer's weighing (estimator/payload.py) refuses loads whose front axle does
    not fit the configured tractor: the load check's fault, as before the weighing."""
    r = _case(campaign, name)
    assert r.valid_share == 0.0 and r.timeline.endswith("F")


def _weighed_at_one_second(r) -> None:
    # "S 0.01 → C 1.31 → V": weighed at ADOPT_AFTER (1 s of bellow data), then converging
    # again as from a cold start (0.3 s here, as the fault-free run's first), valid to the end.
    starting, converging, valid = r.timeline.split(" → ")
    assert starting.startswith("S ") and converging.startswith("C ") and valid == "V", r.timeline
    assert float(starting[2:]) + float(converging[2:]) <= payload.ADOPT_AFTER + 0.35, r.timeline


@pytest.mark.parametrize("name", ["trailer load −35 % in config (mass and inertia)",
                                  "trailer load +30 % in config (mass and inertia)"])
def test_a_trailer_loaded_otherwise_than_configured_is_weighed_and_adopted(campaign, name):
    """A config written for another load: weighed, adopted, and then as accurate as the
    right config. Mass and inertia are scaled together and the CoG kept, so the adapted
    params are the truck's own; what differs is the 1 s longer start, and so which cycles
    count: measured 5.61 against 5.59 % lateral, 1.27 against 1.26 % vertical. 0.2 points
    allow that, not a wrong load (the mass alone 20 % off costs 1.1 points)."""
    r = _case(campaign, name)
    _weighed_at_one_second(r)
    for group in ("lateral", "vertical"):
        got, base = r.accuracy[group]
        assert got <= base + 0.2, (group, got, base)


@pytest.mark.parametrize("name", [
    "trailer mass +20 % in config",
    pytest.param("trailer mass −20 % in config", marks=pytest.mark.xfail(strict=True, reason=(
        "the mass alone wrong: adopted right, with the inertia scaled from it 25 % high, "
        "fy_rear and fy_hitch valid while wrong 0.65 s (docs/reliability.md, item 6)")))])
def test_a_trailer_mass_alone_wrong_is_weighed_and_adopted(campaign, name):
    """The mass typed for another load, the inertia for this one: the bellows give the
    right mass, and the inertia is scaled from it by the config's radius of gyration, so
    17 % low (+20 %) or 25 % high (−20 %). Not valid while wrong (``_case``) at +20 %, at
    a cost of 1.1 points of lateral RMS (6.7 against 5.6 %) that the weighing cannot
    see; −20 % exceeds the campaign's allowance."""
    _weighed_at_one_second(_case(campaign, name))
