"""Drawing a monitor :class:`~tyrewatch.diag.monitor_state.Snapshot` with rich."""

from __future__ import annotations

import time

from rich.console import Group, RenderableType
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from tyrewatch.diag.monitor_state import Snapshot

GAUGE_WIDTH = 41  # characters for LTR −1..+1, the middle one is 0
ROLLOVER_STYLE = {"none": "green", "caution": "bold yellow", "warning": "bold white on red"}
STATE_STYLE = {"starting": "yellow", "converging": "yellow", "valid": "bold green", "degraded": "bold yellow",
               "fault": "bold red"}
FORCE_ROWS = (("front", "front axle"), ("rear", "drive axle"), ("trailer", "trailer axles"),
              ("hitch", "fifth wheel"))
WHEEL_ROWS = ("front", "rear", "trailer1", "trailer2", "trailer3")


def _num(x: float | None, fmt: str) -> Text:
    return Text("n/a", style="dim") if x is None else Text(format(x, fmt))


def _kn(x: float | None) -> Text:
    return _num(None if x is None else x / 1000.0, "+8.1f")


def gauge(ltr: float | None) -> Text:
    """A bar from −1 to +1 with a marker at ``ltr`` (clamped), and the number."""
    cells = ["─"] * GAUGE_WIDTH
    middle = GAUGE_WIDTH // 2
    cells[middle] = "┼"
    if ltr is None:
        return Text("".join(cells), style="dim") + Text("    n/a", style="dim")
    at = round(middle + max(-1.0, min(1.0, ltr)) * middle)
    style = "red" if abs(ltr) >= 0.8 else "yellow" if abs(ltr) >= 0.6 else "green"
    bar = Text("".join(cells[:at]))
    bar.append("█", style=style)
    bar.append("".join(cells[at + 1:]))
    return bar + Text(f" {ltr:+6.2f}")


def header(s: Snapshot) -> Panel:
    when = time.strftime("%H:%M:%S", time.gmtime(s.t)) + " UTC" if s.t is not None else "-"
    line = Text.assemble(("tyrewatch monitor", "bold"), f"  {s.source}  ", f"{when}  ",
                         f"{s.elapsed_s:7.2f} s  {s.frames} frames  {s.cycles} cycles  ",
                         ("state ", ""), (s.state.upper(), STATE_STYLE.get(s.state, "")), "  ",
                         ("rollover ", ""), (s.rollover.upper(), ROLLOVER_STYLE.get(s.rollover, "")))
    lines: list[RenderableType] = [line]
    if s.trailer:
        lines.append(Text(s.trailer))
    if s.stale:
        lines.append(Text(f"stale inputs: {', '.join(s.stale)}", style="bold yellow"))
    if s.erratic:
        # Arriving and in range, but wrong: the outputs that need them are blanked as if stale.
        lines.append(Text(f"erratic inputs: {', '.join(s.erratic)} (DM1 FMI 2)", style="bold red"))
    if s.note:
        lines.append(Text(s.note, style="italic"))
    return Panel(Group(*lines), padding=(0, 1))


def inputs_table(s: Snapshot) -> Table:
    t = Table(title="Inputs", title_justify="left", expand=True, pad_edge=False)
    t.add_column("group")
    t.add_column("SA")
    t.add_column("rate Hz", justify="right")
    t.add_column("nominal", justify="right")
    t.add_column("age ms", justify="right")
    t.add_column("values (as the estimator uses them)", ratio=1, overflow="fold")
    for g in s.groups:
        age = Text("never", style="red") if g.age_s is None else Text(
            f"{g.age_s * 1000:.0f}", style="red" if g.stale else "")
        name = Text(g.group, style="bold red" if g.stale else "")
        values = Text()
        for i, v in enumerate(g.values):
            if i:
                values.append("  ")
            values.append(f"{v.label} ")
            values.append_text(_num(v.value, ".4g"))
            if v.unit:
                values.append(f" {v.unit}", style="dim")
        t.add_row(name, f"0x{g.source:02X}" if g.source is not None else "-", f"{g.rate_hz:.0f}",
                  f"{g.nominal_hz:.0f}" if g.nominal_hz else "-", age, values)
    return t


def forces_table(s: Snapshot) -> Table:
    t = Table(title="Forces kN", title_justify="left")
    t.add_column("")
    t.add_column("fx", justify="right")
    t.add_column("fy", justify="right")
    for key, label in FORCE_ROWS:
        t.add_row(label, _kn(s.estimate(f"fx_{key}")), _kn(s.estimate(f"fy_{key}")))
    return t


def wheels_table(s: Snapshot) -> Table:
    t = Table(title="Wheel loads kN", title_justify="left")
    t.add_column("axle")
    t.add_column("left", justify="right")
    t.add_column("right", justify="right")
    for axle in WHEEL_ROWS:
        t.add_row(axle, _kn(s.estimate(f"fz_{axle}_left")), _kn(s.estimate(f"fz_{axle}_right")))
    return t


def ltr_panel(s: Snapshot) -> Panel:
    body = Group(Text("load transfer ratio  −1 (all on the left) … +1 (all on the right)", style="dim"),
                 Text("tractor ") + gauge(s.estimate("ltr_tractor")),
                 Text("trailer ") + gauge(s.estimate("ltr_trailer")),
                 Text(f"rollover warning: {s.rollover}", style=ROLLOVER_STYLE.get(s.rollover, "")))
    return Panel(body, title="LTR", title_align="left")


def view(s: Snapshot, *, footer: str | None = None) -> RenderableType:
    """The whole screen."""
    estimates = Table.grid(padding=(0, 2))
    estimates.add_row(forces_table(s), wheels_table(s), ltr_panel(s))
    parts: list[RenderableType] = [header(s), inputs_table(s), estimates]
    if s.other_rates:
        parts.append(Text("other traffic (Hz): " + ", ".join(f"{name} {pgn} {rate:.0f}"
                                                             for pgn, name, rate in s.other_rates)))
    if footer:
        parts.append(Text(footer, style="dim"))
    return Group(*parts)
