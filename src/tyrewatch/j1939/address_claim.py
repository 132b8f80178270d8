"""J1939-81 network management: tyrewatch's NAME and its address claim.

A pure state machine (no bus, no clock, no thread): the daemon feeds it every received
frame with :meth:`AddressClaimer.handle` and calls :meth:`AddressClaimer.poll` each cycle;
both take the time in seconds and return the frames to send, stamped with the time they
are due. Replaying a log through it gives the same frames every time. docs/j1939.md says
why this is not a library (python-can-j1939, the kernel's CAN_J1939).

The NAME (J1939-81, 64 bits, sent little-endian as the 8 data bytes of Address Claimed):

======  ====================  ==========================================================
bits    field                 tyrewatch's value
======  ====================  ==========================================================
0-20    identity number       ``bus.name_identity`` (the only field in the config)
21-31   manufacturer code     0: the code SAE leaves unassigned ("reserved"); a product
                              must put its SAE-assigned code here
32-34   ECU instance          0
35-39   function instance     0
40-47   function              33 "System Monitor" (industry-group independent): it
                              watches the vehicle and commands nothing, unlike 45
                              "Vehicle Dynamic Stability Control", which the ESC holds
48      reserved              0
49-55   vehicle system        1 "Tractor" (on-highway): it sits on the tractor's bus
56-59   vehicle system inst.  0
60-62   industry group        1 on-highway equipment
63      arbitrary address     1: it can move to another address when it loses its own
======  ====================  ==========================================================

Claiming (J1939-81):

* :meth:`~AddressClaimer.start` sends Address Claimed (PGN 60928 to the global address,
  priority 6, source address = the address claimed, data = the NAME) for the preferred
  address. Other frames may follow only 250 ms later (:meth:`~AddressClaimer.may_send`),
  the time a contender has to object. J1939-81 lets addresses 0-127 and 248-253 start at
  once; tyrewatch always waits, because a contender can take any address and 250 ms at
  start-up costs nothing.
* A contending claim for our address: the lower NAME wins. If ours is lower we defend
  (send our claim again). If not, an arbitrary-address-capable NAME claims the next
  address of the dynamic range 128-247, after the one lost, that no other node is seen to
  hold (:attr:`~AddressClaimer.claims`) or send from (:attr:`~AddressClaimer.heard`: a
  node that sends without claiming, like the bundled scenarios' trailer sensor node at
  0xA1, holds its address all the same); when there is none, or the NAME is not arbitrary
  address capable, it sends Cannot Claim (Address Claimed from the null address 254)
  after the pseudo-random 0-153 ms delay J1939-81 asks for, and goes silent.
* A claim carrying our own NAME is our own frame (echoed, or in a replayed log): ignored.
  From another address it is not: a second unit with our NAME (two tyrewatch with one
  ``bus.name_identity``) or a forger; counted (``own_name_elsewhere``), and ignored.
* Every claim of the address we hold by another NAME is counted (``contested``, then
  ``defended`` or ``lost``), with the latest contender's NAME: J1939-81 makes us give
  way to a lower NAME, so a node that imitates our claim with one takes the address
  (and, claim after claim, every address we move to); the count shows it.
* A Request (PGN 59904) for PGN 60928, to the global address or to ours, is answered
  with our claim, or with Cannot Claim (after the delay) when we hold no address.
* ``transmit=False`` (``bus.transmit = false``): listen only, never a frame; the claims
  of other nodes are still tracked for ``tyrewatch diag``.
"""

from __future__ import annotations

import zlib
from collections import Counter
from dataclasses import dataclass
from functools import total_ordering
from typing import Any, NamedTuple

import can

from tyrewatch.j1939.codec import GLOBAL, NULL_ADDRESS, make_id, parse_id

PGN_ADDRESS_CLAIMED = 60928  # 0xEE00, PDU1
PGN_REQUEST = 59904  # 0xEA00, PDU1
PRIORITY = 6  # J1939-81 default priority of Address Claimed
CLAIM_WAIT = 0.250  # s, J1939-81: silence after a claim, for contenders to object
DYNAMIC_RANGE = range(128, 248)  # addresses an arbitrary-address-capable CA may take
CANNOT_CLAIM_STEP = 0.0006  # s; delay = 0..255 steps = 0..153 ms (J1939-81)

#: The states of :attr:`AddressClaimer.state`.
STATES = ("idle", "claiming", "claimed", "cannot_claim", "listen_only")

# (name, first bit, width) of each NAME field, least significant first.
_FIELDS = (
    ("identity_number", 0, 21),
    ("manufacturer_code", 21, 11),
    ("ecu_instance", 32, 3),
    ("function_instance", 35, 5),
    ("function", 40, 8),
    ("reserved", 48, 1),
    ("vehicle_system", 49, 7),
    ("vehicle_system_instance", 56, 4),
    ("industry_group", 60, 3),
    ("arbitrary_address_capable", 63, 1),
)

DEFAULT_MANUFACTURER_CODE = 0
DEFAULT_FUNCTION = 33  # System Monitor
DEFAULT_VEHICLE_SYSTEM = 1  # Tractor (industry group 1)
DEFAULT_INDUSTRY_GROUP = 1  # on-highway equipment


@total_ordering
@dataclass(frozen=True)
class Name:
    """A J1939-81 NAME. Ordering is by numeric value: the lower NAME has priority."""

    identity_number: int = 0
    manufacturer_code: int = DEFAULT_MANUFACTURER_CODE
    ecu_instance: int = 0
    function_instance: int = 0
    function: int = DEFAULT_FUNCTION
    reserved: int = 0
    vehicle_system: int = DEFAULT_VEHICLE_SYSTEM
    vehicle_system_instance: int = 0
    industry_group: int = DEFAULT_INDUSTRY_GROUP
    arbitrary_address_capable: bool = True

    def __post_init__(self) -> None:
        for field_name, _, width in _FIELDS:
            v = getattr(self, field_name)
            if not isinstance(v, int) or not 0 <= v < 1 << width:
                raise ValueError(f"NAME {field_name} {getattr(self, field_name)!r}: "
                                 f"must be 0..{(1 << width) - 1}")
        object.__setattr__(self, "arbitrary_address_capable", bool(self.arbitrary_address_capable))

    @property
    def value(self) -> int:
        """The NAME as the 64-bit number that arbitration compares."""
        return sum(int(getattr(self, f)) << start for f, start, _ in _FIELDS)

    @classmethod
    def from_value(cls, value: int) -> Name:
        if not 0 <= value < 1 << 64:
            raise ValueError(f"NAME {value:#x}: not a 64-bit number")
        # Any: arbitrary_address_capable arrives as 0 or 1, which __post_init__ makes a bool.
        fields: dict[str, Any] = {f: (value >> start) & ((1 << width) - 1) for f, start, width in _FIELDS}
        return cls(**fields)

    def encode(self) -> bytes:
        """The 8 data bytes of Address Claimed (little-endian: identity number first)."""
        return self.value.to_bytes(8, "little")

    @classmethod
    def decode(cls, data: bytes | bytearray) -> Name:
        if len(data) != 8:
            raise ValueError(f"a NAME is 8 bytes, not {len(data)}")
        return cls.from_value(int.from_bytes(data, "little"))

    def __lt__(self, other: object) -> bool:
        if not isinstance(other, Name):
            return NotImplemented
        return self.value < other.value

    def __str__(self) -> str:
        return f"{self.value:016X}"

    def describe(self) -> str:
        """Every field, for ``tyrewatch diag``."""
        return (f"NAME {self}: identity {self.identity_number}, manufacturer {self.manufacturer_code}, "
                f"function {self.function} instance {self.function_instance}, ECU instance "
                f"{self.ecu_instance}, vehicle system {self.vehicle_system} instance "
                f"{self.vehicle_system_instance}, industry group {self.industry_group}, "
                f"{'arbitrary address capable' if self.arbitrary_address_capable else 'fixed address'}")


def cannot_claim_delay(name: Name) -> float:
    """The pseudo-random 0-153 ms delay before this NAME's Cannot Claim.

    J1939-81 asks for a random delay so that several CAs that cannot claim do not
    collide; derived from the NAME (CRC-32 of its bytes, low 8 bits × 0.6 ms) it differs
    between NAMEs that differ only in their identity number, and a replay repeats it.
    """
    return (zlib.crc32(name.encode()) & 0xFF) * CANNOT_CLAIM_STEP


class ClaimEvent(NamedTuple):
    """Something the daemon should log: when (s) and what."""

    time: float
    text: str


def address_claimed(name: Name, address: int, timestamp: float) -> can.Message:
    """The Address Claimed frame of ``name`` from ``address`` (NULL_ADDRESS: Cannot Claim)."""
    can_id = make_id(PGN_ADDRESS_CLAIMED, address, PRIORITY, GLOBAL)
    return can.Message(timestamp=timestamp, arbitration_id=can_id, is_extended_id=True, dlc=8,
                       data=name.encode(), is_rx=False)


class AddressClaimer:
    """The J1939-81 address claim of one NAME (see the module docstring for the rules).

    ``state`` is one of ``STATES``; ``address`` the address held (while claiming too), None
    when there is none; ``claims`` the address → NAME of every other node seen claiming,
    for diagnostics and to choose a free address (the latest claimant of each address:
    a node that left may be replaced without contention); ``events`` what happened,
    oldest first (:meth:`pop_events` takes them), ``event`` the latest text (kept).
    """

    def __init__(self, name: Name, preferred: int = 0xA0, transmit: bool = True) -> None:
        if not 0 <= preferred < NULL_ADDRESS:
            raise ValueError(f"preferred address {preferred:#x}: must be 0..253")
        self.name = name
        self.preferred = preferred
        self.transmit = transmit
        self.state = "idle" if transmit else "listen_only"
        self.address: int | None = None
        self.claims: dict[int, Name] = {}
        #: Addresses never to move to although nobody claims them (a sensor node that
        #: sends without claiming, like the trailer node at bus.sensor_node_address).
        self.reserved: set[int] = set()
        #: Source addresses of every frame received: never moved to either.
        self.heard: set[int] = set()
        self.events: list[ClaimEvent] = []
        #: contested / defended / lost / own_name_elsewhere (see the module docstring).
        self.counters: Counter[str] = Counter()
        self.last_contender: Name | None = None
        self._last_event: str | None = None
        self._send_from = float("inf")  # may_send from then on
        self._cannot_claim_at: float | None = None  # a Cannot Claim waiting for its delay

    @classmethod
    def for_bus(cls, bus: Any) -> AddressClaimer:
        """The claimer of a ``tyrewatch.config.BusConfig``: NAME identity, preferred
        address and transmit from the config, the other NAME fields the defaults."""
        claimer = cls(Name(identity_number=bus.name_identity), bus.preferred_address, bus.transmit)
        if getattr(bus, "sensor_node_address", None) is not None:
            claimer.reserved.add(bus.sensor_node_address)
        return claimer

    # ------------------------------------------------------------------ queries

    @property
    def event(self) -> str | None:
        return self._last_event

    @property
    def claimed(self) -> bool:
        return self.state == "claimed"

    def may_send(self, t: float) -> bool:
        """Whether frames other than network management may be sent from ``address`` at ``t``."""
        return self.state in ("claiming", "claimed") and t >= self._send_from

    def pop_events(self) -> list[ClaimEvent]:
        """The events since the last call (the daemon logs them)."""
        events, self.events = self.events, []
        return events

    def describe(self) -> str:
        if self.address is not None:
            return f"0x{self.address:02X} ({self.state})"
        return self.state.replace("_", " ")

    # ------------------------------------------------------------------ inputs

    def start(self, t: float) -> list[can.Message]:
        """Claim the preferred address (again, after a bus-off or a restart)."""
        if not self.transmit:
            self.state = "listen_only"
            self._log(t, "listen only (bus.transmit = false): no address claimed, no frame sent")
            return []
        self._cannot_claim_at = None
        return [self._claim(self.preferred, t, "claiming preferred address")]

    def handle(self, msg: can.Message, t: float) -> list[can.Message]:
        """React to one received frame: Address Claimed or a Request for it."""
        if msg.is_error_frame or msg.is_remote_frame or not msg.is_extended_id:
            return []
        ident = parse_id(msg.arbitration_id)
        # Moving onto an address a node sends from would make its frames look like ours to
        # every receiver (and to tyrewatch.j1939.imitation).
        self.heard.add(ident.source)
        data = bytes(msg.data)
        # Any destination: J1939-81 sends claims to the global address, but a claim answering
        # a request to one node takes our address all the same.
        if ident.pgn == PGN_ADDRESS_CLAIMED and len(data) >= 8:
            return self._on_claim(ident.source, Name.decode(data[:8]), t)
        if ident.pgn == PGN_REQUEST and len(data) >= 3 \
                and int.from_bytes(data[:3], "little") == PGN_ADDRESS_CLAIMED:
            return self._on_request(ident.source, ident.destination, t)
        return []

    def poll(self, t: float) -> list[can.Message]:
        """Timed actions: the end of the 250 ms wait, a delayed Cannot Claim."""
        if self.state == "claiming" and t >= self._send_from:
            self.state = "claimed"
            self._log(t, f"address 0x{self.address:02X} claimed")
        if self._cannot_claim_at is not None and t >= self._cannot_claim_at:
            at, self._cannot_claim_at = self._cannot_claim_at, None
            if self.transmit:
                self._log(at, f"sent Cannot Claim (NAME {self.name})")
                return [address_claimed(self.name, NULL_ADDRESS, at)]
        return []

    # ------------------------------------------------------------------ the rules

    def _on_claim(self, source: int, name: Name, t: float) -> list[can.Message]:
        if name == self.name:
            if self.transmit and source not in (self.address, NULL_ADDRESS):
                self.counters["own_name_elsewhere"] += 1
            return []  # our own claim (from elsewhere: not a claim we can contest by NAME)
        for address in [a for a, n in self.claims.items() if n == name]:
            del self.claims[address]  # a NAME holds one address: it moved or gave up
        if source in (NULL_ADDRESS, GLOBAL):
            return []  # Cannot Claim from another node: it holds nothing
        if source != self.address or self.state not in ("claiming", "claimed"):
            self.claims[source] = name
            return []
        self.counters["contested"] += 1
        self.last_contender = name
        if self.name < name:
            self.counters["defended"] += 1
            self._log(t, f"defended address 0x{source:02X} against NAME {name} (ours has priority)")
            return [address_claimed(self.name, source, t)]
        self.counters["lost"] += 1
        self.claims[source] = name
        lost = f"lost address 0x{source:02X} to NAME {name}"
        if not self.name.arbitrary_address_capable:
            return self._give_up(t, f"{lost}; not arbitrary address capable")
        new = self._free_address(source)
        if new is None:
            span = f"{DYNAMIC_RANGE.start}-{DYNAMIC_RANGE.stop - 1}"
            return self._give_up(t, f"{lost}; no free address in {span}")
        return [self._claim(new, t, f"{lost}; claiming")]

    def _on_request(self, source: int, destination: int, t: float) -> list[can.Message]:
        if destination != GLOBAL and (self.address is None or destination != self.address):
            return []
        if self.state in ("claiming", "claimed"):
            assert self.address is not None
            return [address_claimed(self.name, self.address, t)]
        if self.state == "cannot_claim" and self._cannot_claim_at is None:
            self._cannot_claim_at = t + cannot_claim_delay(self.name)
        return []

    def _claim(self, address: int, t: float, why: str) -> can.Message:
        self.address = address
        self.state = "claiming"
        self._send_from = t + CLAIM_WAIT
        self._log(t, f"{why} 0x{address:02X} with NAME {self.name}")
        return address_claimed(self.name, address, t)

    def _give_up(self, t: float, why: str) -> list[can.Message]:
        self.address = None
        self.state = "cannot_claim"
        self._send_from = float("inf")
        self._cannot_claim_at = t + cannot_claim_delay(self.name)
        self._log(t, f"{why}: cannot claim an address; silent until restarted")
        return []

    def _free_address(self, lost: int) -> int | None:
        """The first address of the dynamic range after ``lost`` (wrapping) no other node holds."""
        n = len(DYNAMIC_RANGE)
        first = (lost - DYNAMIC_RANGE.start + 1) % n if lost in DYNAMIC_RANGE else 0
        for i in range(n):
            address = DYNAMIC_RANGE.start + (first + i) % n
            if address not in self.claims and address not in self.reserved and address not in self.heard \
                    and address != lost:
                return address
        return None

    def _log(self, t: float, text: str) -> None:
        self.events.append(ClaimEvent(t, text))
        self._last_event = text
