"""The map text format and the `Layout` it parses into.

Format (fixed by DESIGN.md; held-out maps rely on it exactly):

- One character per grid cell; rows top to bottom (row 0 is the largest y), columns left to right.
- ``#`` wall, ``.`` room floor, ``:`` corridor floor, ``P`` parcel start, ``T`` target, ``H``
  handover-zone cell, ``0``-``9`` robot start of robot i. ``P``, ``T``, ``H`` and digits stand on
  floor: their region (room or corridor) is that of the floor cells around them.
- Lines starting with ``;`` are comments. An optional first non-comment line ``cell <metres>``
  sets the cell size (default 0.1). Short rows are padded with walls; everything outside the grid
  is wall.
- Any other character, a map with no floor, two ``P``/``T``, a start inside or too close to a
  wall, or a target unreachable from the parcel start is rejected with a `MapError` naming the
  line and column.

World frame: the grid's lower-left corner is the origin, x grows with the column and y with
decreasing row, so the centre of cell (row r, column c) is ``((c + .5) * cell, (H - r - .5) * cell)``.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Mapping

import numpy as np
from scipy import ndimage

WALL, ROOM, CORRIDOR = 0, 1, 2
REGION_NAMES = {ROOM: "room", CORRIDOR: "corridor"}
DEFAULT_CELL = 0.1
# Minimum distance (metres) from a start cell's centre to the nearest wall cell's boundary. They
# match the default scene (parcel half-size 0.15 m, robot radius 0.08 m): a parcel whose centre is
# closer than this to a wall cannot sit there at every yaw.
PARCEL_CLEARANCE = 0.2
ROBOT_CLEARANCE = 0.1
_FLOOR_CHARS = {".": ROOM, ":": CORRIDOR}
_MARK_CHARS = set("PTH0123456789")


class MapError(ValueError):
  """A malformed map. The message names the line and column (1-based) of the offending cell."""

  def __init__(self, msg: str, line: int | None = None, col: int | None = None,
               source: str = "<map>"):
    where = source
    if line is not None:
      where += f":{line}" + (f":{col}" if col is not None else "")
    super().__init__(f"{where}: {msg}")
    self.line, self.col = line, col


@dataclasses.dataclass(frozen=True)
class Layout:
  """A parsed map. Plain numpy: everything here is precomputed once per map."""

  walls: np.ndarray  # (H, W) bool, True on wall cells
  region: np.ndarray  # (H, W) int8: WALL, ROOM or CORRIDOR (marks take their neighbours' region)
  chars: np.ndarray  # (H, W) '<U1', the characters as written (padding is '#')
  cell: float  # cell size in metres
  parcel_start: np.ndarray | None  # (2,) xy of 'P', or None
  target: np.ndarray | None  # (2,) xy of 'T', or None
  handover_cells: np.ndarray  # (N, 2) int (row, col) of every 'H' cell
  handover_zone: np.ndarray  # (H, W) int16: zone id (0..Z-1) on 'H' cells, -1 elsewhere
  robot_starts: Mapping[int, np.ndarray]  # robot index -> (2,) xy
  line_of_row: np.ndarray  # (H,) int, 1-based source line of each row (for error messages)
  source: str = "<map>"

  @property
  def shape(self) -> tuple[int, int]:
    return self.walls.shape

  @property
  def size(self) -> np.ndarray:
    """(2,) world extent (width, height) in metres."""
    h, w = self.walls.shape
    return np.array([w * self.cell, h * self.cell])

  @property
  def num_zones(self) -> int:
    return int(self.handover_zone.max()) + 1 if self.handover_zone.size else 0

  def cell_center(self, rc) -> np.ndarray:
    """World xy of cell centres; ``rc`` is (..., 2) (row, col)."""
    rc = np.asarray(rc, dtype=np.float64)
    h = self.walls.shape[0]
    return np.stack([(rc[..., 1] + 0.5) * self.cell, (h - rc[..., 0] - 0.5) * self.cell], -1)

  def xy_to_cell(self, xy) -> np.ndarray:
    """(row, col) int of the cell holding world point(s) ``xy`` (..., 2)."""
    xy = np.asarray(xy, dtype=np.float64)
    h = self.walls.shape[0]
    col = np.floor(xy[..., 0] / self.cell).astype(int)
    row = (h - 1 - np.floor(xy[..., 1] / self.cell)).astype(int)
    return np.stack([row, col], -1)

  def zone_cells(self, zone: int) -> np.ndarray:
    """(n, 2) (row, col) of the cells of handover zone ``zone``."""
    if not 0 <= zone < self.num_zones:
      raise ValueError(f"{self.source}: no handover zone {zone} (the map has {self.num_zones})")
    return np.argwhere(self.handover_zone == zone)

  def zone_center(self, zone: int) -> np.ndarray:
    return self.cell_center(self.zone_cells(zone)).mean(0)

  def clearance(self) -> np.ndarray:
    """(H, W) distance (metres) from each cell centre to the nearest wall cell's boundary.

    Everything outside the grid is wall, so the grid is padded by one wall cell first.
    """
    padded = np.pad(~self.walls, 1, constant_values=False)
    # distance between cell centres, minus half a cell to reach the wall cell's boundary
    d = ndimage.distance_transform_edt(padded)[1:-1, 1:-1] * self.cell - 0.5 * self.cell
    return np.where(self.walls, 0.0, d)

  def free_cells(self, clearance: float, region: int | None = None) -> np.ndarray:
    """(n, 2) (row, col) of cells whose clearance is >= ``clearance`` (optionally in ``region``)."""
    # ~walls: clearance() is 0 on walls, which must not count as free for a clearance of 0
    ok = ~self.walls & (self.clearance() >= clearance - 1e-9)
    if region is not None:
      ok &= self.region == region
    return np.argwhere(ok)

  def padded(self, height: int, width: int) -> "Layout":
    """The same map on a ``height`` x ``width`` grid: wall rows added at the top and wall
    columns at the right, so every world point keeps its place (the origin is the lower-left
    corner). Maps of different sizes padded to one grid share array shapes (a map batch)."""
    h, w = self.shape
    if height < h or width < w:
      raise ValueError(f"{self.source}: cannot pad a {h}x{w} map to {height}x{width}")
    if (height, width) == (h, w):
      return self
    pad = ((height - h, 0), (0, width - w))
    return dataclasses.replace(
        self, walls=np.pad(self.walls, pad, constant_values=True),
        region=np.pad(self.region, pad, constant_values=WALL),
        chars=np.pad(self.chars, pad, constant_values="#"),
        handover_cells=self.handover_cells + np.array([height - h, 0]),
        handover_zone=np.pad(self.handover_zone, pad, constant_values=-1),
        line_of_row=np.pad(self.line_of_row, (height - h, 0), constant_values=0))

  def to_text(self) -> str:
    """The map in the text format (round-trips through `parse_map` to the same grid)."""
    lines = [f"cell {self.cell!r}"] if self.cell != DEFAULT_CELL else []
    lines += ["".join(row) for row in self.chars]
    return "\n".join(lines) + "\n"


def _is_path_like(s: str) -> bool:
  return "\n" not in s and (s.endswith(".txt") or os.path.sep in s or os.path.exists(s))


def load_map(path_or_text: str | os.PathLike, **kw) -> Layout:
  """Loads a map from a file path, a shipped map name (``"maze"``) or the map text itself."""
  s = os.fspath(path_or_text)
  # an os.PathLike (pathlib.Path) is always a path, never map text: a missing one must give
  # FileNotFoundError, not a parse of its name
  if isinstance(path_or_text, os.PathLike) or _is_path_like(s):
    if not os.path.exists(s):
      shipped = os.path.join(shipped_maps_dir(), s if s.endswith(".txt") else s + ".txt")
      if os.path.exists(shipped):
        s = shipped
      else:
        raise FileNotFoundError(f"no map file {s!r} (shipped maps: {', '.join(shipped_maps())})")
    with open(s, encoding="utf-8") as f:
      return parse_map(f.read(), source=s, **kw)
  shipped = os.path.join(shipped_maps_dir(), s + ".txt")
  if "\n" not in s and os.path.exists(shipped):
    with open(shipped, encoding="utf-8") as f:
      return parse_map(f.read(), source=shipped, **kw)
  return parse_map(s, **kw)


def shipped_maps_dir() -> str:
  """The shipped maps' folder: the repository's ``maps/``, or the installed package's copy."""
  from relay_mjx.shipped import shipped_dir
  return shipped_dir("maps")


def shipped_maps() -> list[str]:
  return sorted(f[:-4] for f in os.listdir(shipped_maps_dir()) if f.endswith(".txt"))


def parse_map(text: str, source: str = "<map>", parcel_clearance: float = PARCEL_CLEARANCE,
              robot_clearance: float = ROBOT_CLEARANCE, check_reachable: bool = True) -> Layout:
  """Parses the map text format into a `Layout`, or raises `MapError` naming line and column."""
  cell = DEFAULT_CELL
  rows: list[str] = []
  line_no: list[int] = []
  seen_content = False
  # split on "\n" only: str.splitlines() also breaks at \f, \v, \x1c-\x1e, \u2028..., which
  # would silently cut a row in two (and shift line numbers) instead of rejecting the character.
  for i, raw in enumerate(text.split("\n"), start=1):
    line = raw.rstrip("\r").rstrip(" \t\r")
    if line.lstrip().startswith(";"):
      continue
    if not seen_content and not line:
      continue  # leading blank lines
    if not seen_content and line.split(maxsplit=1)[:1] == ["cell"]:
      parts = line.split()
      try:
        if len(parts) != 2:
          raise ValueError
        cell = float(parts[1])
      except ValueError:
        raise MapError(f"bad cell line {line!r}: expected 'cell <metres>'", i, 1, source) from None
      if not np.isfinite(cell) or cell <= 0:
        # the column of the value itself (not a fixed 6: there may be extra spaces)
        col = line.index(parts[1], line.index("cell") + 4) + 1
        raise MapError(f"cell size must be a positive number of metres, got {parts[1]}", i, col,
                       source)
      seen_content = True
      continue
    seen_content = True
    rows.append(line)
    line_no.append(i)
  while rows and not rows[-1]:
    rows.pop()
    line_no.pop()
  if not rows:
    raise MapError("the map has no grid rows", None, None, source)
  h, w = len(rows), max(len(r) for r in rows)
  chars = np.full((h, w), "#", dtype="<U1")
  for r, (line, ln) in enumerate(zip(rows, line_no)):
    for c, ch in enumerate(line):
      if ch == " ":
        ch = "#"  # blank space inside a row is outside the building: wall
      if ch != "#" and ch not in _FLOOR_CHARS and ch not in _MARK_CHARS:
        raise MapError(f"unknown character {ch!r} (allowed: # . : P T H 0-9)", ln, c + 1, source)
      chars[r, c] = ch
  return _build(chars, cell, np.asarray(line_no), source, parcel_clearance, robot_clearance,
                check_reachable)


def _region_of_marks(chars: np.ndarray, line_no: np.ndarray, source: str) -> np.ndarray:
  """Region of each cell; marks take the majority region of the floor cells around them."""
  h, w = chars.shape
  region = np.zeros((h, w), np.int8)
  for ch, reg in _FLOOR_CHARS.items():
    region[chars == ch] = reg
  marks = np.argwhere(np.isin(chars, list(_MARK_CHARS)))
  # Marks next to marks (an H zone, say) may see no floor in their first ring: grow outwards.
  pending = {tuple(rc) for rc in marks}
  for radius in range(1, max(h, w)):
    if not pending:
      break
    resolved = {}
    for r, c in pending:
      win = region[max(r - radius, 0):r + radius + 1, max(c - radius, 0):c + radius + 1]
      n_room, n_corr = int((win == ROOM).sum()), int((win == CORRIDOR).sum())
      if n_room or n_corr:
        resolved[(r, c)] = CORRIDOR if n_corr > n_room else ROOM
    for rc, reg in resolved.items():
      region[rc] = reg
    pending -= set(resolved)
  if pending:
    r, c = sorted(pending)[0]
    raise MapError(f"mark {chars[r, c]!r} has no floor around it", int(line_no[r]), c + 1, source)
  return region


def _build(chars, cell, line_no, source, parcel_clearance, robot_clearance, check_reachable):
  walls = chars == "#"
  if walls.all():
    # name the first grid cell: every MapError names a line and column
    raise MapError("the map has no floor cells", int(line_no[0]), 1, source)
  region = _region_of_marks(chars, line_no, source)

  def where(ch):
    return [tuple(int(v) for v in rc) for rc in np.argwhere(chars == ch)]

  def at(rc):
    return int(line_no[rc[0]]), rc[1] + 1

  singles = {}
  for ch, name in (("P", "parcel start"), ("T", "target")):
    cells = where(ch)
    if len(cells) > 1:
      raise MapError(f"two {name}s {ch!r} (first at line {at(cells[0])[0]} column "
                     f"{at(cells[0])[1]})", *at(cells[1]), source)
    singles[ch] = cells[0] if cells else None

  robots = {}
  for d in "0123456789":
    cells = where(d)
    if len(cells) > 1:
      raise MapError(f"two starts of robot {d}", *at(cells[1]), source)
    if cells:
      robots[int(d)] = cells[0]

  hz = np.full(chars.shape, -1, np.int16)
  hmask = chars == "H"
  if hmask.any():
    lab, n = ndimage.label(hmask, structure=np.ones((3, 3)))
    hz = (lab - 1).astype(np.int16)  # zones ordered by their first cell in row-major order

  layout = Layout(
      walls=walls, region=region, chars=chars, cell=float(cell),
      parcel_start=None, target=None, handover_cells=np.argwhere(hmask), handover_zone=hz,
      robot_starts={}, line_of_row=line_no, source=source)
  clear = layout.clearance()

  def check_clear(rc, need, what):
    if clear[rc] < need - 1e-9:
      raise MapError(f"{what} is too close to a wall ({clear[rc]:.3f} m from it, needs "
                     f"{need:.3f} m)", *at(rc), source)

  if singles["P"] is not None:
    check_clear(singles["P"], parcel_clearance, "parcel start 'P'")
  if singles["T"] is not None:
    check_clear(singles["T"], parcel_clearance, "target 'T'")
  for i, rc in robots.items():
    check_clear(rc, robot_clearance, f"start of robot {i}")

  layout = dataclasses.replace(
      layout,
      parcel_start=None if singles["P"] is None else layout.cell_center(singles["P"]),
      target=None if singles["T"] is None else layout.cell_center(singles["T"]),
      robot_starts={i: layout.cell_center(rc) for i, rc in sorted(robots.items())})

  if check_reachable and singles["P"] is not None and singles["T"] is not None:
    from relay_mjx.maps import fields  # local import: fields depends on this module

    d = fields.grid_distance(layout, goal_cells=np.array([singles["T"]]),
                             clearance=parcel_clearance)
    if not np.isfinite(d[singles["P"]]):
      raise MapError("target 'T' is unreachable from the parcel start 'P' for a parcel needing "
                     f"{parcel_clearance} m of clearance", *at(singles["T"]), source)
  return layout
