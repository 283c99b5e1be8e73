"""A map's relay route, from its topology alone: legs, their skills, and which robot serves each.

The parcel's way from ``P`` to ``T`` is the descent of T's distance field (at the parcel's
clearance) from ``P``. The handover zones it passes through, in order, cut it into legs. A
corridor of the map (`relay_mjx.maps.generate.corridor_pieces`: a piece of corridor floor with a
zone at each mouth, two of them or, at a junction, more) entered at zone a and left at zone b is a
Corridor Helper Pushing leg a -> b (a zone inside a corridor that the parcel passes cuts it into
two corridor legs, with a handover there);
everything between corridors is a Room Pushing leg (``P`` -> the first zone, a corridor's exit ->
the next corridor's entry, the last exit -> ``T``). Legs are served in order, each by the
unassigned robot nearest (along free space, at the robot's clearance) to where the leg starts,
among those that can get there without passing through a corridor the parcel has yet to pass
(the floor of every corridor leg from this one on counts as wall): a robot sent down such a
corridor meets the parcel head-on, or comes out where the pusher needs to be. When no such
robot is free, the previous leg's robot goes on with the next leg (it switches skill at the
zone, and that handover needs no wait). Only the first leg, when no robot stands on its side of
the corridors, falls back to any robot that can reach ``P``.

`derive_route` raises `NoRelay` with one clear line when the map has no valid relay: no ``P`` or
``T``, ``T`` unreachable for the parcel, no robot on the map, or no robot that can reach ``P``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from relay_mjx.maps import fields as F
from relay_mjx.maps.generate import corridor_labels, corridor_pieces
from relay_mjx.maps.layout import PARCEL_CLEARANCE, Layout

ROOM, CORRIDOR = "room", "corridor"
ROBOT_CLEARANCE = 0.09  # a robot's clearance for reachability (m; its radius, less a margin)
TARGET = -1  # a leg's goal: the target 'T' (else a zone index)
START = -1  # a leg's start: the parcel start 'P' (else a zone index)


class NoRelay(ValueError):
  """The map has no valid relay (the message says why, in one line)."""


@dataclasses.dataclass(frozen=True)
class Leg:
  skill: str  # ROOM or CORRIDOR
  start: int  # START ('P') or the zone the leg starts at
  goal: int  # TARGET ('T') or the zone the leg ends at
  robot: int  # the robot that pushes this leg


@dataclasses.dataclass(frozen=True)
class Route:
  legs: tuple[Leg, ...]
  zones: tuple[int, ...]  # the zones the parcel passes, in order
  path: np.ndarray  # (n, 2) the parcel's way, P -> T

  def describe(self) -> str:
    name = lambda z, end: ("T" if end else "P") if z < 0 else f"zone {z}"
    return "; ".join(f"{leg.skill} {name(leg.start, False)} -> {name(leg.goal, True)} "
                     f"(robot {leg.robot})" for leg in self.legs)


def parcel_way(layout: Layout) -> np.ndarray:
  """(n, 2) the parcel's way from P to T: the descent of T's field from P."""
  if layout.parcel_start is None or layout.target is None:
    raise NoRelay(f"{layout.source}: a relay needs a parcel start 'P' and a target 'T'")
  dist = F.distance_field(layout, layout.xy_to_cell(layout.target)[None], PARCEL_CLEARANCE)
  r, c = layout.xy_to_cell(layout.parcel_start)
  if dist[r, c] >= 0.5 * F.UNREACHABLE:
    raise NoRelay(f"{layout.source}: the parcel cannot reach 'T' from 'P' at its clearance")
  return F.descent_path(dist, layout, layout.parcel_start)


def zones_on(layout: Layout, path: np.ndarray) -> list[int]:
  """The handover zones the path passes through, in order (each once per visit)."""
  out = []
  for rc in layout.xy_to_cell(path):
    z = int(layout.handover_zone[tuple(rc)])
    if z >= 0 and (not out or out[-1] != z):
      out.append(z)
  return out


def zone_corridors(layout: Layout) -> dict[int, int]:
  """{zone: index of its corridor in `corridor_pieces`} for the zones at a corridor mouth with
  at least one other mouth (a dead end's zone leads nowhere, so the parcel passes it in a room)."""
  return {z: k for k, zs in enumerate(corridor_pieces(layout)) if len(zs) >= 2 for z in zs}


def corridor_floor(layout: Layout, za: int, zb: int) -> np.ndarray:
  """(H, W) bool: the corridor floor between zones ``za`` and ``zb`` (zone cells left out)."""
  zone = layout.handover_zone
  lab, _ = corridor_labels(layout)
  ids = set(np.unique(lab[zone == za])) & set(np.unique(lab[zone == zb])) - {0}
  return np.isin(lab, list(ids)) & (zone < 0)


def _reachable(layout: Layout, goal_rc, robots: dict, blocked) -> dict[int, float]:
  """{robot: free-space distance to ``goal_rc``} of the robots that can reach it (robot
  clearance), with the ``blocked`` cells as walls."""
  lay = layout if blocked is None else dataclasses.replace(layout, walls=layout.walls | blocked)
  d = F.grid_distance(lay, np.asarray(goal_rc)[None], ROBOT_CLEARANCE)
  out = {i: float(d[tuple(layout.xy_to_cell(xy))]) for i, xy in robots.items()}
  return {i: v for i, v in out.items() if np.isfinite(v)}


def derive_route(layout: Layout) -> Route:
  have = sorted(layout.robot_starts)
  if have and have != list(range(len(have))):  # the relay's scene has robots 0..max
    missing = sorted(set(range(have[-1] + 1)) - set(have))
    raise NoRelay(f"{layout.source}: the relay numbers its robots 0 to {len(have) - 1} without "
                  f"gaps; this map's are {', '.join(map(str, have))} (no robot "
                  f"{', '.join(map(str, missing))})")
  path = parcel_way(layout)
  zones = zones_on(layout, path)
  piece_of = zone_corridors(layout)
  pieces = []  # (skill, start, goal)
  here, i = START, 0
  while i < len(zones):
    z = zones[i]
    nxt = zones[i + 1] if i + 1 < len(zones) else None
    if nxt is not None and piece_of.get(z, -1) == piece_of.get(nxt, -2):
      if here != z:
        pieces.append((ROOM, here, z))
      pieces.append((CORRIDOR, z, nxt))
      here, i = nxt, i + 2
    else:  # a zone passed in a room (or a mouth with no exit on the way): not a handover
      i += 1
  pieces.append((ROOM, here, TARGET))
  floors = {(a, b): corridor_floor(layout, a, b) for skill, a, b in pieces if skill == CORRIDOR}
  legs, free = [], dict(layout.robot_starts)
  for j, (skill, start, goal) in enumerate(pieces):
    at = layout.xy_to_cell(layout.parcel_start if start == START else layout.zone_center(start))
    ahead = np.zeros_like(layout.walls)
    for s, a, b in pieces[j:]:
      if s == CORRIDOR:
        ahead |= floors[(a, b)]
    ok = _reachable(layout, at, free, ahead)
    if not ok and not legs:  # no robot on P's side: any that can reach P at all
      ok = _reachable(layout, at, free, None)
    if ok:
      pick = min(ok, key=lambda i: (ok[i], i))
      del free[pick]
    elif legs:  # no robot left to hand over to: the last leg's robot goes on with this one
      pick = legs[-1].robot
    else:
      raise NoRelay(f"{layout.source}: no robot can reach 'P'" if layout.robot_starts else
                    f"{layout.source}: the map has no robot start (digits 0-9)")
    legs.append(Leg(skill, start, goal, pick))
  return Route(legs=tuple(legs), zones=tuple(zones), path=path)
