"""Regenerate the bundled vehicle files ``config/<scenario>.toml`` from the simulator.

    python -m tyrewatch.sim.bundle [CONFIG_DIR]

The tests check that the files in the repository equal what this writes, so the
bundled configs and the simulated trucks cannot drift apart.
"""

from __future__ import annotations

import sys
from pathlib import Path

from tyrewatch.sim.output import scenario_vehicle_toml
from tyrewatch.sim.scenarios import SCENARIOS
from tyrewatch.sim.vehicle import default_truck


def bundled_configs() -> dict[str, str]:
    return {name: scenario_vehicle_toml(s, default_truck(s.payload)) for name, s in SCENARIOS.items()}


def is_current(folder: Path, scenario: str) -> bool:
    """Whether ``folder`` holds a ``tyrewatch simulate scenario`` run of the simulator's
    present truck: its ``drive.log`` exists and its ``vehicle.toml`` is what the simulator
    writes now. The benches reuse simulated folders; one made before the truck's
    description changed (new config keys, other values) would give the old figures."""
    try:
        text = (folder / "vehicle.toml").read_text(encoding="utf-8")
    except OSError:
        return False
    return (folder / "drive.log").exists() and text == bundled_configs().get(scenario)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    folder = Path(argv[0]) if argv else Path(__file__).resolve().parents[3] / "config"
    for name, text in bundled_configs().items():
        (folder / f"{name}.toml").write_text(text, encoding="utf-8")
        print(folder / f"{name}.toml")
    return 0


if __name__ == "__main__":
    sys.exit(main())
