"""The trailer's load from the air springs: its mass and its CoG, weighed by the bellows.

A semi-trailer's payload changes with every trip, but the config's ``[trailer]`` table
(mass, yaw inertia, CoG, the axles' and the sensor's positions relative to that CoG)
describes one loading. With the wrong one every force is wrong — a 35 % lighter trailer
than configured is 28-33 % off its axle loads — and the plausibility checks, rightly, call
it a fault. The bellows weigh the train on every drive, so the estimator can take the
trailer as it is instead (docs/model.md § 4):

* the trailer's axle group carries W_g = Σ p·A + the axles' own weight;
* the tractor's two axles carry the tractor's own weight m1·g (from the config: a
  tractor's mass moves only with its fuel, ≈ 3 %) plus the king-pin load F_k.

Vertical balance of the tractor, then of the trailer, then the trailer's moments about
the king pin (L = lft + lrt, the king pin to the axle group's centre, fixed by the
chassis whatever the load):

    F_k = F_front + F_rear − m1·g                                  (4.1)
    m2  = (F_k + W_g) / g                                          (4.2)
    lft = W_g · L / (m2·g),   lrt = L − lft                        (4.3)

The front axle's share of F_k checks the tractor's side of it (a wrong tractor mass does
not fit; a drive-axle bellow's offset, which moves F_k, passes), as
``core.Estimator._static_group_loads`` splits it:

    F_front = m1·g·lr / (lf + lr) + F_k·(lr − lh) / (lf + lr)       (4.4)

What the bellows cannot weigh is scaled from the configured loading (``adapted_params``):
the yaw inertia keeps its radius of gyration (a uniformly loaded box's inertia, as
config/example.toml computes it, is proportional to its mass); the CoG height is kept
(the payload's height is not in the statics; the part load's 0.14 m lower CoG, with the
2 % inertia, moved the part-load drive's lateral RMS by ≤ 0.1 point of their peaks); the
trailer's axles and its sensor stay where they are on the chassis, so their positions
relative to the CoG move with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from tyrewatch.estimator.dynamics import G

#: Adopt the bellows' trailer when its mass is further than this share from the params'
#: (``ADOPT_MASS_SHARE_ROUGH`` while ``Plausibility.rough_road``, unless the dampers'
#: jacking is taken off every group's load: ``Plausibility.jacking_corrected``) or its CoG
#: further than ``ADOPT_COG_SHARE`` of L (the king pin to the axle group). Fault-free with
#: the right config, from 1 to 2 s of bellow data: the mass within 0.02 % on the smooth
#: roads and −1.2 to +1.3 % on the B/C road with the jacking taken off (+1.5 to +5.5 %
#: without: a config without the [[axle]] damper keys), the CoG within 0.045 m (0.6 % of L).
ADOPT_MASS_SHARE = 0.05
ADOPT_MASS_SHARE_ROUGH = 0.08
ADOPT_COG_SHARE = 0.02
#: The weighing: once every group's load average holds this much bellow data (s).
ADOPT_AFTER = 1.0
#: The front axle's load against (4.4): further off than this share, the tractor is not
#: as configured (its mass, a bellow), and the trailer is not adopted. Fault-free ≤ 2.5 %.
FRONT_TOLERANCE = 0.10
#: A trailer's CoG lies between the king pin and its axles: outside this share of L the
#: loads are not a trailer's (a bellow's offset, a missing axle in the config).
COG_RANGE = (0.2, 0.98)
#: s at standstill after which the next drive weighs the trailer again (loading and
#: unloading happen there; a traffic light's stop is weighed again and, unchanged, kept).
STANDSTILL_S = 20.0
#: s of bellow data some group's load average holds more than another's, after which a
#: weighing gives up (that group's bellows missing or in doubt): until then a load
#: mismatch is not yet a fault. Counted in data, not time: a truck accelerating through
#: its gears for half a minute gathers none (``plausibility.LOAD_AX``) and is not given up on.
WEIGH_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class TrailerLoad:
    """What the bellows weigh (4.1-4.4)."""

    mass: float  # kg, m2
    hitch_to_cog: float  # m, lft
    kingpin: float  # N, F_k
    front_ratio: float  # measured front axle load over (4.4)


def kingpin_load(front: float, rear: float, m1: float) -> float:
    """(4.1): the king-pin load, N, from the tractor's measured axle loads (N)."""
    return front + rear - m1 * G


def trailer_mass(kingpin: float, group: float) -> float:
    """(4.2): the trailer's mass, kg, from the king-pin load and its axle group's (N)."""
    return (kingpin + group) / G


def hitch_to_cog(group: float, mass: float, length: float) -> float:
    """(4.3): lft, the king pin to the trailer's CoG (m); ``length`` = lft + lrt."""
    return group * length / (mass * G)


def front_axle_load(m1: float, kingpin: float, lf: float, lr: float, lh: float) -> float:
    """(4.4): the tractor's front axle load (N) with ``kingpin`` on the fifth wheel."""
    wb = lf + lr
    return m1 * G * lr / wb + kingpin * (lr - lh) / wb


def weigh(front: float, rear: float, group: float, rp: Any) -> TrailerLoad:
    """The trailer from the three measured static loads (N: front axle, drive axle,
    trailer group) and the tractor of ``rp`` (``dynamics.RigidParams``)."""
    fk = kingpin_load(front, rear, rp.m1)
    m2 = trailer_mass(fk, group)
    lft = hitch_to_cog(group, m2, rp.lft + rp.lrt) if m2 > 0 else math.nan
    return TrailerLoad(m2, lft, fk, front / front_axle_load(rp.m1, fk, rp.lf, rp.lr, rp.lh))


def implausible(load: TrailerLoad, rp: Any, trailer_axles_mass: float) -> str | None:
    """Why these loads are not a trailer that could be adopted (None: they are)."""
    length = rp.lft + rp.lrt
    if not all(map(math.isfinite, (load.mass, load.hitch_to_cog, load.front_ratio))):
        return "loads not measured"
    if abs(load.front_ratio - 1.0) > FRONT_TOLERANCE:
        off = 100 * (load.front_ratio - 1)
        return f"the tractor's front axle carries {off:+.0f} % of what its mass implies"
    if load.mass <= trailer_axles_mass:
        return f"{load.mass:.0f} kg is no more than the trailer's axles"
    lo, hi = COG_RANGE
    if not lo * length <= load.hitch_to_cog <= hi * length:
        return f"a CoG {load.hitch_to_cog:.2f} m behind the king pin is not between it and the axles"
    return None


def differs(load: TrailerLoad, rp: Any, rough: bool = False) -> bool:
    """Whether the weighed trailer is far enough from ``rp``'s to be adopted (``rough``:
    weighed on a rough road with the bellows' loads carrying the dampers' jacking)."""
    share = ADOPT_MASS_SHARE_ROUGH if rough else ADOPT_MASS_SHARE
    return (abs(load.mass / rp.m2 - 1.0) > share
            or abs(load.hitch_to_cog - rp.lft) > ADOPT_COG_SHARE * (rp.lft + rp.lrt))


def adapted_params(p: Any, mass: float, lft: float) -> Any:
    """``p`` (``core.EstimatorParams``) with the trailer of ``mass`` (kg) and CoG ``lft``
    (m behind the king pin); what the bellows cannot weigh scaled as the module says."""
    rp = p.rigid
    shift = lft - rp.lft  # the CoG moved back by this: what is behind it comes nearer
    rigid = replace(rp, m2=mass, iz2=rp.iz2 * mass / rp.m2, lft=lft, lrt=rp.lft + rp.lrt - lft)
    axles = tuple(replace(a, position=a.position + shift) if a.unit == 1 else a for a in p.axles)
    x, y, z = p.sensor_trailer
    return replace(p, rigid=rigid, axles=axles, sensor_trailer=(x + shift, y, z))
