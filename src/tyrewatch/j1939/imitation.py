"""Frames that imitate tyrewatch: detected, counted, reported, never used as input.

Two kinds, each checked on every received frame before it reaches the decoder
(:meth:`tyrewatch.pipeline.Pipeline.receive`):

* ``own_pgn_other_source``: one of tyrewatch's own parameter groups (TFE_LAT … TFE_STATUS,
  INTERFACE.md section 2) from any address but ours. A receiver of the estimates that
  filters by PGN alone (as INTERFACE.md section 1 has tyrewatch do with its own inputs)
  would take them for tyrewatch's: another tyrewatch on the bus with its own address, a
  misconfigured ECU, or a forger.
* ``from_own_address``: a frame whose source address is the one tyrewatch holds, that
  tyrewatch did not send. J1939 gives each address one owner; a second sender of it is
  either an address conflict the claim did not resolve (a node that sends without
  claiming) or a forger, and every receiver will mix its frames with ours. Which frames
  count depends on what the pipeline knows of its own sending (``strict``):

  - the daemon (``strict``: it sends and reports every frame it sent, and its own frames
    never come back: python-can's ``receive_own_messages`` is off): *every* frame from
    our address, except a copy of one we sent in the last ``SENT_MEMORY`` frames (an
    interface that does echo);
  - a replay, ``tyrewatch monitor``, a listen-only daemon (not ``strict``: a recording of
    the bus holds tyrewatch's own frames as received ones, and a listener shares the
    address with the tyrewatch it watches): only frames of parameter groups tyrewatch
    never sends (anything but TFE_*, Address Claimed, DM1 and its transport frames), such
    as a VDC2 from our address. Our own groups from our address are tyrewatch's own
    outputs and go to the decoder, which counts them as ``own_output``.

  Address Claimed is never counted here: a claim of our address by another NAME is the
  address claim's business (J1939-81 says who keeps it), counted there.

Frames from our address would otherwise reach the decoder, which accepts any source for
an input group that no config pins: a forged VDC2 from 0xA0 heard before the real one
would take the group over by the first-source rule. None of these frames is decoded.

The claims side (a claim of our address by another NAME, our NAME claimed from another
address) is :class:`tyrewatch.j1939.address_claim.AddressClaimer`'s.
"""

from __future__ import annotations

import logging
from collections import Counter, deque
from typing import Any

import can

from tyrewatch.j1939.address_claim import PGN_ADDRESS_CLAIMED
from tyrewatch.j1939.codec import OUTPUT_GROUPS, STATUS_GROUP, database
from tyrewatch.j1939.dm1 import PGN_DM1
from tyrewatch.j1939.transport import PGN_TP_CM, PGN_TP_DT

log = logging.getLogger("tyrewatch.security")

#: tyrewatch's own parameter groups (the estimates and the status).
OWN_PGNS = frozenset(database().group(n).pgn for n in (*OUTPUT_GROUPS, STATUS_GROUP))
#: Every parameter group tyrewatch sends (the J1939 node's as well).
SENT_PGNS = OWN_PGNS | {PGN_ADDRESS_CLAIMED, PGN_DM1, PGN_TP_CM, PGN_TP_DT}
#: Frames remembered as sent: ~10 cycles of the daemon's ~6 frames, ample for an echo,
#: which comes back within a cycle or two.
SENT_MEMORY = 64
KINDS = ("own_pgn_other_source", "from_own_address")


def _pgn(can_id: int) -> int:
    return (can_id >> 8) & (0x3FF00 if (can_id >> 16) & 0xFF < 240 else 0x3FFFF)


class ImitationGuard:
    """Tells frames that imitate tyrewatch apart (see the module docstring).

    ``address``: the address tyrewatch holds (None: none, after a lost claim; then no
    frame is from our address). ``strict``: the caller reports every frame it sends with
    :meth:`sent` and never receives its own frames back."""

    def __init__(self, address: int | None, strict: bool) -> None:
        self.address = address
        self.strict = strict
        self.counters: Counter[str] = Counter()
        self.by_source: Counter[int] = Counter()  # imitating frames per source address
        self.by_pgn: Counter[int] = Counter()  # … per PGN (bounded: see _count)
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        self.last_id: int | None = None
        self._sent: deque[tuple[int, bytes]] = deque()
        # The same frames counted, so that a flood from our address costs a lookup per frame,
        # not a scan of the last SENT_MEMORY.
        self._sent_count: Counter[tuple[int, bytes]] = Counter()
        self._reported: set[tuple[str, int]] = set()

    def sent(self, msg: can.Message) -> None:
        """A frame we put on the bus (an echo of it is ours, not an imitation)."""
        if self.strict:
            key = (msg.arbitration_id, bytes(msg.data))
            sent, count = self._sent, self._sent_count
            sent.append(key)
            count[key] += 1
            if len(sent) > SENT_MEMORY:
                old = sent.popleft()
                if count[old] == 1:
                    del count[old]
                else:
                    count[old] -= 1

    def check(self, msg: can.Message, t_ns: int) -> bool:
        """True when ``msg`` imitates tyrewatch (counted; the caller must drop it)."""
        if msg.is_error_frame or msg.is_remote_frame or not msg.is_extended_id:
            return False
        can_id = msg.arbitration_id
        if not 0 <= can_id <= 0x1FFFFFFF:
            return False  # not a J1939 identifier: the decoder counts it
        pgn = _pgn(can_id)
        if pgn == PGN_ADDRESS_CLAIMED:
            # A claim from our address is a contest (or our own NAME, harmless): J1939-81
            # rules, the claimer's to count and to answer.
            return False
        if can_id & 0xFF == self.address:
            if self.strict:
                if (can_id, bytes(msg.data)) in self._sent_count:
                    return False
            elif pgn in SENT_PGNS:
                return False
            return self._count("from_own_address", can_id, pgn, t_ns)
        if pgn in OWN_PGNS:
            return self._count("own_pgn_other_source", can_id, pgn, t_ns)
        return False

    def _count(self, kind: str, can_id: int, pgn: int, t_ns: int) -> bool:
        self.counters[kind] += 1
        source = can_id & 0xFF
        self.by_source[source] += 1
        # A forger can send from our address with every one of 2^18 PGNs: keep the first
        # few dozen apart, the rest together.
        self.by_pgn[pgn if pgn in self.by_pgn or len(self.by_pgn) < 32 else -1] += 1
        if self.first_ns is None:
            self.first_ns = t_ns
        self.last_ns, self.last_id = t_ns, can_id
        if (kind, source) not in self._reported:
            # Once per kind and source (at most 512 lines): a forger must not flood the journal.
            self._reported.add((kind, source))
            what = ("tyrewatch's own PGN %d from 0x%02X, which is not tyrewatch's address"
                    if kind == "own_pgn_other_source" else
                    "PGN %d from 0x%02X, tyrewatch's own address, not sent by tyrewatch")
            log.warning("imitation: " + what + " (frame 0x%08X); ignored, counted in /diagnostics",
                        pgn, source, can_id)
        return True

    @property
    def frames(self) -> int:
        return sum(self.counters.values())

    def diagnostics(self) -> dict[str, Any]:
        """The ``imitation`` section of /diagnostics."""
        return {
            "frames": self.frames,
            **{k: self.counters[k] for k in KINDS},
            "by_source": {f"0x{a:02X}": n for a, n in sorted(self.by_source.items())},
            "by_pgn": {("other" if p < 0 else str(p)): n for p, n in sorted(self.by_pgn.items())},
            "first_ns": self.first_ns,
            "last_ns": self.last_ns,
            "last_id": None if self.last_id is None else f"0x{self.last_id:08X}",
        }
