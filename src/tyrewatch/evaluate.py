"""Replay a simulated drive and compare with its truth.csv (docs/accuracy.md, tests)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from tyrewatch.estimator.core import OUTPUT_NAMES, Estimator, EstimatorParams
from tyrewatch.replay import estimate_frames
from tyrewatch.sim.output import read_truth_csv

SETTLE = 2.0  # s: errors count after this (the "after 2 s")
WHEELS = [n[3:] for n in OUTPUT_NAMES if n.startswith("fz_")]


@dataclass
class Run:
    truth: dict[str, np.ndarray]
    estimate: dict[str, np.ndarray]  # NaN where not valid
    state: np.ndarray
    rollover: np.ndarray
    config: dict
    estimator: Estimator | None = None  # as it ended the run

    def errors(self, name: str) -> np.ndarray:
        s = self.truth["time_ns"] >= self.truth["time_ns"][0] + SETTLE * 1e9
        return (self.estimate[name] - self.truth[name])[s]

    def static_load(self, wheel: str) -> float:
        return float(self.truth[f"fz_{wheel}"][:50].mean())


def replay(folder: Path, differentiator=None, config: Path | None = None, **overrides) -> Run:
    """Run the estimator over ``folder``/drive.log with ``folder``/vehicle.toml (or
    ``config``: another truck's, or another loading's)."""
    cfg = tomllib.loads((config or folder / "vehicle.toml").read_text())
    est = Estimator(EstimatorParams.from_config(cfg, **overrides), differentiator=differentiator)
    truth = read_truth_csv(folder / "truth.csv")
    index = {int(t): i for i, t in enumerate(truth["time_ns"])}
    n = len(truth["time_ns"])
    values = {k: np.full(n, np.nan) for k in OUTPUT_NAMES}
    state = np.zeros(n, dtype=int)
    rollover = np.zeros(n, dtype=int)
    for t_ns, e in estimate_frames(can.LogReader(str(folder / "drive.log")), est):
        i = index.get(t_ns)
        if i is None:
            continue
        state[i] = int(e.state)
        rollover[i] = e.rollover
        for k, v in e.values.items():
            if v is not None:
                values[k][i] = v
    return Run(truth, values, state, rollover, cfg, est)


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.nanmean(x * x)))


def summary(run: Run) -> dict[str, tuple[float, float]]:
    """Per output: (RMS, max) error, as % of the static load (fz), % of the peak (forces)
    or absolute (LTR)."""
    out = {}
    for name in OUTPUT_NAMES:
        e = run.errors(name)
        if name.startswith("fz_"):
            ref = run.static_load(name[3:]) / 100.0
        elif name.startswith("ltr"):
            ref = 1.0
        else:
            ref = np.max(np.abs(run.truth[name])) / 100.0
        out[name] = (rms(e) / ref, float(np.nanmax(np.abs(e))) / ref)
    return out
