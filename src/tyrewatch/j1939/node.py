"""tyrewatch's J1939 node duties in one place: the address claim (J1939-81) and DM1
(J1939-73), for the daemon. Pure like its parts: time in, frames out."""

from __future__ import annotations

import logging
from collections.abc import Iterable
from typing import Any

import can

from tyrewatch.j1939.address_claim import AddressClaimer
from tyrewatch.j1939.transport import Outbox

log = logging.getLogger("tyrewatch.j1939")


class J1939Node:
    """The claimer and the DM1 source of one tyrewatch on one bus."""

    def __init__(self, bus: Any) -> None:
        from tyrewatch.j1939.dm1 import Dm1Source

        self.claimer = AddressClaimer.for_bus(bus)
        self.dm1_source = Dm1Source(bus.preferred_address)
        self.transmit = bus.transmit
        self._started = False
        # BAM packets wait here for their 50 ms spacing (J1939-21).
        self.outbox = Outbox()
        self._outbox_address: int | None = None

    @property
    def address(self) -> int | None:
        return self.claimer.address

    @property
    def claimed(self) -> bool:
        return self.claimer.claimed

    def may_send(self, t: float) -> bool:
        return self.transmit and self.claimer.may_send(t)

    def describe(self) -> str:
        return self.claimer.describe()

    def restart(self, t: float) -> list[can.Message]:
        """Claim again (at start, and when the bus comes back)."""
        self._started = True
        return self._events(self.claimer.start(t))

    def handle(self, msg: can.Message, t: float) -> list[can.Message]:
        return self._events(self.claimer.handle(msg, t))

    def poll(self, t: float) -> list[can.Message]:
        """Timed frames due now: the claim's, and DM1 transport packets."""
        out = self.restart(t) if not self._started else self._events(self.claimer.poll(t))
        if self.address != self._outbox_address:
            # Packets of a transfer from an address we no longer hold must not go out.
            self.outbox.clear()
            self._outbox_address = self.address
        if self.may_send(t):
            out.extend(self.outbox.due(t))
        return out

    def dm1(self, t_ns: int, stale_bits: int, errors: dict[str, list[str]],
            erratic: Iterable[tuple[str, str]] = ()) -> list[can.Message]:
        """The DM1 due at ``t_ns`` (the daemon calls this once a second): one frame now, or a
        BAM announcement now with its packets queued for :meth:`poll`. ``errors``: input
        group → signals received with the J1939 error indicator lately; ``erratic``: the
        (group, signal) the estimator's plausibility checks find wrong now."""
        t = t_ns / 1e9
        if self.address is not None:
            self.dm1_source.dm1.source_address = self.address
        frames = self.dm1_source.update(t, stale_bits, errors, erratic)
        if not self.may_send(t) or self.address is None:
            return []
        self.outbox.push(frames)
        return self.outbox.due(t)

    def diagnostics(self) -> dict[str, Any]:
        c = self.claimer
        return {"address": self.address, "claim_state": c.state,
                "claims_seen": {f"0x{a:02X}": str(n) for a, n in sorted(c.claims.items())},
                "active_dtcs": self.dm1_source.active_count(),
                # claims that imitate ours: of our address by another NAME, of our NAME elsewhere
                "claim_contests": {k: c.counters[k] for k in ("contested", "defended", "lost",
                                                              "own_name_elsewhere")},
                "last_contender": None if c.last_contender is None else str(c.last_contender)}

    def _events(self, frames: list[can.Message]) -> list[can.Message]:
        for event in self.claimer.pop_events():
            log.info("%s", event.text)
        return frames
