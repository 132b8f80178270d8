"""The diagnostic report of one stretch of bus traffic (a recording or a live listen).

:class:`Analyzer` takes frames one at a time (``feed``) in any number — nothing per
frame is kept but the intervals of each stream — and :meth:`Analyzer.report` builds a
:class:`Report`: bus load, error frames, one row per (PGN, source) stream, one row per
input tyrewatch needs, the J1939 network, and the *findings*. A finding is a
``problem`` (something the estimate needs is missing or unhealthy: ``tyrewatch diag``
exits 3) or a ``warning`` (worth knowing, the estimate is not harmed).

What is a problem: for every required input (INTERFACE.md section 1, all but CCVS1):
no usable frame; a rate verdict of slow or irregular (:mod:`~tyrewatch.diag.timing`);
a signal that is n/a, implausible, stuck or disagrees (:mod:`~tyrewatch.diag.inputs`);
two senders of a group that no config pins (the decoder keeps whichever it hears first);
frames too short to decode in 5 % or more of a group's frames; a DTC in another ECU's
DM1 naming an SPN the estimator uses. And bus-off, or the bus failing while listened to.
Everything else — CCVS1's own findings, a fast input, timing of groups tyrewatch does
not read, error frames, bus load over ``LOAD_WARNING``, address-claim conflicts, lamps
lit in DM1s, damage in a log — is a warning.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import can

from tyrewatch.config import Config
from tyrewatch.daemon.buslink import error_classes
from tyrewatch.diag.busload import BusLoad, LoadFigures
from tyrewatch.diag.inputs import (
    MEANING,
    MISSING_VALUES_LIMIT,
    REQUIRED,
    USED,
    InputValues,
    SignalReport,
    lost_outputs,
    signal_problem,
    summarise,
)
from tyrewatch.diag.network import Network
from tyrewatch.diag.timing import StreamTable, Timing, judge
from tyrewatch.j1939.address_claim import Name
from tyrewatch.j1939.codec import (
    INPUT_GROUPS,
    SENSOR_NODE_GROUPS,
    STATUS_GROUP,
    InputDecoder,
    J1939Database,
    database,
)
from tyrewatch.j1939.imitation import OWN_PGNS, SENT_PGNS
from tyrewatch.j1939.transport import PGN_TP_CM, PGN_TP_DT

FORMAT = 1  # of the JSON report (report.schema.json)
DEFAULT_BITRATE = 500000
LOAD_WARNING = 70.0  # %: J1939 networks are planned for well under this
#: Names of the PGNs the DBC does not describe but J1939 network management uses.
PROTOCOL_NAMES = {PGN_TP_CM: "TP.CM", PGN_TP_DT: "TP.DT"}
#: Groups sent cyclically and also on change (INTERFACE.md section 2).
ON_CHANGE = frozenset({STATUS_GROUP})
_REJECTIONS_OF_AN_INPUT = ("short_dlc", "bad_timestamp", "wrong_source", "conflicting_source", "malformed")


@dataclass(frozen=True)
class Finding:
    level: str  # "problem" or "warning"
    subject: str
    text: str


@dataclass(frozen=True)
class GroupRow:
    """One (PGN, source) stream. Periods and jitter in ms."""

    pgn: int
    name: str
    source: int
    priorities: list[int]
    destinations: list[int]  # PDU1 groups only (empty for PDU2)
    count: int
    mean_period_ms: float | None
    median_period_ms: float | None
    jitter_p50_ms: float | None
    jitter_p99_ms: float | None
    longest_silence_ms: float | None
    gaps: int
    expected_cycle_ms: float | None
    verdict: str | None
    reasons: list[str]
    input: bool  # a group tyrewatch reads


@dataclass(frozen=True)
class InputRow:
    group: str
    pgn: int
    required: bool
    present: bool
    sources: list[int]
    source_used: int | None
    pinned_source: int | None
    frames: int  # of this PGN, any source
    accepted: int  # decoded as input
    rejected: dict[str, int]
    rate_verdict: str | None
    rate_reasons: list[str]
    median_period_ms: float | None
    expected_cycle_ms: float | None
    not_available_fraction: float | None
    error_fraction: float | None
    signals: list[SignalReport]
    healthy: bool
    problems: list[str]
    warnings: list[str]
    meaning: str
    lost_outputs: list[str]


@dataclass(frozen=True)
class ClaimRow:
    address: int
    name: str  # hex
    fields: dict[str, int | bool]
    description: str
    count: int
    conflict: bool


@dataclass(frozen=True)
class RequestRow:
    requester: int
    destination: int
    pgn: int
    pgn_name: str
    count: int


@dataclass(frozen=True)
class DtcRow:
    spn: int
    fmi: int
    occurrence: int | None
    active: bool  # in the source's latest DM1
    used_by: str | None  # "GROUP.Signal" when the estimator uses this SPN


@dataclass(frozen=True)
class Dm1Row:
    source: int
    messages: int
    multi_packet: int
    lamps: dict[str, str]
    flash: dict[str, str]
    dtcs: list[DtcRow]


@dataclass(frozen=True)
class TransportRow:
    kind: str  # "bam" or "rts"
    started: int
    completed: int
    aborted: int
    timed_out: int
    replaced: int
    incomplete: int
    bad_packet: int
    completed_by_pgn: dict[str, int]


@dataclass(frozen=True)
class NetworkReport:
    address_claims: list[ClaimRow]
    conflicts: dict[str, list[str]]  # address → NAMEs
    cannot_claim: list[str]
    requests: list[RequestRow]
    dm1: list[Dm1Row]
    transport: list[TransportRow]
    orphan_packets: int


@dataclass(frozen=True)
class Report:
    format: int
    source: dict[str, Any]
    config: str | None
    start: float | None
    end: float | None
    bus_load: LoadFigures
    error_frames: dict[str, int]  # by class
    bus_off: int
    bus_events: list[str]
    log: dict[str, Any] | None
    frame_kinds: dict[str, int]
    decoder_rejections: dict[str, int]
    parameter_groups: list[GroupRow]
    inputs: list[InputRow]
    network: NetworkReport
    findings: list[Finding]

    @property
    def healthy(self) -> bool:
        return not any(f.level == "problem" for f in self.findings)

    @property
    def exit_status(self) -> int:
        """0: everything tyrewatch needs is there and healthy; 3: it is not."""
        return 0 if self.healthy else 3

    def to_json(self) -> dict[str, Any]:
        out = _clean(dataclasses.asdict(self))
        out["healthy"] = self.healthy
        out["exit_status"] = self.exit_status
        return out


def _clean(x: Any) -> Any:
    """JSON-ready: NaN and infinities are null, floats rounded to 6 decimals (µs for times in
    s, ns for periods in ms)."""
    if isinstance(x, float):
        return round(x, 6) if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return x


def _ms(x: float | None) -> float | None:
    return None if x is None else x * 1000.0


def hex_address(a: int) -> str:
    return f"0x{a:02X}"


class Analyzer:
    """Feed frames, then :meth:`report`. ``config`` (optional) gives the bit rate, the
    pinned sensor-node address, tyrewatch's own address and the trailer's axles;
    ``start`` the beginning of the observed span (a live listen's start; a log's first
    frame when None)."""

    def __init__(self, config: Config | None = None, *, bitrate: int | None = None,
                 start: float | None = None, db: J1939Database | None = None) -> None:
        self.config = config
        self.db = db or database()
        bus = config.bus if config is not None else None
        self.bitrate = bitrate or (bus.bitrate if bus is not None else DEFAULT_BITRATE)
        self.load = BusLoad(self.bitrate, start)
        self.streams = StreamTable()
        self.network = Network()
        if bus is not None:
            self.decoder = InputDecoder.for_bus(bus, db=self.db)
            self.pinned = bus.sensor_node_address
        else:
            self.decoder = InputDecoder(None, None, db=self.db)
            self.pinned = None
        axles = {a.name for a in config.axles} if config is not None else None
        self.values = InputValues(self.db, trailer_axle3=axles is None or "trailer3" in axles)
        self.errors: Counter[str] = Counter()
        self.kinds: Counter[str] = Counter()
        self.rejected: dict[int, Counter[str]] = {}
        self.bus_events: list[str] = []
        self._input_pgns = {self.db.group(g).pgn: g for g in INPUT_GROUPS}
        # For the imitation findings: by source address, received frames of tyrewatch's
        # own PGNs, of PGNs tyrewatch never sends, and of any PGN; the addresses a
        # tyrewatch MCAP marks frames as sent from.
        self._own_pgn_rx: Counter[int] = Counter()
        self._never_ours_rx: Counter[int] = Counter()
        self._rx_by_source: Counter[int] = Counter()
        self._tx_sources: set[int] = set()

    def begin(self, start: float) -> None:
        """The observed span starts at ``start`` (a live listen: when the bus was open)."""
        self.load.start = start

    def feed(self, msg: can.Message) -> None:
        self.load.add(msg)
        if msg.is_error_frame:
            self.kinds["error"] += 1
            self.errors.update(error_classes(msg))
            return
        if not msg.is_extended_id:
            self.kinds["standard_id"] += 1
            return
        if msg.is_remote_frame:
            self.kinds["remote"] += 1
            return
        self.kinds["j1939"] += 1
        can_id = msg.arbitration_id
        pf = (can_id >> 16) & 0xFF
        pgn = (can_id >> 8) & (0x3FF00 if pf < 240 else 0x3FFFF)
        self.streams.add(msg.timestamp, pgn, can_id & 0xFF, (can_id >> 26) & 7,
                         (can_id >> 8) & 0xFF if pf < 240 else 0xFF)
        self.network.feed(msg)
        source = can_id & 0xFF
        if not msg.is_rx:
            self._tx_sources.add(source)
            return  # a frame the recording node sent itself: not an input
        self._rx_by_source[source] += 1
        if pgn in OWN_PGNS:
            self._own_pgn_rx[source] += 1
        elif pgn not in SENT_PGNS:
            self._never_ours_rx[source] += 1
        counters = self.decoder.counters
        before = [counters[k] for k in _REJECTIONS_OF_AN_INPUT] if pgn in self._input_pgns else None
        d = self.decoder.decode(msg)
        if d is not None:
            self.values.add(d)
        elif before is not None:
            for k, n in zip(_REJECTIONS_OF_AN_INPUT, before, strict=True):
                if counters[k] != n:
                    self.rejected.setdefault(pgn, Counter())[k] += 1

    def feed_all(self, frames: Iterable[can.Message]) -> None:
        for msg in frames:
            self.feed(msg)

    def bus_event(self, text: str) -> None:
        """The bus failed (or came back) while listening."""
        self.bus_events.append(text)

    # ------------------------------------------------------------------ the report

    def report(self, source: dict[str, Any], *, end: float | None = None,
               log: dict[str, Any] | None = None) -> Report:
        self.network.finish()
        figures = self.load.figures(end)
        start = self.load.start
        stop = end if end is not None else self.load.last
        span = (start, stop) if start is not None and stop is not None else None
        findings: list[Finding] = []
        groups = self._group_rows(span)
        inputs = [self._input_row(g, span) for g in (*REQUIRED, "CCVS1")]
        network = self._network()
        for row in inputs:
            level = "problem" if row.required else "warning"
            findings += [Finding(level, row.group, p) for p in row.problems]
            findings += [Finding("warning", row.group, w) for w in row.warnings]
        findings += self._other_findings(figures, groups, network, log)
        return Report(FORMAT, source, str(self.config.path) if self.config is not None else None,
                      start, stop, figures, dict(sorted(self.errors.items())), self.errors["bus_off"],
                      list(self.bus_events), log, dict(sorted(self.kinds.items())),
                      dict(sorted(self.decoder.counters.items())), groups, inputs, network, findings)

    def _name(self, pgn: int) -> str:
        g = self.db.by_pgn.get(pgn)
        return g.name if g is not None else PROTOCOL_NAMES.get(pgn, "unknown")

    def _cycle(self, pgn: int) -> float | None:
        g = self.db.by_pgn.get(pgn)
        return g.cycle_ms / 1000.0 if g is not None and g.cycle_ms else None

    def _group_rows(self, span: tuple[float, float] | None) -> list[GroupRow]:
        rows = []
        for (pgn, source), s in sorted(self.streams.streams.items()):
            cycle = self._cycle(pgn)
            t = judge(s, cycle, span, on_change=self._name(pgn) in ON_CHANGE)
            pdu1 = (pgn >> 8) & 0xFF < 240
            rows.append(GroupRow(pgn, self._name(pgn), source, sorted(s.priorities),
                                 sorted(s.destinations) if pdu1 else [], s.count, _ms(t.mean_period),
                                 _ms(t.median_period), _ms(t.jitter_p50), _ms(t.jitter_p99),
                                 _ms(t.longest_silence), t.gaps, _ms(cycle), t.verdict, list(t.reasons),
                                 pgn in self._input_pgns))
        return rows

    def _input_row(self, group: str, span: tuple[float, float] | None) -> InputRow:
        g = self.db.group(group)
        pgn, cycle = g.pgn, self._cycle(g.pgn)
        required = group in REQUIRED
        streams = self.streams.of_pgn(pgn)
        sources = sorted(s.source for s in streams)
        pinned = self.pinned if group in SENSOR_NODE_GROUPS else None
        used = pinned if pinned is not None else self.decoder.active_sources.get(pgn)
        if used is None and streams:
            used = streams[0].source
        stream = next((s for s in streams if s.source == used), None)
        timing: Timing = judge(stream, cycle, span)
        accepted = self.decoder.decoded.get(group, 0)
        rejected = dict(sorted(self.rejected.get(pgn, Counter()).items()))
        frames = sum(s.count for s in streams)
        signals = self.values.reports(group)
        na, err = summarise(signals)
        problems: list[str] = []
        warnings: list[str] = []
        if not frames:
            problems.append(f"missing: no frame received; {MEANING[group]}")
        elif not accepted:
            if pinned is not None and pinned not in sources:
                problems.append(f"missing from the pinned sensor node {hex_address(pinned)} (sent only by "
                                f"{_addresses(sources)}, ignored); {MEANING[group]}")
            else:
                why = ", ".join(f"{k} {v}" for k, v in rejected.items()) or "not decoded"
                problems.append(f"{frames} frames, none usable ({why}); {MEANING[group]}")
        else:
            if timing.verdict in ("slow", "irregular"):
                problems.append(f"{timing.verdict}: {'; '.join(timing.reasons)}")
            elif timing.verdict == "fast":
                warnings.append(f"fast: {'; '.join(timing.reasons)}")
            short = rejected.get("short_dlc", 0)
            if short:
                text = f"{short} of {frames} frames too short to decode"
                (problems if short >= MISSING_VALUES_LIMIT * frames else warnings).append(text)
            bad_time = rejected.get("bad_timestamp", 0)
            if bad_time:
                warnings.append(f"{bad_time} of {frames} frames without a usable time stamp (not decoded)")
            for r in signals:
                if signal_problem(r):
                    problems.append(f"{r.name}: {r.verdict.replace('_', ' ')}: {r.detail}")
                elif r.verdict == "not_available" and r.optional:
                    warnings.append(f"{r.name}: {r.detail}")
                elif r.used and r.not_available_fraction:
                    warnings.append(f"{r.name}: {r.not_available_fraction:.1%} of frames n/a or error")
        others = [a for a in sources if a != used]
        if others and frames:
            if pinned is not None:
                warnings.append(f"also sent by {_addresses(others)}: ignored (bus.sensor_node_address "
                                f"pins {hex_address(pinned)})")
            else:
                assert used is not None  # frames: a stream, whose source is used when none is active
                problems.append(f"sent by {len(sources)} sources ({_addresses(sources)}): the decoder keeps "
                                f"the first it hears ({hex_address(used)}) and drops the others, so which "
                                f"one is used depends on start-up order")
        problems += self._dtc_problems(group)
        return InputRow(group, pgn, required, accepted > 0, sources, used, pinned, frames, accepted,
                        rejected, timing.verdict if frames else "missing", list(timing.reasons),
                        _ms(timing.median_period), _ms(cycle), na, err, signals, not problems, problems,
                        warnings, MEANING[group], lost_outputs(group) if required else [])

    def _dtc_problems(self, group: str) -> list[str]:
        spns = {spn: name for name, spn in USED[group].items()}
        out = []
        for source, seen in sorted(self.network.dm1.items()):
            active = {(d.spn, d.fmi) for d in seen.last.dtcs} if seen.last is not None else set()
            for spn, fmi in sorted(active):
                if spn in spns:
                    oc = seen.occurrences.get((spn, fmi))
                    out.append(f"{hex_address(source)} reports DTC SPN {spn} ({spns[spn]}) FMI {fmi}"
                               f"{f' (occurrence {oc})' if oc is not None else ''} in its DM1")
        return out

    def _network(self) -> NetworkReport:
        net = self.network
        conflicts = net.conflicts()
        claims = [ClaimRow(c.address, str(c.name), _name_fields(c.name), c.name.describe(), c.count,
                           c.address in conflicts)
                  for _, c in sorted(net.claims.items())]
        requests = [RequestRow(req, dst, pgn, self._name(pgn), n)
                    for (req, dst, pgn), n in sorted(net.requests.items())]
        used_spns = {spn: f"{g}.{s}" for g, sigs in USED.items() for s, spn in sigs.items()}
        dm1 = []
        for source, seen in sorted(net.dm1.items()):
            active = {(d.spn, d.fmi) for d in seen.last.dtcs} if seen.last is not None else set()
            dtcs = [DtcRow(spn, fmi, oc, (spn, fmi) in active, used_spns.get(spn))
                    for (spn, fmi), oc in sorted(seen.occurrences.items())]
            last = seen.last
            dm1.append(Dm1Row(source, seen.messages, seen.multi_packet, dict(last.lamps) if last else {},
                              dict(last.flash) if last else {}, dtcs))
        tp = net.transport
        transport = []
        for kind in ("bam", "rts"):
            c = {o: tp.counts[(kind, o)] for o in ("started", "completed", "aborted", "timed_out", "replaced",
                                                    "incomplete", "bad_packet")}
            done = {str(pgn): n for (k, pgn), n in sorted(tp.by_pgn.items()) if k == kind}
            transport.append(TransportRow(kind, **c, completed_by_pgn=done))
        by_address = {hex_address(a): [str(n) for n in names] for a, names in conflicts.items()}
        return NetworkReport(claims, by_address, [str(n) for n in net.cannot_claim()], requests, dm1,
                             transport, tp.orphans)

    def _other_findings(self, load: LoadFigures, groups: list[GroupRow], network: NetworkReport,
                        log: dict[str, Any] | None) -> list[Finding]:
        out: list[Finding] = []
        if self.errors["bus_off"]:
            out.append(Finding("problem", "bus", f"{self.errors['bus_off']} bus-off event(s): the controller "
                                                 "left the bus and frames were lost"))
        out += [Finding("problem", "bus", e) for e in self.bus_events if e.startswith("bus down")]
        other_errors = {k: v for k, v in self.errors.items() if k != "bus_off"}
        if other_errors:
            out.append(Finding("warning", "bus", "error frames: " + ", ".join(
                f"{k} {v}" for k, v in sorted(other_errors.items()))))
        if load.percent is not None and load.percent > LOAD_WARNING:
            out.append(Finding("warning", "bus", f"bus load {load.percent:.1f} % (over {LOAD_WARNING:g} %)"))
        if load.fd_frames:
            out.append(Finding("warning", "bus", f"{load.fd_frames} CAN FD frames (not J1939, not in the "
                                                 "load)"))
        for row in groups:
            if not row.input and row.verdict not in (None, "ok"):
                out.append(Finding("warning", f"{row.name} from {hex_address(row.source)}",
                                   f"{row.verdict}: {'; '.join(row.reasons)}"))
        for address, names in network.conflicts.items():
            out.append(Finding("warning", "address claim", f"{address} claimed by {len(names)} NAMEs: "
                                                           f"{', '.join(names)}"))
        for name in network.cannot_claim:
            out.append(Finding("warning", "address claim", f"NAME {name} could not claim an address"))
        config = self.config
        own = config.bus.preferred_address if config is not None else None
        if config is not None and own is not None:
            ours = Name(identity_number=config.bus.name_identity)
            for c in network.address_claims:
                if c.address == own and c.name != str(ours):
                    out.append(Finding("warning", "address claim", f"tyrewatch's preferred address "
                                       f"{hex_address(own)} is claimed by NAME {c.name}"))
        out += self._imitation_findings(network)
        for d in network.dm1:
            lit = [k.replace("_", " ") for k, v in d.lamps.items() if v == "on"]
            if lit:
                out.append(Finding("warning", f"DM1 from {hex_address(d.source)}",
                                   f"lamp on: {', '.join(lit)}"))
        for t in network.transport:
            lost = t.aborted + t.timed_out + t.incomplete + t.bad_packet
            if lost:
                out.append(Finding("warning", f"transport protocol ({t.kind.upper()})",
                                   f"{lost} of {t.started} sessions not completed"))
        if log is not None and not log.get("clean", True):
            out.append(Finding("warning", "log", f"damaged: {log.get('describe')}"))
        return out


    def _imitation_findings(self, network: NetworkReport) -> list[Finding]:
        """Frames that imitate tyrewatch (tyrewatch.j1939.imitation has the rules the
        daemon applies; a bystander knows less): tyrewatch's address is the one a tyrewatch
        MCAP marks its sent frames with, else the one its NAME (from the config) claims,
        else the preferred address; without a config, only several senders of its PGNs."""
        out: list[Finding] = []
        ours = set(self._tx_sources)
        if not ours and self.config is not None:
            name = str(Name(identity_number=self.config.bus.name_identity))
            ours = {c.address for c in network.address_claims if c.name == name and c.address != 0xFE}
            if len(ours) > 1:
                out.append(Finding("warning", "imitation", f"tyrewatch's NAME {name} claimed from "
                                   f"{_addresses(sorted(ours))}: tyrewatch moved (a lost claim), or "
                                   "another node claims with its NAME (a second unit with the same "
                                   "bus.name_identity)"))
            ours = ours or {self.config.bus.preferred_address}
        others = {a: n for a, n in sorted(self._own_pgn_rx.items()) if a not in ours}
        if ours:
            for a, n in others.items():
                out.append(Finding("warning", "imitation", f"{n} frames of tyrewatch's own PGNs (TFE_*) from "
                                   f"{hex_address(a)}, not tyrewatch's address ({_addresses(sorted(ours))}): "
                                   "another tyrewatch or a node imitating it; a receiver that matches by PGN "
                                   "takes them for tyrewatch's estimates"))
        elif len(others) > 1:
            out.append(Finding("warning", "imitation", f"tyrewatch's own PGNs (TFE_*) from {len(others)} "
                               f"sources ({_addresses(others)}): all but one imitate it (give --config to "
                               "say which address is tyrewatch's)"))
        for a in sorted(ours):
            # From a tyrewatch MCAP every received frame from its address is someone else's;
            # from a plain recording only the PGNs tyrewatch never sends can be told apart.
            n = self._rx_by_source[a] if self._tx_sources else self._never_ours_rx[a]
            if n:
                out.append(Finding("warning", "imitation", f"{n} frames from {hex_address(a)}, tyrewatch's "
                                   "address, that tyrewatch did not send: another node uses its address "
                                   "(tyrewatch ignores them)"))
        return out


def _addresses(sources: Iterable[int]) -> str:
    return ", ".join(hex_address(a) for a in sources)


def _name_fields(name: Name) -> dict[str, int | bool]:
    return {f.name: getattr(name, f.name) for f in dataclasses.fields(name)}

