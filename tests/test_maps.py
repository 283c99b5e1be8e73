"""Map text format, wall boxes and distance fields (relay_mjx.maps), checked against independent
re-implementations written here with plain python loops / scipy."""

from __future__ import annotations

import math
import os
import pathlib
import re
from collections import deque

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

import relay_mjx
from relay_mjx import MapError, load_map
from relay_mjx.maps import boxes, fields, layout
from relay_mjx.maps.layout import CORRIDOR, DEFAULT_CELL, ROOM, WALL, parse_map

SHIPPED = ["corridor", "maze", "room"]


def _error(text: str, **kw) -> MapError:
  with pytest.raises(MapError) as info:
    parse_map(text, **kw)
  return info.value


def _assert_at(e: MapError, line: int, col: int):
  """The error carries, and its message names, the 1-based line and column."""
  assert (e.line, e.col) == (line, col), str(e)
  assert f":{line}:{col}:" in str(e), str(e)


# A small valid map: P and T need 2 cells of clearance (PARCEL_CLEARANCE = 0.2 m at 0.1 m cells).
SMALL = """\
###########
#.........#
#.........#
#..P...T..#
#.........#
#.........#
###########
"""


# --------------------------------------------------------------------------------------------
# Parser: the characters
# --------------------------------------------------------------------------------------------


def test_mapError_is_value_error_and_exported():
  assert issubclass(relay_mjx.MapError, ValueError)
  assert relay_mjx.MapError is layout.MapError


def test_characters_walls_and_regions():
  text = """\
##############
#......:::::0#
#......:::::.#
#..P...:::T::#
#......:::::.#
#......:::::.#
##############
"""
  lay = parse_map(text, robot_clearance=0.0)
  h, w = lay.shape
  assert (h, w) == (7, 14)
  rows = text.splitlines()
  for r in range(h):
    for c in range(w):
      ch = rows[r][c]
      assert lay.chars[r, c] == ch
      assert lay.walls[r, c] == (ch == "#")
      if ch == "#":
        assert lay.region[r, c] == WALL
      elif ch == ".":
        assert lay.region[r, c] == ROOM
      elif ch == ":":
        assert lay.region[r, c] == CORRIDOR
  # marks take the region of the floor around them
  assert lay.region[3, 3] == ROOM  # P among '.'
  assert lay.region[3, 10] == CORRIDOR  # T among ':'
  assert lay.region[1, 12] == CORRIDOR  # '0' next to ':' (and wall, and '.')
  assert not lay.walls[3, 3] and not lay.walls[3, 10] and not lay.walls[1, 12]


def test_marks_region_handover_block_in_corridor_and_room():
  text = """\
################
#....::::::::::#
#....::HHH:::::#
#.HH.::HHH:::::#
#.HH.::HHH:::::#
#....::::::::::#
################
"""
  lay = parse_map(text)
  # the middle H of the 3x3 block sees only H in its first ring: it still gets corridor
  for r in range(2, 5):
    for c in range(7, 10):
      assert lay.region[r, c] == CORRIDOR, (r, c)
  for r in range(3, 5):
    for c in range(2, 4):
      assert lay.region[r, c] == ROOM, (r, c)
  assert not lay.walls[2:5, 7:10].any()


def test_handover_zones_8_connected_row_major_numbering():
  # Zone with the first cell in row-major order: a "U" whose two arms start separately in row 1
  # (they must merge into one zone); a diagonal chain (8-connected only) starting in row 1 at the
  # far right; a lone cell in row 2; a lone cell in row 4 on the far left; blocks in row 5.
  text = """\
####################
#H.H........H......#
#HHH.......H...H...#
#.........H........#
#H.................#
#.....HH.......HH..#
#.....HH...........#
####################
"""
  lay = parse_map(text)
  zone = lay.handover_zone
  hmask = lay.chars == "H"
  # independent 8-connected labelling, numbered by first cell in row-major order
  h, w = hmask.shape
  expect = np.full((h, w), -1)
  n = 0
  for r in range(h):
    for c in range(w):
      if hmask[r, c] and expect[r, c] < 0:
        q = deque([(r, c)])
        expect[r, c] = n
        while q:
          a, b = q.popleft()
          for da in (-1, 0, 1):
            for db in (-1, 0, 1):
              y, x = a + da, b + db
              if 0 <= y < h and 0 <= x < w and hmask[y, x] and expect[y, x] < 0:
                expect[y, x] = n
                q.append((y, x))
        n += 1
  assert n == 6
  np.testing.assert_array_equal(zone, expect)
  assert lay.num_zones == 6
  # spot checks that do not depend on the re-implementation
  assert zone[1, 1] == zone[1, 3] == zone[2, 2] == 0  # the U is one zone
  assert zone[1, 12] == zone[2, 11] == zone[3, 10] == 1  # diagonal chain
  assert zone[2, 15] == 2
  assert zone[4, 1] == 3
  assert zone[5, 6] == zone[6, 7] == 4
  assert zone[5, 15] == zone[5, 16] == 5
  np.testing.assert_array_equal(lay.handover_cells, np.argwhere(hmask))
  np.testing.assert_array_equal(lay.zone_cells(1), [[1, 12], [2, 11], [3, 10]])
  np.testing.assert_allclose(lay.zone_center(2), lay.cell_center((2, 15)))
  with pytest.raises(ValueError):
    lay.zone_cells(6)


def test_shipped_zone_numbering_matches_map_comments():
  # corridor.txt: "zone 0 left, zone 1 right"
  cor = load_map("corridor")
  assert cor.num_zones == 2
  assert cor.zone_center(0)[0] < cor.zone_center(1)[0]
  # maze.txt: corridor A->B joins zone 0 (room A east mouth) and zone 3; B<->C joins 2 and 1.
  maze = load_map("maze")
  assert maze.num_zones == 4
  firsts = [tuple(maze.zone_cells(z)[0]) for z in range(4)]
  assert firsts == sorted(firsts)  # numbered by their first cell in row-major order
  assert [c for _, c in firsts] == [23, 76, 76, 63]  # A east mouth, C, B north, B west
  assert maze.zone_cells(1)[0][0] < maze.zone_cells(2)[0][0]


def test_world_coordinates_of_cell_centres():
  text = """\
cell 0.25
#########
#.......#
#.......#
#...P...#
#.......#
#.....T.#
#1......#
#.......#
#########
"""
  lay = parse_map(text, robot_clearance=0.0)
  h, w = lay.shape
  assert lay.cell == 0.25
  np.testing.assert_allclose(lay.size, [w * 0.25, h * 0.25])
  # P at row 3 col 4; T at row 5 col 6; robot 1 at row 6 col 1. Row 0 has the largest y.
  np.testing.assert_allclose(lay.parcel_start, [4.5 * 0.25, (h - 3 - 0.5) * 0.25])
  np.testing.assert_allclose(lay.target, [6.5 * 0.25, (h - 5 - 0.5) * 0.25])
  assert list(lay.robot_starts) == [1]
  np.testing.assert_allclose(lay.robot_starts[1], [1.5 * 0.25, (h - 6 - 0.5) * 0.25])
  assert lay.parcel_start[1] > lay.target[1]  # higher row index = lower y
  # cell_center / xy_to_cell are inverse
  rc = np.argwhere(np.ones((h, w), bool))
  xy = lay.cell_center(rc)
  np.testing.assert_allclose(xy[0], [0.125, (h - 0.5) * 0.25])  # row 0 col 0: top left
  np.testing.assert_array_equal(lay.xy_to_cell(xy), rc)
  for off in ([0.12, 0.12], [-0.12, -0.12], [0.12, -0.12]):  # anywhere inside the 0.25 m cell
    np.testing.assert_array_equal(lay.xy_to_cell(xy + off), rc)
  np.testing.assert_array_equal(lay.xy_to_cell(xy + [0.0, 0.25]), rc - [1, 0])  # up = row - 1


def test_robot_starts_all_digits_and_sorted():
  text = """\
###############
#.............#
#.9.8.7.6.5.4.#
#.............#
#.3.2.1.0.....#
#.............#
###############
"""
  lay = parse_map(text)
  assert list(lay.robot_starts) == list(range(10))
  for d in range(10):
    (r, c), = np.argwhere(lay.chars == str(d))
    np.testing.assert_allclose(lay.robot_starts[d], lay.cell_center((r, c)))
    assert lay.region[r, c] == ROOM
  assert lay.parcel_start is None and lay.target is None
  assert lay.num_zones == 0


def test_default_cell_and_comments_anywhere():
  text = """\
; leading comment
  ; indented comment
#######
#.....#
; a comment between grid rows is not a row
#.....#
#######
; trailing comment
"""
  lay = parse_map(text)
  assert lay.cell == DEFAULT_CELL
  assert lay.shape == (4, 7)
  np.testing.assert_array_equal(lay.line_of_row, [3, 4, 6, 7])
  assert not lay.walls[1:3, 1:6].any()


def test_cell_line_after_comments():
  lay = parse_map("; c\n; c\ncell 0.05\n#####\n#...#\n#####\n")
  assert lay.cell == 0.05 and lay.shape == (3, 5)
  np.testing.assert_array_equal(lay.line_of_row, [4, 5, 6])


def test_short_rows_padded_with_walls_and_spaces_are_walls():
  text = "#########\n#..\n#.. ...#\n  #...\n#########\n"
  lay = parse_map(text)
  assert lay.shape == (5, 9)
  assert "".join(lay.chars[1]) == "#..######"
  assert "".join(lay.chars[2]) == "#..#...##"  # inner space is wall; short row padded
  assert "".join(lay.chars[3]) == "###...###"  # leading spaces are wall
  np.testing.assert_array_equal(lay.walls, lay.chars == "#")
  assert lay.region[2, 3] == WALL


def test_trailing_whitespace_and_crlf():
  lay = parse_map("#####   \r\n#...#\r\n#####\r\n\r\n\n")
  assert lay.shape == (3, 5)
  assert "".join(lay.chars[1]) == "#...#"


def test_outside_grid_is_wall_clearance():
  # floor touching the grid edge: the outside counts as wall, so clearance is half a cell there
  lay = parse_map("...\n...\n...\n")
  clear = lay.clearance()
  np.testing.assert_allclose(clear[0, 0], 0.05)
  np.testing.assert_allclose(clear[1, 1], 0.15)
  lay = parse_map("#####\n#...#\n#####\n")
  np.testing.assert_allclose(lay.clearance()[1], [0, 0.05, 0.05, 0.05, 0])


# --------------------------------------------------------------------------------------------
# Parser: errors name the right line and column
# --------------------------------------------------------------------------------------------


def test_error_unknown_character():
  text = "; comment\ncell 0.1\n; another\n#########\n#.......#\n#...x...#\n#########\n"
  e = _error(text)
  _assert_at(e, 6, 5)
  assert "'x'" in str(e)
  _assert_at(_error("#####\n#..\t.#\n#####\n"), 2, 4)  # a tab is not a space
  _assert_at(_error("#####\n#...#\n#.-.#\n#####\n"), 3, 3)


def test_error_unknown_line_separator_characters():
  # form feed / vertical tab / unicode line separators are characters of the row, not line breaks
  for ch in ("\x0c", "\x0b", "\u2028", "\x1c"):
    e = _error(f"#######\n#..{ch}..#\n#######\n")
    _assert_at(e, 2, 4)


def test_error_cell_line_after_grid_is_unknown_characters():
  _assert_at(_error("#####\n#...#\ncell 0.2\n#####\n"), 3, 1)


@pytest.mark.parametrize("line, col", [
    ("cell", 1), ("cell abc", 1), ("cell 0.1 0.2", 1), ("cell 0.1m", 1),
    ("cell -1", 6), ("cell 0", 6), ("cell nan", 6), ("cell inf", 6), ("cell   -0.5", 8),
])
def test_error_bad_cell_line(line, col):
  e = _error(f"; comment\n\n{line}\n#####\n#...#\n#####\n")
  _assert_at(e, 3, col)
  assert "cell" in str(e)


def test_error_no_floor():
  e = _error("; only walls\n\n#####\n#####\n###\n")
  _assert_at(e, 3, 1)
  assert "floor" in str(e)
  with pytest.raises(MapError):
    parse_map("; nothing but comments\n\n")


def test_error_mark_without_floor():
  e = _error("#####\n#HHH#\n#####\n")  # marks stand on floor: there is none here
  _assert_at(e, 2, 2)


def test_error_two_parcels_and_two_targets():
  text = SMALL.replace("#.........#\n#.........#\n#..P", "#.........#\n#...P.....#\n#..P", 1)
  # rows: line 3 has P at col 5, line 4 has P at col 4 -> the second (row-major) is line 4 col 4
  e = _error("; c\n" + text)
  _assert_at(e, 4 + 1, 4)
  assert "line 4 column 5" in str(e)  # the first one is named too
  text = SMALL.replace("#.........#\n#.........#\n###", "#......T..#\n#.........#\n###")
  _assert_at(_error(text), 5, 8)  # the second T (line 5) is reported
  text = SMALL.replace("#..P...T..#", "#..P..TT..#")
  _assert_at(_error(text), 4, 8)


def test_error_two_starts_of_same_robot():
  text = """\
; robots
###########
#.........#
#......2..#
#..P...T..#
#.1....1..#
#.........#
###########
"""
  # robot 1 twice on line 6 (cols 3 and 8); robot 2 once: fine
  _assert_at(_error(text), 6, 8)
  ok = parse_map(text.replace("#.1....1..#", "#.1....3..#"))
  assert sorted(ok.robot_starts) == [1, 2, 3]


def test_error_starts_too_close_to_wall():
  # P one cell from the wall (clearance 0.15 m < 0.2 m)
  text = "; map\n###########\n#.........#\n#.P.......#\n#.........#\n#......T..#\n#.........#\n#.........#\n###########\n"
  e = _error(text)
  _assert_at(e, 4, 3)
  assert "too close" in str(e)
  # T at the edge of the grid with no explicit wall: outside is wall
  text = "cell 0.1\n.........\n.........\n....P....\n.........\n.........\n........T\n"
  _assert_at(_error(text, check_reachable=False), 7, 9)
  assert parse_map(text.replace("T", ".")).parcel_start is not None  # P itself is far enough
  # a robot start right next to a wall (0.05 m < 0.1 m); one cell further in is fine
  assert SMALL.splitlines()[4] == "#.........#"
  text = "\n".join(SMALL.splitlines()[:4] + ["#........4#"] + SMALL.splitlines()[5:])
  _assert_at(_error(text), 5, 10)
  ok = parse_map(text.replace(".4#", "4.#"))
  assert list(ok.robot_starts) == [4]
  # clearances are parameters
  assert parse_map(text, robot_clearance=0.05).robot_starts[4] is not None


def test_error_target_unreachable():
  text = """\
; two rooms with no door
cell 0.1
#################
#.......#.......#
#.......#.......#
#...P...#...T...#
#.......#.......#
#.......#.......#
#################
"""
  e = _error(text)
  _assert_at(e, 6, 13)
  assert "unreachable" in str(e)
  # a door too narrow for the parcel (3 cells wide, needs 2 cells of clearance) is still closed
  narrow = text.replace("#.......#.......#\n#...P", "#...............#\n#...P", 1)
  _assert_at(_error(narrow), 6, 13)
  # but a robot-clearance parcel fits, and the check can be switched off
  assert parse_map(narrow, parcel_clearance=0.05).target is not None
  assert parse_map(text, check_reachable=False).target is not None


def test_error_source_named():
  e = _error("###\n#x#\n###\n", source="foo.txt")
  assert str(e).startswith("foo.txt:2:2:")


# --------------------------------------------------------------------------------------------
# load_map
# --------------------------------------------------------------------------------------------


def test_load_map_path_name_text(tmp_path, monkeypatch):
  f = tmp_path / "mine.txt"
  f.write_text("cell 0.2\n" + SMALL)
  for arg in (f, str(f)):
    lay = load_map(arg)
    assert lay.cell == 0.2 and lay.shape == (7, 11)
    assert lay.source == str(f)
  f2 = tmp_path / "noext"
  f2.write_text(SMALL)
  assert load_map(f2).shape == (7, 11)
  monkeypatch.chdir(tmp_path)
  assert load_map("noext").source == "noext"  # relative path, no .txt, existing file
  assert load_map(pathlib.Path("noext")).shape == (7, 11)
  # a shipped name, with and without .txt, from any working directory
  maze = load_map("maze")
  assert maze.source.endswith(os.path.join("maps", "maze.txt"))
  assert load_map("maze.txt").source == maze.source
  np.testing.assert_array_equal(maze.chars, load_map(maze.source).chars)
  # text
  lay = load_map(SMALL)
  assert lay.shape == (7, 11) and lay.source == "<map>"
  # errors in a file name the file
  bad = tmp_path / "bad.txt"
  bad.write_text("###\n#?#\n###\n")
  with pytest.raises(MapError, match=re.escape(f"{bad}:2:2:")):
    load_map(bad)


@pytest.mark.parametrize("name", ["nothere.txt", os.path.join("no", "such", "map"),
                                  pathlib.Path("missing_map"), "/abs/missing.txt"])
def test_load_map_missing_file(name, tmp_path, monkeypatch):
  monkeypatch.chdir(tmp_path)
  with pytest.raises(FileNotFoundError) as info:
    load_map(name)
  for m in SHIPPED:
    assert m in str(info.value)


def test_shipped_maps_listed():
  assert layout.shipped_maps() == SHIPPED


# --------------------------------------------------------------------------------------------
# Round trip
# --------------------------------------------------------------------------------------------


def _assert_same_layout(a, b):
  np.testing.assert_array_equal(a.chars, b.chars)
  np.testing.assert_array_equal(a.walls, b.walls)
  np.testing.assert_array_equal(a.region, b.region)
  np.testing.assert_array_equal(a.handover_zone, b.handover_zone)
  np.testing.assert_array_equal(a.handover_cells, b.handover_cells)
  assert a.cell == b.cell
  assert sorted(a.robot_starts) == sorted(b.robot_starts)
  for i in a.robot_starts:
    np.testing.assert_array_equal(a.robot_starts[i], b.robot_starts[i])
  for x, y in ((a.parcel_start, b.parcel_start), (a.target, b.target)):
    assert (x is None) == (y is None)
    if x is not None:
      np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("name", SHIPPED)
def test_round_trip_shipped(name):
  a = load_map(name)
  text = a.to_text()
  assert not text.startswith("cell")  # default cell: no cell line
  b = parse_map(text)
  _assert_same_layout(a, b)
  assert b.to_text() == text


@pytest.mark.parametrize("name", SHIPPED)
@pytest.mark.parametrize("cell", [0.25, 0.123456789])
def test_round_trip_cell_size(name, cell):
  a = parse_map(f"cell {cell}\n" + load_map(name).to_text())
  assert a.cell == cell
  text = a.to_text()
  assert text.startswith("cell ")
  b = parse_map(text)
  assert b.cell == cell
  _assert_same_layout(a, b)


def test_round_trip_padding_and_spaces():
  a = parse_map("  ####\n#.. ...\n#......#\n" + "#" * 3)
  b = parse_map(a.to_text())
  _assert_same_layout(a, b)
  assert a.to_text().splitlines()[1] == "#..#...#"


# --------------------------------------------------------------------------------------------
# Wall boxes
# --------------------------------------------------------------------------------------------


def _rasterise(lay, bxs, m):
  """Counts, per cell of the grid padded by ``m``, how many boxes cover it."""
  h, w = lay.shape
  cell = lay.cell
  count = np.zeros((h + 2 * m, w + 2 * m), int)
  for cx, cy, hx, hy in bxs:
    assert hx > 0 and hy > 0
    c0, c1 = (cx - hx) / cell, (cx + hx) / cell
    top, bottom = h - (cy + hy) / cell, h - (cy - hy) / cell  # rows, row 0 at the top (largest y)
    edges = np.array([c0, c1, top, bottom])
    np.testing.assert_allclose(edges, np.round(edges), atol=1e-6)  # boxes sit on cell edges
    c0, c1, top, bottom = np.round(edges).astype(int)
    assert -m <= c0 < c1 <= w + m and -m <= top < bottom <= h + m
    count[top + m:bottom + m, c0 + m:c1 + m] += 1
  return count


def _near_floor(lay, m):
  walls = np.pad(lay.walls, m, constant_values=True)
  hp, wp = walls.shape
  near = np.zeros_like(walls)
  for r in range(hp):
    for c in range(wp):
      if walls[r, c]:
        near[r, c] = any(0 <= r + a < hp and 0 <= c + b < wp and not walls[r + a, c + b]
                         for a in (-1, 0, 1) for b in (-1, 0, 1))
  return walls, near


EDGE_MAP = """\
....#....
.........
#..###..#
.........
...#.....
"""


@pytest.mark.parametrize("name", SHIPPED + ["edge", "edge_cell"])
@pytest.mark.parametrize("m", [1, 2])
def test_wall_boxes_cover_near_floor_walls_exactly(name, m):
  if name == "edge":
    lay = parse_map(EDGE_MAP)
  elif name == "edge_cell":
    lay = parse_map("cell 0.3\n" + EDGE_MAP)
  else:
    lay = load_map(name)
  bxs = boxes.wall_boxes(lay, margin_cells=m)
  assert bxs.ndim == 2 and bxs.shape[1] == 4 and len(bxs) > 0
  count = _rasterise(lay, bxs, m)
  walls, near = _near_floor(lay, m)
  assert (count[near] >= 1).all(), "a wall cell next to floor is not covered"
  assert (count[~walls] == 0).all(), "a box overlaps floor"
  assert count.max() == 1, "boxes overlap each other"
  # the implicit wall outside the grid is covered where floor touches the grid edge
  if name.startswith("edge"):
    assert count[m - 1, m] == 1 and count[m, m - 1] == 1 and count[m - 1, m - 1] == 1
  # every box is needed: it touches a wall cell next to floor
  h, w = lay.shape
  for cx, cy, hx, hy in bxs:
    c0 = int(round((cx - hx) / lay.cell)) + m
    c1 = int(round((cx + hx) / lay.cell)) + m
    r0 = int(round(h - (cy + hy) / lay.cell)) + m
    r1 = int(round(h - (cy - hy) / lay.cell)) + m
    assert near[r0:r1, c0:c1].any()


def test_wall_boxes_merge():
  lay = load_map("room")
  # 4 outer walls + 2 obstacles; greedy merging should stay within a small factor of that
  assert len(boxes.wall_boxes(lay)) <= 12
  np.testing.assert_array_equal(boxes.merge_rectangles(np.ones((3, 4), bool)), [(0, 0, 3, 4)])


def test_merge_rectangles_exact_random():
  rng = np.random.default_rng(0)
  for _ in range(20):
    mask = rng.random((9, 13)) < 0.6
    count = np.zeros(mask.shape, int)
    for r, c, nh, nw in boxes.merge_rectangles(mask):
      count[r:r + nh, c:c + nw] += 1
    np.testing.assert_array_equal(count, mask.astype(int))


# --------------------------------------------------------------------------------------------
# Distance fields vs an independent Dijkstra
# --------------------------------------------------------------------------------------------


def _reference_distance(lay, goal_cells, clearance):
  """8-connected Dijkstra built with plain python loops (inf where not free or unreachable)."""
  h, w = lay.shape
  # free: floor with enough clearance (never a wall, even for clearance 0)
  free = np.zeros((h, w), bool)
  clear = lay.clearance()
  for r in range(h):
    for c in range(w):
      free[r, c] = lay.chars[r, c] != "#" and clear[r, c] >= clearance - 1e-9
  for r, c in goal_cells:
    if not lay.walls[r, c]:
      free[r, c] = True
  rows, cols, vals = [], [], []
  for r in range(h):
    for c in range(w):
      if not free[r, c]:
        continue
      for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
          if dr == dc == 0:
            continue
          y, x = r + dr, c + dc
          if not (0 <= y < h and 0 <= x < w and free[y, x]):
            continue
          if dr and dc and not (free[r + dr, c] and free[r, c + dc]):
            continue
          rows.append(r * w + c)
          cols.append(y * w + x)
          vals.append(lay.cell * (math.sqrt(2) if dr and dc else 1.0))
  graph = csr_matrix((vals, (rows, cols)), shape=(h * w, h * w))
  src = [r * w + c for r, c in goal_cells]
  d = dijkstra(graph, directed=True, indices=src, min_only=True).reshape(h, w)
  d[~free] = np.inf
  return d


def _random_map(seed, h=14, w=17, p=0.3):
  rng = np.random.default_rng(seed)
  g = np.where(rng.random((h, w)) < p, "#", ".")
  g[rng.integers(h), rng.integers(w)] = "."
  return parse_map("\n".join("".join(r) for r in g) + "\n")


def _goal_sets(lay):
  """(name, goal cells) on which the fields are checked."""
  out = []
  if lay.target is not None:
    out.append(("target", lay.xy_to_cell(lay.target)[None]))
  for z in range(lay.num_zones):
    out.append((f"zone{z}", lay.zone_cells(z)))
  if not out:
    floor = np.argwhere(~lay.walls)
    out.append(("floor", floor[[0, len(floor) // 2]]))
  return out


def _cases():
  cases = []
  for name in SHIPPED:
    lay = load_map(name)
    for gname, g in _goal_sets(lay):
      for clr in (layout.PARCEL_CLEARANCE, 0.0):
        cases.append(pytest.param(name, g, clr, id=f"{name}-{gname}-{clr}"))
  for seed in range(3):
    for clr in (0.0, 0.1, 0.15):
      cases.append(pytest.param(f"random{seed}", None, clr, id=f"random{seed}-{clr}"))
  return cases


def _case_layout(name, goals):
  if name.startswith("random"):
    lay = _random_map(int(name[6:]))
    floor = np.argwhere(~lay.walls)
    return lay, floor[[0, len(floor) // 3, -1]]
  return load_map(name), goals


@pytest.mark.parametrize("name, goals, clr", _cases())
def test_grid_distance_matches_reference_dijkstra(name, goals, clr):
  lay, goals = _case_layout(name, goals)
  ref = _reference_distance(lay, goals, clr)
  got = fields.grid_distance(lay, goals, clr)
  assert got.shape == lay.shape
  np.testing.assert_array_equal(np.isfinite(got), np.isfinite(ref))
  fin = np.isfinite(ref)
  np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-9, atol=1e-12)
  for r, c in goals:
    assert got[r, c] == 0.0
  assert fin.sum() > len(goals) or name.startswith("random")

  # distance_field: same values where reachable, finite everywhere
  df = fields.distance_field(lay, goals, clr)
  assert df.dtype == np.float32 and df.shape == lay.shape
  assert np.isfinite(df).all()
  np.testing.assert_allclose(df[fin], ref[fin], rtol=1e-6, atol=1e-6)
  assert (df <= fields.UNREACHABLE).all() and (df >= 0).all()
  # off the free graph, next to it: larger than the smallest reachable neighbour (a ramp back in)
  h, w = lay.shape
  for r, c in np.argwhere(~fin):
    nb = [ref[y, x] for y in range(max(r - 1, 0), min(r + 2, h))
          for x in range(max(c - 1, 0), min(c + 2, w)) if fin[y, x]]
    if nb:
      assert df[r, c] > min(nb), (r, c)


def test_grid_distance_geometry():
  # open room, no inflation: straight and diagonal steps have the right lengths
  lay = parse_map("cell 0.5\n" + "\n".join(["." * 6] * 5) + "\n")
  d = fields.grid_distance(lay, [[0, 0]], 0.0)
  np.testing.assert_allclose(d[0, 5], 2.5)
  np.testing.assert_allclose(d[4, 4], 4 * 0.5 * math.sqrt(2))
  np.testing.assert_allclose(d[4, 5], 0.5 + 4 * 0.5 * math.sqrt(2))
  # no corner cutting: around a wall corner the diagonal is forbidden
  lay = parse_map("..\n#.\n")
  d = fields.grid_distance(lay, [[1, 1]], 0.0)
  np.testing.assert_allclose(d[0, 0], 0.2)  # (0,0)->(0,1)->(1,1), not the diagonal 0.1414
  with pytest.raises(ValueError):
    fields.grid_distance(lay, np.zeros((0, 2), int), 0.0)


def test_goal_cells_forced_free():
  lay = load_map("corridor")
  z = lay.zone_cells(0)
  clear = lay.clearance()
  assert (clear[z[:, 0], z[:, 1]] < layout.PARCEL_CLEARANCE).any()  # some H cells lack clearance
  d = fields.grid_distance(lay, z, layout.PARCEL_CLEARANCE)
  assert (d[z[:, 0], z[:, 1]] == 0).all()


POCKET_MAP = """\
##################
#........#########
#........###...###
#...T....###...###
#........###...###
#........#########
##################
"""


def test_sealed_pocket_is_unreachable_but_finite():
  lay = parse_map(POCKET_MAP)
  goal = lay.xy_to_cell(lay.target)[None]
  for clr in (0.0, layout.PARCEL_CLEARANCE):
    d = fields.grid_distance(lay, goal, clr)
    df = fields.distance_field(lay, goal, clr)
    pocket = np.zeros(lay.shape, bool)
    pocket[2:5, 12:15] = True
    assert not np.isfinite(d[pocket]).any()
    np.testing.assert_array_equal(df[pocket], np.float32(fields.UNREACHABLE))
    assert np.isfinite(df).all()
    fin = np.isfinite(d)
    np.testing.assert_allclose(df[fin], _reference_distance(lay, goal, clr)[fin], rtol=1e-6)
    # walls and corners get finite values below UNREACHABLE (ramps), outside the pocket
    assert (df[lay.walls] < fields.UNREACHABLE).all()
    assert df[0, 0] > 0 and df[-1, -1] < fields.UNREACHABLE


def test_make_fields():
  lay = parse_map(POCKET_MAP)
  goals = [lay.xy_to_cell(lay.target)[None], np.array([[1, 1], [5, 8]])]
  mf = fields.make_fields(lay, goals, layout.PARCEL_CLEARANCE)
  assert isinstance(mf.dist, jax.Array)
  assert mf.dist.shape == (2,) + lay.shape and mf.dist.dtype == jnp.float32
  dist = np.asarray(mf.dist)
  assert np.isfinite(dist).all()
  for k, g in enumerate(goals):
    ref = _reference_distance(lay, g, layout.PARCEL_CLEARANCE)
    fin = np.isfinite(ref)
    np.testing.assert_allclose(dist[k][fin], ref[fin], rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(dist[k][2:5, 12:15], np.float32(fields.UNREACHABLE))
  np.testing.assert_array_equal(np.asarray(mf.occupancy), lay.walls.astype(np.float32))
  np.testing.assert_allclose(float(mf.cell), lay.cell)
  clr = np.asarray(mf.clearance)
  np.testing.assert_allclose(clr[~lay.walls], lay.clearance()[~lay.walls], rtol=1e-6)
  assert (clr[lay.walls] < 0).all() and (clr[~lay.walls] > 0).all()
  # signed clearance is continuous across a wall face: the face sits at zero
  x_face = 9 * lay.cell  # west face of column 9 (wall) on row 1
  y = float(lay.cell_center((1, 0))[1])
  v = fields.lookup(mf.clearance, mf.cell, jnp.array([x_face, y]))
  np.testing.assert_allclose(float(v), 0.0, atol=1e-6)


# --------------------------------------------------------------------------------------------
# Lookup, gradient, direction
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def maze_field():
  lay = load_map("maze")
  goal = lay.xy_to_cell(lay.target)[None]
  mf = fields.make_fields(lay, [goal], layout.PARCEL_CLEARANCE)
  d = fields.grid_distance(lay, goal, layout.PARCEL_CLEARANCE)
  return lay, mf, d, goal


def _np_bilinear(grid, cell, xy):
  h, w = grid.shape
  out = np.empty(len(xy))
  for i, (x, y) in enumerate(xy):
    u = min(max(x / cell - 0.5, 0.0), w - 1.0)
    v = min(max((h - 0.5) - y / cell, 0.0), h - 1.0)
    c0, r0 = min(int(math.floor(u)), w - 2), min(int(math.floor(v)), h - 2)
    fu, fv = u - c0, v - r0
    out[i] = (grid[r0, c0] * (1 - fu) * (1 - fv) + grid[r0, c0 + 1] * fu * (1 - fv)
              + grid[r0 + 1, c0] * (1 - fu) * fv + grid[r0 + 1, c0 + 1] * fu * fv)
  return out


def test_lookup_at_cell_centres(maze_field):
  lay, mf, _, _ = maze_field
  grid = mf.dist[0]
  rc = np.argwhere(np.ones(lay.shape, bool))
  xy = jnp.asarray(lay.cell_center(rc), jnp.float32)
  v = jax.jit(fields.lookup)(grid, mf.cell, xy)
  np.testing.assert_allclose(np.asarray(v), np.asarray(grid)[rc[:, 0], rc[:, 1]],
                             rtol=2e-5, atol=2e-4)


def test_lookup_is_bilinear():
  rng = np.random.default_rng(1)
  grid = rng.normal(size=(6, 9)).astype(np.float32)
  cell = 0.2
  # interior random points vs an independent numpy bilinear
  xy = rng.uniform([0, 0], [9 * cell, 6 * cell], size=(300, 2))
  v = fields.lookup(jnp.asarray(grid), jnp.float32(cell), jnp.asarray(xy, jnp.float32))
  np.testing.assert_allclose(np.asarray(v), _np_bilinear(grid, cell, xy), atol=1e-4)
  # linear along a segment between two horizontally adjacent centres (row 2, cols 3 -> 4)
  y = (6 - 2 - 0.5) * cell
  t = np.linspace(0, 1, 11)
  pts = np.stack([(3.5 + t) * cell, np.full_like(t, y)], -1)
  v = np.asarray(fields.lookup(jnp.asarray(grid), cell, jnp.asarray(pts, jnp.float32)))
  np.testing.assert_allclose(v, (1 - t) * grid[2, 3] + t * grid[2, 4], atol=1e-5)
  # vertically: row 2 -> row 3 means decreasing y
  pts = np.stack([np.full_like(t, 3.5 * cell), y - t * cell], -1)
  v = np.asarray(fields.lookup(jnp.asarray(grid), cell, jnp.asarray(pts, jnp.float32)))
  np.testing.assert_allclose(v, (1 - t) * grid[2, 3] + t * grid[3, 3], atol=1e-5)
  # the centre of four cells is their mean; a bilinear (not linear) cross term exists
  p = jnp.array([4.0 * cell, (6 - 3) * cell], jnp.float32)
  np.testing.assert_allclose(float(fields.lookup(jnp.asarray(grid), cell, p)),
                             grid[2:4, 3:5].mean(), atol=1e-5)
  # outside the grid: clamped to the nearest edge value
  far = jnp.array([[-5.0, -5.0], [100.0, 100.0], [-1.0, y]], jnp.float32)
  v = np.asarray(fields.lookup(jnp.asarray(grid), cell, far))
  np.testing.assert_allclose(v, [grid[-1, 0], grid[0, -1], grid[2, 0]], atol=1e-5)


def test_lookup_tiny_grids():
  g = jnp.array([[1.0, 3.0]])
  v = fields.lookup(g, 1.0, jnp.array([[0.5, 0.5], [1.0, 0.5], [1.5, 0.9]]))
  np.testing.assert_allclose(np.asarray(v), [1.0, 2.0, 3.0], atol=1e-6)
  v = fields.lookup(jnp.array([[2.0]]), 1.0, jnp.array([0.3, 0.7]))
  np.testing.assert_allclose(float(v), 2.0)


def test_gradient_matches_bilinear_slope():
  rng = np.random.default_rng(2)
  grid = rng.normal(size=(5, 7)).astype(np.float32)
  cell = 0.1
  # strictly inside one bilinear patch: finite differences are exact up to float error
  rc = rng.integers([0, 0], [4, 6], size=(50, 2))
  frac = rng.uniform(0.1, 0.9, size=(50, 2))
  u, v = rc[:, 1] + frac[:, 1], rc[:, 0] + frac[:, 0]
  xy = np.stack([(u + 0.5) * cell, (5 - 0.5 - v) * cell], -1)
  g = np.asarray(fields.gradient(jnp.asarray(grid), jnp.float32(cell), jnp.asarray(xy, jnp.float32)))
  h = 1e-3 * cell
  fd = np.stack([
      (_np_bilinear(grid, cell, xy + [h, 0]) - _np_bilinear(grid, cell, xy - [h, 0])) / (2 * h),
      (_np_bilinear(grid, cell, xy + [0, h]) - _np_bilinear(grid, cell, xy - [0, h])) / (2 * h)], -1)
  np.testing.assert_allclose(g, fd, rtol=1e-3, atol=1e-2)
  assert g.shape == xy.shape


def test_gradient_finite_everywhere():
  lay = parse_map(POCKET_MAP)
  mf = fields.make_fields(lay, [lay.xy_to_cell(lay.target)[None]], layout.PARCEL_CLEARANCE)
  h, w = lay.shape
  cell = lay.cell
  # a dense lattice that includes cell centres, cell edges, grid corners and points outside
  xs = np.arange(-2 * w - 4, 2 * w + 5) * 0.5 * cell  # half-cell steps from far outside
  ys = np.arange(-2 * h - 4, 2 * h + 5) * 0.5 * cell
  X, Y = np.meshgrid(xs, ys)
  xy = np.stack([X.ravel(), Y.ravel()], -1)
  corners = np.array([[0, 0], [w * cell, 0], [0, h * cell], [w * cell, h * cell],
                      [-1e6, -1e6], [1e6, 1e6], [np.float32(9 * cell), np.float32(2 * cell)]])
  xy = jnp.asarray(np.concatenate([xy, corners]), jnp.float32)
  grad_fn, dir_fn = jax.jit(fields.gradient), jax.jit(fields.direction)
  for grid in (mf.dist[0], mf.clearance, mf.occupancy):
    g = np.asarray(grad_fn(grid, mf.cell, xy))
    assert np.isfinite(g).all()
    d = np.asarray(dir_fn(grid, mf.cell, xy))
    assert np.isfinite(d).all()
    n = np.linalg.norm(d, axis=-1)
    assert np.all((np.abs(n - 1) < 1e-4) | (n == 0))
  # outside the grid the clamp makes the lookup flat: zero gradient, zero direction
  out = jnp.array([[-1.0, -1.0], [10.0, 10.0]], jnp.float32)
  np.testing.assert_array_equal(np.asarray(grad_fn(mf.dist[0], mf.cell, out)), 0.0)
  np.testing.assert_array_equal(np.asarray(dir_fn(mf.dist[0], mf.cell, out)), 0.0)
  # in wall cells next to free space the direction points back out of the wall, toward lower
  # values: inside the left outer wall, x must increase
  # (x = 0.7 cell: between the centres of columns 0 and 1; the outer half cell is clamped flat)
  p = jnp.array([0.7 * cell, float(lay.cell_center((3, 0))[1])], jnp.float32)
  assert float(dir_fn(mf.dist[0], mf.cell, p[None])[0, 0]) > 0.9


def test_direction_descends_on_maze(maze_field):
  lay, mf, d, goal = maze_field
  rng = np.random.default_rng(3)
  reach = np.argwhere(np.isfinite(d) & (d > 0))
  idx = rng.choice(len(reach), size=3000)
  xy = lay.cell_center(reach[idx]) + rng.uniform(-0.5, 0.5, size=(3000, 2)) * lay.cell
  xy = jnp.asarray(xy, jnp.float32)
  grid = mf.dist[0]
  dirs = jax.jit(fields.direction)(grid, mf.cell, xy)
  step = 0.1 * lay.cell
  f = jax.jit(fields.lookup)
  before, after = f(grid, mf.cell, xy), f(grid, mf.cell, xy + step * dirs)
  before, after, dirs = map(np.asarray, (before, after, dirs))
  assert np.isfinite(dirs).all() and np.isfinite(after).all()
  frac = float(np.mean(after < before))
  assert frac >= 0.95, frac
  # and descent is real: the mean drop is a sizeable part of the step (field slope ~1 m/m)
  assert float(np.mean(before - after)) > 0.5 * step
  # following the direction from the parcel start reaches the target
  p = jnp.asarray(lay.parcel_start, jnp.float32)

  def body(p, _):
    return p + 0.5 * lay.cell * fields.direction(grid, mf.cell, p), None

  p, _ = jax.lax.scan(body, p, None, length=400)
  assert np.linalg.norm(np.asarray(p) - lay.target) < 2 * lay.cell
