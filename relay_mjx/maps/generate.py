"""Random maps: rooms with obstacles joined in a chain by corridors with 0-3 turns.

``generate(seed, **spec) -> Layout`` and ``generate_text(seed, **spec) -> str`` (the same map in
the text format of `relay_mjx.maps.layout`, so it can be saved, read with `load_map` and edited;
``generate(s) == load_map(generate_text(s))``). Deterministic in ``seed`` (one
``numpy.random.Generator`` per map). Every map passes `load_map`'s checks.

What a map holds (all sizes in cells; the cell is fixed at 0.1 m):

- ``num_rooms`` rectangular rooms, room ``i`` joined to room ``i + 1`` by corridor ``i`` (a
  chain). Rooms hold random rectangular obstacles, placed so that the parcel-free space of each
  room (cells at least 0.2 m from every wall) stays one connected piece, and never in front of a
  corridor mouth (an ``_APRON``-deep strip stays clear there, so a robot can get behind a parcel
  at a mouth).
- A corridor is a chain of straight legs ``corridor_width`` wide, turning 90 degrees
  ``corridor_turns`` times; ``corridor_length`` is its centre-line length from mouth to mouth.
- Bends are *widened*: the ``w x w`` bend square is grown by ``bend_pocket`` cells on all four
  sides into a ``(w + 2p)``-square chamber (1.0 m for a 6-wide corridor at the default
  ``p = 2``). In a plain 6-wide 90-degree bend a 0.3 m parcel pushed by a 0.08 m-radius robot
  gets stuck: the robot cannot get past the parcel (0.15 m gaps either side) to push it round the
  corner. In the chamber it can orbit the parcel (parcel radius 0.21 m + robot diameter 0.16 m <
  0.5 m) and push it on down the next leg. (``maps/maze.txt`` has pockets on the bends' outer
  sides instead; the chamber is the symmetric version of that.) The heuristic pusher gets round
  one, two and three such bends (maps/heldout/README.md), though with the envs' default
  ``field_clearance=0.2`` it often stalls in a 6-wide leg whose goal lies round a bend (a kink
  of the distance field there, not the bend; it passes them all at 0.15).
- Handover zones ``H`` at both mouths of every corridor: the corridor's first/last 3 cells,
  across its whole width, flush with the room (as in ``maps/corridor.txt``). Zone ids are those
  `load_map` gives (8-connected components numbered by their first cell in row-major order); the
  header comments name each corridor's two zones, room ``i``'s mouth first, and
  `corridor_zones` derives the same pairs from any layout.
- ``P`` in the first room, ``T`` in the last, robot start ``i`` in room ``i`` (so at most 10
  rooms), each with clearance to spare and apart from one another.

Different features (rooms, corridors, a corridor's non-consecutive legs) are kept at least
``_GAP`` wall cells apart. A spec that cannot be met (a corridor too short for its turns, rooms too
small for their corridors, a layout that does not fit after many tries) raises ``ValueError``.

CLI: ``python -m relay_mjx.maps.generate --out DIR --count N --seed S [--spec key=value ...]``
writes ``DIR/map_<seed>.txt`` for seeds ``S .. S+N-1``. Range values are ``lo,hi``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from typing import Sequence

import numpy as np
from scipy import ndimage

from relay_mjx.maps.layout import (CORRIDOR, DEFAULT_CELL, PARCEL_CLEARANCE, Layout, load_map,
                                   parse_map)

CELL = DEFAULT_CELL  # fixed: the sizes below are cells of 0.1 m
ZONE_DEPTH = 3  # cells of 'H' at each mouth, along the corridor
DEFAULT_SPEC = dict(
    num_rooms=2,  # int, or (lo, hi) inclusive
    room_size=(16, 30),  # side of a room, cells (height and width drawn separately)
    obstacles=(0, 3),  # obstacles per room (fewer where no more fit)
    obstacle_size=(2, 6),  # side of an obstacle, cells
    corridor_width=(6, 8),  # cells; >= 6
    corridor_turns=(0, 3),  # 90-degree turns per corridor
    corridor_length=(20, 80),  # centre-line length mouth to mouth, cells
    bend_pocket=2,  # cells the bend chamber extends beyond the corridor on each side
)
# Seeds reserved for held-out evaluation (maps/heldout/ uses 9001-9004): never train or tune on
# maps of these seeds; a training stream of generated maps must draw its seeds elsewhere.
HELDOUT_SEEDS = range(9000, 10000)
_RANGE_KEYS = ("num_rooms", "room_size", "obstacles", "obstacle_size", "corridor_width",
               "corridor_turns", "corridor_length")
MIN_WIDTH = 6
_GAP = 3  # wall cells between features that are not joined
_MARGIN = 2  # cells of room wall either side of a corridor mouth
_APRON = 8  # obstacle-free depth in front of a mouth, cells
_MIN_RUN = 3  # straight corridor cells between a zone and a chamber, or between two chambers
_TRIES_PER_CORRIDOR = 60
_TRIES_PER_MAP = 60
_DIRS = ((0, 1), (1, 0), (0, -1), (-1, 0))  # E S W N as (drow, dcol)


# ------------------------------------------------------------------------------------------
# spec
# ------------------------------------------------------------------------------------------


def _as_range(key, v):
  if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
    return int(v), int(v)
  try:
    lo, hi = (int(x) for x in v)
  except (TypeError, ValueError):
    raise ValueError(f"spec {key}: expected an int or a (lo, hi) pair of ints, got {v!r}") from None
  if lo > hi:
    raise ValueError(f"spec {key}: lo {lo} > hi {hi}")
  return lo, hi


def min_corridor_length(turns: int, width: int, bend_pocket: int = 2) -> int:
  """Shortest centre-line length (cells) of a corridor with ``turns`` turns and this width."""
  if turns == 0:
    return max(2 * ZONE_DEPTH + _MIN_RUN, width + 1)
  end = ZONE_DEPTH + _MIN_RUN + bend_pocket
  mid = 2 * bend_pocket + _MIN_RUN
  return 2 * end + (turns - 1) * mid + turns * width


def resolve_spec(**spec) -> dict:
  """The full spec (defaults filled in, ranges as (lo, hi)); raises ValueError if it is bad."""
  unknown = sorted(set(spec) - set(DEFAULT_SPEC))
  if unknown:
    raise ValueError(f"unknown generator spec key(s) {', '.join(map(repr, unknown))}; known: "
                     f"{', '.join(DEFAULT_SPEC)}")
  s = dict(DEFAULT_SPEC, **spec)
  for k in _RANGE_KEYS:
    s[k] = _as_range(k, s[k])
  s["bend_pocket"] = int(s["bend_pocket"])
  nr, rs, ob, os_, cw, ct, cl = (s[k] for k in _RANGE_KEYS)
  if nr[0] < 2 or nr[1] > 10:
    raise ValueError(f"spec num_rooms: 2..10 rooms (robot starts are digits 0-9), got {nr}")
  if cw[0] < MIN_WIDTH:
    raise ValueError(f"spec corridor_width: corridors are at least {MIN_WIDTH} cells wide "
                     f"(the parcel needs {PARCEL_CLEARANCE} m clearance), got {cw}")
  if ct[0] < 0:
    raise ValueError(f"spec corridor_turns: must be >= 0, got {ct}")
  if s["bend_pocket"] < 0:
    raise ValueError(f"spec bend_pocket: must be >= 0, got {s['bend_pocket']}")
  if ob[0] < 0 or os_[0] < 1:
    raise ValueError(f"spec obstacles / obstacle_size: need >= 0 obstacles of >= 1 cell, got "
                     f"{ob} / {os_}")
  need_room = cw[1] + 2 * _MARGIN
  if rs[0] < max(need_room, 8):
    raise ValueError(f"spec room_size: rooms must be at least {max(need_room, 8)} cells a side "
                     f"to hold a {cw[1]}-wide corridor mouth, got {rs}")
  need = min_corridor_length(ct[1], cw[1], s["bend_pocket"])
  if cl[1] < need:
    raise ValueError(f"spec corridor_length: a corridor with {ct[1]} turns at width {cw[1]} "
                     f"needs at least {need} cells, but corridor_length is {cl}")
  return s


# ------------------------------------------------------------------------------------------
# rectangles (r0, c0, r1, c1), half-open, in unbounded grid coordinates
# ------------------------------------------------------------------------------------------


def _apart(a, b, gap):
  """True if at least ``gap`` cells lie between rectangles a and b (Chebyshev)."""
  rows = max(b[0] - a[2], a[0] - b[2])
  cols = max(b[1] - a[3], a[1] - b[3])
  return max(rows, cols) >= gap


def _grow(a, p):
  return (a[0] - p, a[1] - p, a[2] + p, a[3] + p)


def _strip(front, d, length, cross_lo, w):
  """Cells ``front .. front+(length-1)*sign`` along direction d, ``cross_lo .. +w`` across."""
  along = 1 if d[1] else 0
  sign = d[along]
  a0, a1 = (front, front + length) if sign > 0 else (front - length + 1, front + 1)
  if along == 1:
    return (cross_lo, a0, cross_lo + w, a1)
  return (a0, cross_lo, a1, cross_lo + w)


def _room_side(room, d):
  """(front, cross range) of room's side facing direction d: first cell outside, along d."""
  r0, c0, r1, c1 = room
  if d == (0, 1):
    return c1, (r0, r1)
  if d == (0, -1):
    return c0 - 1, (r0, r1)
  if d == (1, 0):
    return r1, (c0, c1)
  return r0 - 1, (c0, c1)


class _Plan:
  """Rectangles of a map under construction, with the pairs allowed to touch."""

  def __init__(self):
    self.rooms: list[tuple] = []
    self.pieces: list[tuple] = []  # (rect, corridor index, sequence index)
    self.corridors: list[dict] = []

  def fits(self, rect, allow_room=(), check=()):
    """``rect`` is ``_GAP`` cells off every room (but ``allow_room``), every placed corridor
    piece and every rectangle of ``check``."""
    for i, r in enumerate(self.rooms):
      if i not in allow_room and not _apart(rect, r, _GAP):
        return False
    return all(_apart(rect, r, _GAP) for r in [q for q, _, _ in self.pieces] + list(check))


def _rint(rng, lo_hi):
  lo, hi = lo_hi
  return int(rng.integers(lo, hi + 1))


def _try_corridor(rng, plan: _Plan, s: dict, i: int):
  """Tries once to add corridor i from room i and room i + 1 at its end. True on success."""
  room = plan.rooms[i]
  w = _rint(rng, s["corridor_width"])
  turns = _rint(rng, s["corridor_turns"])
  p = s["bend_pocket"]
  lo, hi = s["corridor_length"]
  need = min_corridor_length(turns, w, p)
  length = int(rng.integers(max(lo, need), hi + 1))
  # leg lengths: minimums plus a random share of the slack
  if turns == 0:
    mins = [need]
  else:
    end, mid = ZONE_DEPTH + _MIN_RUN + p, 2 * p + _MIN_RUN
    mins = [end] + [mid] * (turns - 1) + [end]
  slack = length - turns * w - sum(mins)
  legs = [m + int(x) for m, x in zip(mins, rng.multinomial(slack, [1 / len(mins)] * len(mins)))]
  d = _DIRS[int(rng.integers(4))]
  front, (x0, x1) = _room_side(room, d)
  if x1 - x0 < w + 2 * _MARGIN:
    return False
  cross_lo = int(rng.integers(x0 + _MARGIN, x1 - _MARGIN - w + 1))
  new = []  # (rect, seq)
  chambers = []
  dirs = [d]
  zone_a = _strip(front, d, ZONE_DEPTH, cross_lo, w)
  for j, L in enumerate(legs):
    leg = _strip(front, d, L, cross_lo, w)
    seq = 2 * j
    # a piece may touch the two before it (its chamber / leg and the leg / chamber before)
    if not plan.fits(leg, allow_room=(i,) if j == 0 else (),
                     check=[r for r, k in new if k < seq - 2]):
      return False
    new.append((leg, seq))
    along = 1 if d[1] else 0
    sign = d[along]
    if j == len(legs) - 1:
      end_front = front + L * sign
      zone_b = _strip(front + (L - ZONE_DEPTH) * sign, d, ZONE_DEPTH, cross_lo, w)
      break
    bend = _strip(front + L * sign, d, w, cross_lo, w)
    chamber = _grow(bend, p)
    if not plan.fits(chamber, check=[r for r, k in new if k < seq - 1]):
      return False
    new.append((chamber, seq + 1))
    chambers.append(chamber)
    turn = 1 if rng.random() < 0.5 else -1
    nd = (d[1] * turn, -d[0] * turn)
    # the bend square's extent along d is the next leg's cross range
    b_lo = bend[1] if along == 1 else bend[0]
    n_along = 1 if nd[1] else 0
    front = cross_lo + w if nd[n_along] > 0 else cross_lo - 1
    cross_lo = b_lo
    d = nd
    dirs.append(d)
  # the next room, entered through its side facing back along d
  hh, ww = _rint(rng, s["room_size"]), _rint(rng, s["room_size"])
  along = 1 if d[1] else 0
  size_along, size_cross = (ww, hh) if along == 1 else (hh, ww)
  if size_cross < w + 2 * _MARGIN:
    return False
  a0 = end_front if d[along] > 0 else end_front - size_along + 1
  c_lo = int(rng.integers(cross_lo + w + _MARGIN - size_cross, cross_lo - _MARGIN + 1))
  nroom = ((c_lo, a0, c_lo + size_cross, a0 + size_along) if along == 1
           else (a0, c_lo, a0 + size_along, c_lo + size_cross))
  last_seq = 2 * (len(legs) - 1)
  if not plan.fits(nroom, check=[r for r, k in new if k != last_seq]):  # touches its last leg
    return False
  plan.rooms.append(nroom)
  plan.pieces += [(r, i, k) for r, k in new]
  plan.corridors.append(dict(width=w, turns=turns, length=length, legs=legs, zones=(zone_a, zone_b),
                             dirs=["ESWN"[_DIRS.index(x)] for x in dirs], chambers=chambers,
                             rooms=(i, i + 1)))
  return True


def _apron(c, which):
  """Obstacle-free rectangle in front of mouth ``which`` (0: start, 1: end) of corridor c."""
  zone = c["zones"][which]
  d = _DIRS["ESWN".index(c["dirs"][0 if which == 0 else -1])]
  if which == 0:
    d = (-d[0], -d[1])  # into room a, against the first leg's direction
  along = 1 if d[1] else 0
  if d[along] > 0:
    front = zone[3] if along == 1 else zone[2]
  else:
    front = (zone[1] if along == 1 else zone[0]) - 1
  cross_lo = zone[0] if along == 1 else zone[1]
  return _strip(front, d, _APRON, cross_lo - _MARGIN, c["width"] + 2 * _MARGIN)


def _room_clear_ok(room, obstacles, need):
  """The room's cells with >= need metres clearance (room walls + obstacles) are one piece."""
  r0, c0, r1, c1 = room
  free = np.zeros((r1 - r0 + 2, c1 - c0 + 2), bool)
  free[1:-1, 1:-1] = True
  for o in obstacles:
    free[o[0] - r0 + 1:o[2] - r0 + 1, o[1] - c0 + 1:o[3] - c0 + 1] = False
  d = ndimage.distance_transform_edt(free) * CELL - 0.5 * CELL
  ok = free & (d >= need - 1e-9)
  _, n = ndimage.label(ok)
  return n == 1


def _overlap(a, b):
  return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _place_obstacles(rng, plan: _Plan, s: dict):
  aprons = {i: [] for i in range(len(plan.rooms))}
  for c in plan.corridors:
    aprons[c["rooms"][0]].append(_apron(c, 0))
    aprons[c["rooms"][1]].append(_apron(c, 1))
  out = {}
  for i, room in enumerate(plan.rooms):
    want = _rint(rng, s["obstacles"])
    mine = []
    for _ in range(want):
      for _try in range(30):
        oh, ow = _rint(rng, s["obstacle_size"]), _rint(rng, s["obstacle_size"])
        if oh >= room[2] - room[0] or ow >= room[3] - room[1]:
          continue
        r = int(rng.integers(room[0], room[2] - oh + 1))
        c = int(rng.integers(room[1], room[3] - ow + 1))
        ob = (r, c, r + oh, c + ow)
        if any(_overlap(_grow(ob, 1), a) for a in aprons[i]):
          continue
        if any(_overlap(_grow(ob, 1), o) for o in mine):
          continue
        if not _room_clear_ok(room, mine + [ob], PARCEL_CLEARANCE):
          continue
        mine.append(ob)
        break
    out[i] = mine
  return out, aprons


def _pick(rng, cells: np.ndarray, away=(), min_dist=0.0):
  """A random (row, col) from ``cells`` (n, 2) at least ``min_dist`` cells from each of ``away``."""
  ok = np.ones(len(cells), bool)
  for a in away:
    ok &= np.hypot(*(cells - np.asarray(a)).T) >= min_dist
  cand = cells[ok]
  if not len(cand):
    return None
  return tuple(int(v) for v in cand[int(rng.integers(len(cand)))])


def _build(rng, s):
  nrooms = _rint(rng, s["num_rooms"])
  plan = _Plan()
  plan.rooms.append((0, 0, _rint(rng, s["room_size"]), _rint(rng, s["room_size"])))
  for i in range(nrooms - 1):
    for _ in range(_TRIES_PER_CORRIDOR):
      if _try_corridor(rng, plan, s, i):
        break
    else:
      return None
  obstacles, aprons = _place_obstacles(rng, plan, s)
  # raster: bounding box of everything plus one wall cell all round
  rects = plan.rooms + [r for r, _, _ in plan.pieces]
  r_min = min(r[0] for r in rects) - 1
  c_min = min(r[1] for r in rects) - 1
  r_max = max(r[2] for r in rects) + 1
  c_max = max(r[3] for r in rects) + 1
  chars = np.full((r_max - r_min, c_max - c_min), "#", dtype="<U1")

  def fill(rect, ch):
    chars[rect[0] - r_min:rect[2] - r_min, rect[1] - c_min:rect[3] - c_min] = ch

  for r, _, _ in plan.pieces:
    fill(r, ":")
  for r in plan.rooms:
    fill(r, ".")
  for obs in obstacles.values():
    for o in obs:
      fill(o, "#")
  for c in plan.corridors:
    for z in c["zones"]:
      fill(z, "H")
  # marks: clearance of the marks-free grid
  bare = parse_map("\n".join("".join(row) for row in chars), check_reachable=False)
  clear = bare.clearance()

  def room_cells(i, need, aprons_too=False):
    room = plan.rooms[i]
    m = np.zeros(chars.shape, bool)
    m[room[0] - r_min:room[2] - r_min, room[1] - c_min:room[3] - c_min] = True
    for a in ([] if aprons_too else aprons[i]):  # marks stay out of the way of a mouth
      r0, c0, r1, c1 = (max(v, 0) for v in (a[0] - r_min, a[1] - c_min, a[2] - r_min, a[3] - c_min))
      m[r0:r1, c0:c1] = False
    return np.argwhere(m & (chars == ".") & (clear >= need - 1e-9))

  def pick(i, need, away=(), min_dist=0.0):
    # in front of a mouth only where a small room has no other place
    rc = _pick(rng, room_cells(i, need), away, min_dist)
    return rc if rc is not None else _pick(rng, room_cells(i, need, True), away, min_dist)

  marks = {}
  p = pick(0, 0.3)
  t = pick(nrooms - 1, 0.3)
  if p is None or t is None:
    return None
  marks[p], marks[t] = "P", "T"
  for i in range(nrooms):
    rc = pick(i, 0.2, away=[p, t], min_dist=5.0)
    if rc is None:
      return None
    marks[rc] = str(i)
  for rc, ch in marks.items():
    chars[rc] = ch
  return plan, chars, (r_min, c_min), obstacles


def _header(seed, s, plan, layout, origin):
  r_min, c_min = origin
  lines = [f"; generated by relay_mjx.maps.generate, seed {seed}",
           "; spec " + json.dumps({k: (list(v) if isinstance(v, tuple) else v)
                                    for k, v in s.items()}, sort_keys=True),
           f"; {len(plan.rooms)} rooms, chained by {len(plan.corridors)} corridor(s); "
           "bends are widened into chambers"]
  pairs = []
  for j, c in enumerate(plan.corridors):
    za, zb = (int(layout.handover_zone[z[0] - r_min, z[1] - c_min]) for z in c["zones"])
    pairs.append((za, zb))
    lines.append(f"; corridor {j}: zone {za} (room {c['rooms'][0]}) -> zone {zb} "
                 f"(room {c['rooms'][1]}), width {c['width']}, turns {c['turns']}, length "
                 f"{c['length']} cells ({c['length'] * CELL:.1f} m), legs {c['dirs']}")
  lines.append("; corridors: " + " ".join(f"{a}>{b}" for a, b in pairs))
  return lines


def generate_text(seed: int, **spec) -> str:
  """The map of ``seed`` in the text format, with header comments describing it."""
  s = resolve_spec(**spec)
  rng = np.random.default_rng(seed)
  for _ in range(_TRIES_PER_MAP):
    built = _build(rng, s)
    if built is not None:
      break
  else:
    raise ValueError(f"could not lay out a map for seed {seed} with spec {s} in "
                     f"{_TRIES_PER_MAP} tries (too many rooms or corridors too long to fit?)")
  plan, chars, origin, _ = built
  grid = "\n".join("".join(row) for row in chars) + "\n"
  layout = parse_map(grid, source=f"<generated seed {seed}>")  # every check load_map makes
  return "\n".join(_header(seed, s, plan, layout, origin)) + "\n" + grid


def generate(seed: int, **spec) -> Layout:
  """The map of ``seed`` as a `Layout` (``load_map(generate_text(seed, **spec))``)."""
  return load_map(generate_text(seed, **spec))


# ------------------------------------------------------------------------------------------
# corridors of any map
# ------------------------------------------------------------------------------------------


def _as_layout(layout_or_text) -> Layout:
  return layout_or_text if isinstance(layout_or_text, Layout) else load_map(layout_or_text)


def corridor_pieces(layout_or_text) -> list[tuple[int, ...]]:
  """The zones of every corridor of a map, one sorted tuple per corridor, any number of them.

  A corridor is a 4-connected piece of corridor floor plus the handover-zone cells on it; its
  zones are its mouths (two for a corridor between two rooms, three or more at a junction, one
  for a dead end). Pieces of zone cells standing in a room alone are not corridors.
  """
  return [zs for _, zs in _corridor_pieces(_as_layout(layout_or_text))]


def corridor_labels(lay: Layout) -> tuple[np.ndarray, int]:
  """`ndimage.label` of the corridor floor and the zone cells (4-connected): (labels, count). A
  piece holding corridor floor is a corridor; one of zone cells alone stands in a room."""
  return ndimage.label(~lay.walls & ((lay.region == CORRIDOR) | (lay.handover_zone >= 0)))


def _corridor_pieces(lay: Layout) -> list[tuple[tuple[int, int], tuple[int, ...]]]:
  """[((row, col) of a corridor's first cell, its sorted zones)], in reading order."""
  zone = lay.handover_zone
  lab, n = corridor_labels(lay)
  out = []
  for k in range(1, n + 1):
    piece = lab == k
    if (piece & (lay.region == CORRIDOR)).any():
      r, c = np.argwhere(piece)[0]
      out.append(((int(r), int(c)), tuple(sorted(int(z) for z in np.unique(zone[piece])
                                                 if z >= 0))))
  return sorted(out)


def corridor_zones(layout_or_text, strict: bool = True) -> list[tuple[int, int]]:
  """The corridors of a map as ``(zone_a, zone_b)`` pairs of the handover zones at their mouths.

  Derived from the layout alone (any map, generated or not), from `corridor_pieces`. Where the
  map has a ``P``, ``zone_a`` is the mouth nearer to it along the parcel's shortest path (the
  one a parcel from ``P`` reaches first) and the list is in that order; otherwise pairs are
  ascending. A corridor holding other than two zones (a junction, a dead end) raises
  ``ValueError`` (``strict``) or is left out; the relay's route handles such corridors itself
  (`relay_mjx.relay.route`).
  """
  lay = _as_layout(layout_or_text)
  zone = lay.handover_zone
  dist = None
  if lay.parcel_start is not None and lay.num_zones:
    from relay_mjx.maps import fields  # local import: fields imports layout

    dist = fields.grid_distance(lay, lay.xy_to_cell(lay.parcel_start)[None], PARCEL_CLEARANCE)
  out = []
  for (r, c), zs in _corridor_pieces(lay):
    if len(zs) != 2:
      if strict:
        raise ValueError(f"{lay.source}: the corridor at row {r} col {c} holds zones "
                         f"{list(zs)}, not two (use strict=False to leave it out)")
      continue
    zs = list(zs)
    key = (0.0,)
    if dist is not None:
      da, db = (float(np.min(dist[zone == z])) for z in zs)
      if db < da:
        zs = zs[::-1]
      key = (min(da, db),)
    out.append((key, (zs[0], zs[1])))
  if dist is None:
    return sorted(p for _, p in out)
  return [p for _, p in sorted(out)]


_CORRIDOR_LINE = re.compile(r"^\s*;\s*corridors:\s*(.*)$")


def corridors_in_comment(text: str) -> list[tuple[int, int]] | None:
  """The ``; corridors: a>b ...`` header line of a generated map's text, or None if absent."""
  if _is_path(text):
    with open(text, encoding="utf-8") as f:
      text = f.read()
  for line in text.split("\n"):
    m = _CORRIDOR_LINE.match(line)
    if m:
      return [tuple(int(v) for v in tok.split(">")) for tok in m.group(1).split()]
  return None


def _is_path(s) -> bool:
  return isinstance(s, os.PathLike) or ("\n" not in s and os.path.exists(s))


# ------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------


def _parse_spec(items: Sequence[str]) -> dict:
  spec = {}
  for it in items:
    if "=" not in it:
      raise SystemExit(f"--spec {it!r}: expected key=value")
    k, v = it.split("=", 1)
    try:
      vals = [int(x) for x in v.split(",")]
    except ValueError:
      raise SystemExit(f"--spec {it!r}: values are ints or lo,hi") from None
    spec[k.strip()] = vals[0] if len(vals) == 1 else tuple(vals)
  return spec


def main(argv=None) -> int:
  ap = argparse.ArgumentParser(prog="python -m relay_mjx.maps.generate",
                               description="Write N generated maps (map_<seed>.txt) to a folder.")
  ap.add_argument("--out", required=True, help="output folder (created if missing)")
  ap.add_argument("--count", type=int, default=1, help="number of maps")
  ap.add_argument("--seed", type=int, default=0, help="first seed; maps use seed .. seed+count-1")
  ap.add_argument("--spec", nargs="*", default=[], metavar="KEY=VALUE",
                  help=f"generator spec (keys: {', '.join(DEFAULT_SPEC)}); ranges as lo,hi")
  args = ap.parse_args(argv)
  spec = _parse_spec(args.spec)
  try:
    resolve_spec(**spec)
  except ValueError as e:
    ap.error(str(e))
  os.makedirs(args.out, exist_ok=True)
  for seed in range(args.seed, args.seed + args.count):
    text = generate_text(seed, **spec)
    path = os.path.join(args.out, f"map_{seed}.txt")
    with open(path, "w", encoding="utf-8") as f:
      f.write(text)
    print(f"{path}: corridors {corridors_in_comment(text)}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
