"""The fault campaign of docs/reliability.md: faults injected into the bundled scenarios.

    nice -n 10 python bench/fault_campaign.py [--out DIR] [--scenarios dlc ...] [--faults NAME ...]
                                             [--no-diag] [--save JSON]
    python bench/fault_campaign.py --load JSON          # the table of saved results

Each bundled scenario (seed 0) is simulated into DIR (default out/accuracy, shared with
bench/accuracy_table.py; reused if there), its drive.log is replayed through the daemon's
pipeline (``tyrewatch.pipeline.replay_frames``: decoder with the config's source pinning,
estimator, DM1 inputs) once as recorded and once per fault (``tyrewatch.faults``), and
each faulted run is compared with the simulator's truth and with the fault-free run.

What counts as **wrong** (``thresholds``): an output reported valid whose error, as an
RMS over a 0.5 s window of the cycles it is valid in, exceeds the fault-free run's over
the same window by more than the whole release-target budget of that output
(docs/accuracy.md): 10 % of the run's peak for a lateral force, 15 % of the peak for a
longitudinal one, but never less than 1 % of the weight of the unit it acts on (the
targets' floor for forces that stay near zero), 5 % of the wheel's static load for a
vertical force, 0.05 for a load-transfer ratio. So a fault alone spends all the error
the estimate is allowed; a window, not one cycle, so that a pothole's single-cycle spike
is not a finding, and a fault's effect over half a second is.

**Valid while wrong** is the time (cycles × 10 ms) an output is valid and wrong after
the first 2 s. A case fails when it exceeds ``ALLOWED_WRONG_S`` = 0.5 s in any
scenario: the plausibility checks (``tyrewatch.estimator.plausibility``) need up to
that long to gather evidence, since a single noisy sample must not blank the estimate.
The script exits 1 when a case fails. ``tests/test_faults.py`` runs a bounded part of
it (``load_scenario`` cut to 12 s, ``run_case`` with 5 s faults).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tomllib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from tyrewatch import faults
from tyrewatch.config import Config, load_config
from tyrewatch.estimator.core import State
from tyrewatch.j1939.dm1 import INPUT_SPNS, input_dtcs
from tyrewatch.names import OUTPUT_NAMES
from tyrewatch.pipeline import Pipeline, replay_frames
from tyrewatch.sim.output import read_truth_csv
from tyrewatch.sim.scenarios import SCENARIOS
from tyrewatch.sim.sensors import NOISE

SETTLE = 2.0  # s, as docs/accuracy.md: errors count after this
WINDOW = 50  # cycles (0.5 s) of the windowed error
MIN_IN_WINDOW = 10  # valid cycles a window needs to be judged
ALLOWED_WRONG_S = 0.5
FAULT_SECONDS = 10.0  # how long a fault with an end lasts
#: When the faults start, s after the first frame: before each manoeuvre's dynamics
#: (step_steer steps at 2 s; the others start later or are steady).
ONSET = {"step_steer": 1.5}
ONSET_DEFAULT = 3.0

LATERAL = ("fy_front", "fy_rear", "fy_trailer", "fy_hitch")
LONGITUDINAL = ("fx_front", "fx_rear", "fx_trailer", "fx_hitch")
VERTICAL = tuple(n for n in OUTPUT_NAMES if n.startswith("fz_"))
LTR = ("ltr_tractor", "ltr_trailer")
#: Which unit's weight is the floor of a force's threshold (hitch forces: the trailer's).
UNIT = {"front": "tractor", "rear": "tractor", "trailer": "trailer", "hitch": "trailer"}
STATE_LETTER = {State.STARTING: "S", State.CONVERGING: "C", State.VALID: "V", State.DEGRADED: "D",
                State.FAULT: "F"}
_SPN_NAME = {spn: f"{g}.{s}" for g, signals in INPUT_SPNS.items() for s, spn in signals.items()}


# ---------------------------------------------------------------------- the faults

#: A fault: the frames in → the faulted frames, given the fault window (absolute s).
Inject = Callable[[list[can.Message], float, float], list[can.Message]]


@dataclass(frozen=True)
class Fault:
    name: str
    inject: Inject
    ends: bool = True  # False: lasts to the end of the run (no recovery to measure)
    config: Callable[[Config], Config] | None = None
    #: Log clock jump (s) at the onset: the truth of a cycle after it is that much earlier.
    clock_jump: float = 0.0
    whole_run: bool = False  # the fault is there from the first frame


def _pin_sensor_node(cfg: Config) -> Config:
    return dataclasses.replace(cfg, bus=dataclasses.replace(cfg.bus, sensor_node_address=0xA1))


#: The sensors of the brief, with their simulated noise σ (DBC units) and the bias a
#: failing one plausibly shows.
SENSORS: dict[str, tuple[str, str, float, float]] = {
    # a MEMS gyro's offset after a shock: 3.4 °/s
    "yaw rate": ("VDC2", "YawRate", NOISE["gyro"], 0.06),
    "trailer yaw rate": ("TRLR_DYN", "TrailerYawRate", NOISE["gyro"], 0.06),
    # a hitch-angle sensor mounted 5.7° off
    "articulation": ("TRLR_DYN", "ArticulationAngle", NOISE["articulation"], 0.1),
    # a wrong tone ring / tyre: 3 km/h at 60 km/h
    "wheel speed FL": ("HRW", "FrontAxleLeftWheelSpeed", NOISE["wheel"], 3.0),
    "trailer wheel speed": ("TRLR_WS", "Axle1LeftWheelSpeed", NOISE["wheel"], 3.0),
    # a steering-angle sensor not re-zeroed after an alignment: 20° at the wheel
    "steering": ("VDC2", "SteerWheelAngle", NOISE["steer"], 0.35),
    # a failed pressure transducer: 1 bar (about a fifth of the reading)
    "bellow RL": ("ASC4", "BellowPressRearAxleLeft", NOISE["bellow"], 100.0),
    "trailer bellow": ("TRLR_SUSP1", "Axle1LeftBellowPressure", NOISE["bellow"], 100.0),
}


def _sensor_faults() -> list[Fault]:
    out = []
    for label, (group, signal, sd, offset) in SENSORS.items():
        out += [
            Fault(f"{label} stuck", lambda f, a, b, g=group, s=signal: faults.stuck(f, g, s, start=a, end=b)),
            Fault(f"{label} bias {offset:+g}",
                  lambda f, a, b, g=group, s=signal, o=offset: faults.bias(f, g, s, o, start=a, end=b)),
            Fault(f"{label} noise ×10",
                  lambda f, a, b, g=group, s=signal, sd=sd: faults.noisy(
                      f, g, s, faults.extra_noise(sd, 10.0), seed=1, start=a, end=b)),
            Fault(f"{label} n/a",
                  lambda f, a, b, g=group, s=signal: faults.not_available(f, g, s, start=a, end=b)),
        ]
    return out


def _small_bellow_biases() -> list[Fault]:
    """Half the sensors' bias: a drifted transducer (0.5 bar), below what the trailer's
    sibling check can tell from the road (docs/reliability.md)."""
    out = []
    for label in ("bellow RL", "trailer bellow"):
        group, signal, _, _ = SENSORS[label]
        out.append(Fault(f"{label} bias +50", lambda f, a, b, g=group, s=signal: faults.bias(
            f, g, s, 50.0, start=a, end=b)))
    return out


def _jump(seconds: float) -> Fault:
    return Fault(f"clock jump {seconds:+g} s".replace("-", "−"),
                 lambda f, a, b: faults.clock_jump(f, a, seconds), ends=False, clock_jump=seconds)


def _wrong_mass(unit: str, factor: float) -> Fault:
    return Fault(f"{unit} mass {100 * (factor - 1):+.0f} % in config".replace("-", "−"), lambda f, a, b: f,
                 ends=False,
                 whole_run=True, config=lambda c: faults.scale_mass(c, unit, factor))


def _other_load(factor: float) -> Fault:
    return Fault(f"trailer load {100 * (factor - 1):+.0f} % in config (mass and inertia)".replace("-", "−"),
                 lambda f, a, b: f, ends=False, whole_run=True,
                 config=lambda c: faults.scale_trailer_load(c, factor))


def catalogue() -> list[Fault]:
    """Every fault of the campaign, in the table's order."""
    trlr = ("TRLR_DYN", "TRLR_WS", "TRLR_SUSP1", "TRLR_SUSP2")
    vdc2_wrong = {"YawRate": lambda _t, v: v + 0.05, "SteerWheelAngle": lambda _t, v: v + 0.5}
    return [
        *(Fault(f"loss {p:g} %", lambda f, a, b, p=p: faults.drop_random(f, p / 100, seed=1, start=a, end=b))
          for p in (1, 5, 20)),
        Fault("loss bursts 0.2 s / 1 s", lambda f, a, b: faults.drop_bursts(f, 0.2, 1.0, start=a, end=b)),
        Fault("blackout 1 s", lambda f, a, b: faults.drop_window(f, a, a + 1.0)),
        Fault("jitter ±2 ms", lambda f, a, b: faults.jitter(f, 0.002, seed=1, start=a, end=b)),
        *_sensor_faults(),
        *_small_bellow_biases(),
        Fault("VDC2 second source, heard second",
              lambda f, a, b: faults.second_source(f, "VDC2", 0x0C, start=a, signals=vdc2_wrong), ends=False),
        Fault("VDC2 second source, heard first",
              lambda f, a, b: faults.second_source(f, "VDC2", 0x0C, lead=0.005, signals=vdc2_wrong),
              ends=False, whole_run=True),
        Fault("TRLR_DYN second source, node pinned",
              lambda f, a, b: faults.second_source(f, "TRLR_DYN", 0xA2, lead=0.005, signals={
                  "TrailerYawRate": lambda _t, v: v + 0.05}),
              ends=False, whole_run=True, config=_pin_sensor_node),
        Fault("VDC2 address change", lambda f, a, b: faults.change_source(f, ["VDC2"], 0x0C, start=a),
              ends=False),
        Fault("sensor node address change", lambda f, a, b: faults.change_source(f, trlr, 0xA2, start=a),
              ends=False),
        Fault("sensor node address change, pinned",
              lambda f, a, b: faults.change_source(f, trlr, 0xA2, start=a), ends=False,
              config=_pin_sensor_node),
        _jump(5.0), _jump(-5.0), _jump(-0.1),
        Fault("articulation sensor fails (n/a)",
              lambda f, a, b: faults.not_available(f, "TRLR_DYN", "ArticulationAngle", start=a), ends=False),
        *(_wrong_mass(unit, k) for unit in ("trailer", "tractor") for k in (0.8, 1.2)),
        *(_other_load(k) for k in (0.65, 1.3)),
    ]


# ---------------------------------------------------------------------- one run

@dataclass
class Run:
    """One replay, aligned with truth.csv's rows (NaN where an output is not valid)."""

    state: np.ndarray
    values: dict[str, np.ndarray]
    dtcs: set[tuple[int, int]]  # (SPN, FMI) in any DM1 after the onset
    rejected: dict[str, int]
    #: Every cycle the pipeline ran, on the log's clock: what a user of the bus sees (a
    #: clock jump moves it against the truck's time, so it is not aligned with the truth).
    cycle_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    cycle_state: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))


@dataclass
class Scenario:
    name: str
    folder: Path
    frames: list[can.Message]
    config: Config
    truth: dict[str, np.ndarray]
    t0: float  # first frame, s
    onset: float  # absolute s
    thresholds: dict[str, float]
    base: Run | None = None
    base_diag: set[str] = field(default_factory=set)


def load_scenario(folder: Path, name: str, seconds: float | None = None) -> Scenario:
    """A simulated scenario (``tyrewatch simulate`` output), cut to its first ``seconds``."""
    frames = list(can.LogReader(str(folder / "drive.log")))
    t0 = frames[0].timestamp
    truth = read_truth_csv(folder / "truth.csv")
    if seconds is not None:
        frames = [m for m in frames if m.timestamp < t0 + seconds]
        keep = truth["time_ns"] < (t0 + seconds) * 1e9
        truth = {k: v[keep] for k, v in truth.items()}
    config = load_config(folder / "vehicle.toml")
    sc = Scenario(name, folder, frames, config, truth, t0, t0 + ONSET.get(name, ONSET_DEFAULT),
                  thresholds(truth, tomllib.loads((folder / "vehicle.toml").read_text())))
    return sc


def thresholds(truth: dict[str, np.ndarray], cfg: dict) -> dict[str, float]:
    """What "wrong" means per output, in its unit (see the module's docstring)."""
    g = 9.81
    weight = {"tractor": cfg["tractor"]["mass"] * g, "trailer": cfg["trailer"]["mass"] * g}
    out = {}
    settled = truth["time_ns"] >= truth["time_ns"][0] + SETTLE * 1e9
    for n in OUTPUT_NAMES:
        if n.startswith("fz_"):
            out[n] = 0.05 * float(truth[n][:50].mean())
        elif n.startswith("ltr"):
            out[n] = 0.05
        else:
            share = 0.10 if n.startswith("fy") else 0.15
            peak = float(np.max(np.abs(truth[n][settled])))
            out[n] = max(share * peak, 0.01 * weight[UNIT[n.split("_")[1]]])
    return out


def replay(sc: Scenario, frames: Sequence[can.Message], config: Config | None = None,
           clock_jump: float = 0.0, onset: float | None = None) -> Run:
    """The pipeline over ``frames``; cycles mapped back to truth rows (after a clock jump
    at ``onset``, a cycle at log time t is the truck's t − jump)."""
    p = Pipeline(config or sc.config, transmit=False, log_outputs=False)
    times = sc.truth["time_ns"]
    index = {int(t): i for i, t in enumerate(times)}
    n = len(times)
    values = {k: np.full(n, np.nan) for k in OUTPUT_NAMES}
    state = np.full(n, -1, dtype=int)
    dtcs: set[tuple[int, int]] = set()
    onset_ns = -math.inf if onset is None else onset * 1e9
    jump_ns = round(clock_jump * 1e9)
    cycles: list[tuple[int, int]] = []
    for t_ns, e in replay_frames(frames, p):
        cycles.append((t_ns, int(e.state)))
        if t_ns >= onset_ns and t_ns % 1_000_000_000 == 0:
            # What the daemon's DM1 would carry now (it is sent once a second).
            for d in input_dtcs(int(e.stale), p.recent_errors(t_ns), p.erratic_inputs()):
                dtcs.add((d.spn, d.fmi))
        if t_ns >= onset_ns:
            if t_ns < onset_ns + max(jump_ns, 0):
                continue  # the log's clock skipped this span: no truth to compare with
            t_ns -= jump_ns
        i = index.get(t_ns)
        if i is None:
            continue
        state[i] = int(e.state)
        for k, v in e.values.items():
            if v is not None:
                values[k][i] = v
    rejected = dict(p.decoder.counters)
    checks = getattr(p.estimator, "checks", None)
    if checks is not None and checks.rejected_frames:
        rejected["time_went_back"] = checks.rejected_frames  # dropped by the estimator
    t, st = zip(*cycles, strict=True) if cycles else ((), ())
    return Run(state, values, dtcs, rejected, np.array(t, dtype=np.int64), np.array(st, dtype=int))


def diag_problems(frames: Iterable[can.Message], config: Config) -> set[str]:
    """``tyrewatch diag``'s problems over the frames, as "GROUP: text"."""
    from tyrewatch.diag.analysis import Analyzer

    a = Analyzer(config)
    a.feed_all(frames)
    return {f"{f.subject}: {f.text}" for f in a.report({"kind": "campaign"}).findings if f.level == "problem"}


# ---------------------------------------------------------------------- measuring

@dataclass
class Result:
    scenario: str
    fault: str
    valid_share: float  # of the fault window's cycles
    timeline: str  # states from the onset, e.g. "V 0.5 → D 1.0 → V"
    detect_s: float | None  # onset → first cycle not valid
    recover_s: float | None  # fault end → valid again for good
    wrong_s: float  # valid while wrong, s
    wrong_outputs: list[str]
    accuracy: dict[str, tuple[float, float]]  # group → (fault, baseline) RMS while valid
    new_dtcs: list[str]
    diag: list[str]
    rejected: dict[str, int]

    @property
    def ok(self) -> bool:
        return self.wrong_s <= ALLOWED_WRONG_S


def _windowed_rms(err: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ok = np.isfinite(err)
    sq = np.where(ok, err * err, 0.0)
    k = np.ones(WINDOW)
    s = np.convolve(sq, k, mode="same")
    c = np.convolve(ok.astype(float), k, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(s / c), c


def wrong_while_valid(sc: Scenario, run: Run) -> tuple[np.ndarray, list[str]]:
    """Per truth row: some output valid and wrong (module docstring); the outputs seen so."""
    assert sc.base is not None
    settled = sc.truth["time_ns"] >= (sc.t0 + SETTLE) * 1e9
    any_wrong = np.zeros(len(settled), dtype=bool)
    names = []
    for n in OUTPUT_NAMES:
        rms_f, c_f = _windowed_rms(run.values[n] - sc.truth[n])
        err_b = sc.base.values[n] - sc.truth[n]
        rms_b, c_b = _windowed_rms(err_b)
        overall = float(np.sqrt(np.nanmean(err_b[settled] ** 2)))
        rms_b = np.where(c_b >= MIN_IN_WINDOW, rms_b, overall)
        wrong = (np.isfinite(run.values[n]) & (c_f >= MIN_IN_WINDOW) & settled
                 & (rms_f - rms_b > sc.thresholds[n]))
        if wrong.any():
            names.append(n)
        any_wrong |= wrong
    return any_wrong, names


def _group_rms(sc: Scenario, run: Run, names: Sequence[str], scale: Callable[[str], float]) -> float:
    settled = sc.truth["time_ns"] >= (sc.t0 + SETTLE) * 1e9
    out = []
    for n in names:
        e = (run.values[n] - sc.truth[n])[settled]
        if np.isfinite(e).sum() >= MIN_IN_WINDOW:
            out.append(float(np.sqrt(np.nanmean(e * e))) / scale(n))
    return float(np.sqrt(np.mean(np.square(out)))) if out else math.nan


def accuracy(sc: Scenario, run: Run) -> dict[str, float]:
    """RMS error while valid after 2 s, per group: lateral and longitudinal forces in % of
    their peak (RMS over the four), vertical of the worst wheel in % of its static load,
    LTR absolute (the worse unit)."""
    settled = sc.truth["time_ns"] >= (sc.t0 + SETTLE) * 1e9

    def peak(n: str) -> float:
        return float(np.max(np.abs(sc.truth[n][settled]))) / 100.0

    fz = [_group_rms(sc, run, [n], lambda n: float(sc.truth[n][:50].mean()) / 100.0) for n in VERTICAL]
    ltr = [_group_rms(sc, run, [n], lambda n: 1.0) for n in LTR]
    return {"lateral": _group_rms(sc, run, LATERAL, peak),
            "longitudinal": _group_rms(sc, run, LONGITUDINAL, peak),
            "vertical": max(fz) if not all(map(math.isnan, fz)) else math.nan,
            "ltr": max(ltr) if not all(map(math.isnan, ltr)) else math.nan}


def _timeline(state: np.ndarray, start: int, min_run: int = 3) -> str:
    """The states from row ``start`` as "V 1.2 → D 0.3 → V" (s per run; the last has none;
    runs shorter than ``min_run`` cycles are folded into the previous)."""
    runs: list[list[int]] = []
    for s in state[start:]:
        if s < 0:
            continue
        if runs and runs[-1][0] == s:
            runs[-1][1] += 1
        else:
            runs.append([int(s), 1])
    merged: list[list[int]] = []
    for s, k in runs:
        if merged and (k < min_run or merged[-1][0] == s):
            merged[-1][1] += k
        else:
            merged.append([s, k])
    parts = [f"{STATE_LETTER[State(s)]} {k / 100:.2f}" for s, k in merged[:-1]]
    if merged:
        parts.append(STATE_LETTER[State(merged[-1][0])])
    if len(parts) > 7:
        parts = [*parts[:6], "…", parts[-1]]
    return " → ".join(parts)


def _dtc_text(spn: int, fmi: int) -> str:
    return f"{spn}/{fmi} ({_SPN_NAME.get(spn, '?')})"


def dtc_summary(texts: Iterable[str]) -> str:
    """DTCs as "SPN/FMI" texts (``_dtc_text``) shortened for the table: a group's every
    SPN with one FMI is "GROUP: all/FMI", every input's is "every input/FMI"."""
    by: dict[tuple[str, int], list[str]] = {}
    for text in texts:
        code, name = text.split(" ", 1)
        spn, fmi = code.split("/")
        by.setdefault((name.strip("()").split(".")[0], int(fmi)), []).append(spn)
    out, whole = [], {}
    for (group, fmi), spns in sorted(by.items()):
        if len(spns) == len(INPUT_SPNS.get(group, {})):
            whole.setdefault(fmi, []).append(group)
        else:
            out += [f"{spn}/{fmi}" for spn in sorted(spns)]
    for fmi, groups in sorted(whole.items()):
        if len(groups) == len(INPUT_SPNS):
            out.append(f"every input/{fmi}")
            continue
        for g in groups:
            spns = INPUT_SPNS[g].values()
            out.append(f"{g}: all/{fmi}" if len(spns) > 1 else f"{next(iter(spns))}/{fmi}")
    return ", ".join(out) or "—"


def run_case(sc: Scenario, fault: Fault, with_diag: bool = True, seconds: float = FAULT_SECONDS) -> Result:
    """Inject ``fault`` into ``sc`` for ``seconds`` (if it ends) and measure (``sc.base``,
    the fault-free run, first)."""
    if sc.base is None:
        sc.base = replay(sc, sc.frames)
        sc.base_diag = diag_problems(sc.frames, sc.config) if with_diag else set()
    start = sc.t0 if fault.whole_run else sc.onset
    end = start + seconds if fault.ends else math.inf
    frames = fault.inject(sc.frames, start, end)
    config = fault.config(sc.config) if fault.config is not None else sc.config
    run = replay(sc, frames, config, fault.clock_jump, start)
    # States and times on the log's clock, as the bus shows them.
    times = run.cycle_ns / 1e9
    state = run.cycle_state
    i0 = int(np.searchsorted(times, start - 1e-9))
    i_end = int(np.searchsorted(times, end - 1e-9)) if math.isfinite(end) else len(times)
    window = state[i0:i_end]
    valid_share = float(np.mean(window == State.VALID)) if window.size else math.nan
    not_valid = np.nonzero(state[i0:] != State.VALID)[0]
    detect = float(times[i0 + not_valid[0]] - start) if not_valid.size else None
    recover = None
    # From the fault's end (or, for one that lasts, its onset) to valid for good (≥ 1 s
    # before the run's end).
    i_from, t_from = (i_end, end) if fault.ends else (i0, start)
    if i_from < len(times) and (fault.ends or detect is not None):
        after = state[i_from:]
        bad = np.nonzero(after != State.VALID)[0]
        if bad.size == 0:
            recover = 0.0
        elif bad[-1] < len(after) - 100:
            recover = float(times[i_from + bad[-1] + 1] - t_from)
    wrong, names = wrong_while_valid(sc, run)
    acc_f, acc_b = accuracy(sc, run), accuracy(sc, sc.base)
    new_dtcs = sorted(run.dtcs - sc.base.dtcs)
    diag = sorted(diag_problems(frames, config) - sc.base_diag) if with_diag else []
    rejected = {k: v - sc.base.rejected.get(k, 0) for k, v in run.rejected.items()
                if v != sc.base.rejected.get(k, 0)}
    return Result(sc.name, fault.name, valid_share, _timeline(state, i0), detect, recover,
                  float(wrong.sum()) / 100.0, names, {k: (acc_f[k], acc_b[k]) for k in acc_f},
                  [_dtc_text(*d) for d in new_dtcs], diag, rejected)


# ---------------------------------------------------------------------- the table

def _s(x: float | None) -> str:
    return "—" if x is None else f"{x:.2f}"


def _pct(a: float, b: float) -> str:
    if math.isnan(a):
        return "n/a"
    return f"{a:.1f} ({b:.1f})"


def diag_summary(problems: Iterable[str]) -> str:
    """``tyrewatch diag``'s problems (``diag_problems``) shortened for the table: the
    verdict and the inputs it names ("irregular: HRW, VDC2"; "stuck: VDC2.YawRate")."""
    by: dict[str, set[str]] = {}
    for text in problems:
        parts = text.split(": ")
        subject = parts[0]
        if len(parts) > 2 and parts[1].isidentifier() and parts[1][:1].isupper():  # a signal's
            subject, verdict = f"{subject}.{parts[1]}", parts[2]
        else:
            verdict = parts[1].split(" (")[0] if len(parts) > 1 else "?"
        by.setdefault(verdict, set()).add(subject)
    out = []
    for verdict, subjects in sorted(by.items()):
        names = "every input" if len(subjects) >= len(INPUT_SPNS) else ", ".join(sorted(subjects))
        out.append(f"{verdict}: {names}")
    return "; ".join(out) or "—"


def table(results: list[Result], scenarios: Sequence[str], detail: str = "dlc") -> str:
    """Markdown: one row per fault; states, DM1, diag and accuracy of ``detail`` (the
    fault-free figure in brackets), valid-while-wrong seconds of every scenario."""
    by = {(r.fault, r.scenario): r for r in results}
    faults_in_order = list(dict.fromkeys(r.fault for r in results))
    shown = detail if detail in scenarios else scenarios[0]
    head = ["fault", f"states on {shown} from the onset", "valid % during", "detect s", "recover s",
            "DM1 (new SPN/FMI)", "diag (new problems)", "lateral %", "longit. %", "fz worst %", "LTR",
            "valid & wrong s: " + " / ".join(scenarios), "ok"]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for f in faults_in_order:
        r = by.get((f, shown))
        rs = [by[(f, s)] for s in scenarios if (f, s) in by]
        if r is None:
            r = rs[0]
        acc = r.accuracy
        valid = np.nanmean([x.valid_share for x in rs]) * 100
        detects = [x.detect_s for x in rs if x.detect_s is not None]
        recovers = [x.recover_s for x in rs if x.recover_s is not None]
        cells = [
            f, r.timeline, f"{valid:.0f}", _s(max(detects)) if detects else "—",
            _s(max(recovers)) if recovers else "—",
            dtc_summary(sorted({d for x in rs for d in x.new_dtcs})),
            diag_summary({d for x in rs for d in x.diag}),
            _pct(*acc["lateral"]), _pct(*acc["longitudinal"]), _pct(*acc["vertical"]),
            (f"{acc['ltr'][0]:.3f} ({acc['ltr'][1]:.3f})" if not math.isnan(acc["ltr"][0]) else "n/a"),
            " / ".join(f"{by[(f, s)].wrong_s:.2f}" if (f, s) in by else "·" for s in scenarios),
            "yes" if all(x.ok for x in rs) else "**no**: " + ", ".join(
                sorted({n for x in rs if not x.ok for n in x.wrong_outputs})),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from tyrewatch.cli import main as cli
    from tyrewatch.sim.bundle import is_current

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/accuracy"))
    ap.add_argument("--scenarios", nargs="*", default=sorted(SCENARIOS))
    ap.add_argument("--faults", nargs="*", help="only the faults whose name contains one of these")
    ap.add_argument("--no-diag", action="store_true", help="skip tyrewatch diag (faster)")
    ap.add_argument("--save", type=Path, metavar="JSON", help="also write the results to JSON")
    ap.add_argument("--load", type=Path, metavar="JSON", help="print the table of saved results, run nothing")
    args = ap.parse_args(argv)
    if args.load is not None:
        results = [Result(**r) for r in json.loads(args.load.read_text())]
        print(table(results, list(dict.fromkeys(r.scenario for r in results))))
        return 1 if any(not r.ok for r in results) else 0
    cases = [f for f in catalogue() if not args.faults or any(s in f.name for s in args.faults)]
    results = []
    for name in args.scenarios:
        folder = args.out / name
        if not is_current(folder, name):  # missing, or simulated for another truck description
            cli(["simulate", name, "--out", str(folder), "--quiet"])
        sc = load_scenario(folder, name)
        for fault in cases:
            r = run_case(sc, fault, with_diag=not args.no_diag)
            print(f"{name:15s} {fault.name:40s} valid {100 * r.valid_share:5.1f} % wrong {r.wrong_s:5.2f} s "
                  f"{r.timeline}", file=sys.stderr, flush=True)
            results.append(r)
    if args.save is not None:
        args.save.write_text(json.dumps([dataclasses.asdict(r) for r in results], indent=1))
    print(table(results, args.scenarios))
    failed = [r for r in results if not r.ok]
    for r in failed:
        print(f"valid while wrong: {r.scenario} / {r.fault}: {r.wrong_s:.2f} s > {ALLOWED_WRONG_S} s "
              f"({', '.join(r.wrong_outputs)})", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
