"""The map generator (relay_mjx.maps.generate): every map loads, is reproducible per seed, and has
the rooms, corridors, turns and widths asked for, measured from the layout here with scipy
run-length labelling (independently of the generator's own bookkeeping)."""

from __future__ import annotations

import json
import os
import pathlib
import re

import numpy as np
import pytest
from scipy import ndimage

import relay_mjx
from relay_mjx import load_map
from relay_mjx.maps import fields
from relay_mjx.maps import generate as G
from relay_mjx.maps.layout import CORRIDOR, PARCEL_CLEARANCE, ROOM, parse_map

HELDOUT = pathlib.Path(__file__).resolve().parents[1] / "maps" / "heldout"
SWEEP = range(200)  # seeds of the default-spec sweep (the issue asks for 200)


def _runs(mask: np.ndarray, axis: int) -> np.ndarray:
  """Length of the straight run of ``mask`` through each cell along ``axis`` (0: vertical)."""
  st = np.zeros((3, 3), bool)
  if axis == 0:
    st[:, 1] = True
  else:
    st[1, :] = True
  lab, _ = ndimage.label(mask, structure=st)
  return np.where(mask, np.bincount(lab.ravel())[lab], 0)


def measure_corridors(lay) -> list[dict]:
  """Per corridor (4-connected corridor floor plus its zone cells): zones, width and turns.

  A leg cell is one whose narrower run (across the corridor) is the corridor's narrowest cross
  section; legs are the connected pieces of horizontal-leg and of vertical-leg cells, and a
  corridor with n legs turns n - 1 times. Chambers (widened bends) are the remaining cells.
  """
  mask = ~lay.walls & ((lay.region == CORRIDOR) | (lay.handover_zone >= 0))
  lab, n = ndimage.label(mask)
  out = []
  for k in range(1, n + 1):
    piece = lab == k
    if not (piece & (lay.region == CORRIDOR)).any():
      continue
    v, h = _runs(piece, 0), _runs(piece, 1)
    across = np.minimum(v, h)
    w = int(across[piece].min())
    hleg = piece & (v == w) & (h > w)
    vleg = piece & (h == w) & (v > w)
    legs = ndimage.label(hleg)[1] + ndimage.label(vleg)[1]
    chambers = ndimage.label(piece & (across > w))[1]
    zones = sorted(int(z) for z in np.unique(lay.handover_zone[piece]) if z >= 0)
    out.append(dict(zones=zones, width=w, turns=legs - 1, chambers=chambers,
                    cells=int(piece.sum()), leg_cells=int((hleg | vleg).sum())))
  return out


def _rooms(lay) -> tuple[np.ndarray, int]:
  return ndimage.label(~lay.walls & (lay.region == ROOM) & (lay.handover_zone < 0))


def _header(text: str) -> list[dict]:
  rx = re.compile(r"; corridor (\d+): zone (\d+) \(room (\d+)\) -> zone (\d+) \(room (\d+)\), "
                  r"width (\d+), turns (\d+), length (\d+) cells")
  return [dict(zip(["i", "za", "ra", "zb", "rb", "width", "turns", "length"], map(int, m.groups())))
          for m in rx.finditer(text)]


def check_map(text: str, spec: dict | None = None) -> dict:
  """Everything a generated map promises; returns its measurements."""
  s = G.resolve_spec(**(spec or {}))
  lay = load_map(text)  # every check load_map makes (clearances, P -> T reachable)
  assert lay.cell == 0.1
  # P -> T through the parcel's distance field, independently of load_map's own check
  t_rc = lay.xy_to_cell(lay.target)
  p_rc = tuple(lay.xy_to_cell(lay.parcel_start))
  d = fields.grid_distance(lay, t_rc[None], PARCEL_CLEARANCE)
  assert np.isfinite(d[p_rc])
  # ... and every handover zone is reachable by the parcel (the relay passes through them all)
  for z in range(lay.num_zones):
    assert np.isfinite(d[lay.handover_zone == z]).any(), z
  # rooms: the number asked for; P in one, T in another, one robot start in each
  rooms, nrooms = _rooms(lay)
  assert s["num_rooms"][0] <= nrooms <= s["num_rooms"][1]
  assert sorted(lay.robot_starts) == list(range(nrooms))
  start_rooms = {int(rooms[tuple(lay.xy_to_cell(xy))]) for xy in lay.robot_starts.values()}
  assert len(start_rooms) == nrooms and 0 not in start_rooms
  assert rooms[p_rc] != rooms[tuple(t_rc)]
  # corridors: rooms - 1 of them, each with two zones at its mouths, every zone in one corridor
  meas = measure_corridors(lay)
  pairs = G.corridor_zones(lay)
  assert len(meas) == len(pairs) == nrooms - 1
  assert sorted(tuple(sorted(p)) for p in pairs) == sorted(tuple(m["zones"]) for m in meas)
  assert sorted(z for p in pairs for z in p) == list(range(lay.num_zones))
  assert G.corridors_in_comment(text) == pairs
  assert G.corridor_zones(text) == pairs
  # a zone is ZONE_DEPTH x width cells, flush against its room
  by_zones = {tuple(m["zones"]): m for m in meas}
  for a, b in pairs:
    m = by_zones[tuple(sorted((a, b)))]
    for z in (a, b):
      assert len(lay.zone_cells(z)) == G.ZONE_DEPTH * m["width"]
      zm = ndimage.binary_dilation(lay.handover_zone == z)
      assert (zm & (rooms > 0)).any(), f"zone {z} does not touch a room"
  # widths and turns: within the spec, and as the header says
  head = {(h["za"], h["zb"]): h for h in _header(text)}
  assert sorted(head) == sorted(pairs)
  for a, b in pairs:
    m, h = by_zones[tuple(sorted((a, b)))], head[(a, b)]
    assert s["corridor_width"][0] <= m["width"] <= s["corridor_width"][1]
    assert s["corridor_turns"][0] <= m["turns"] <= s["corridor_turns"][1]
    assert m["chambers"] == m["turns"]  # every bend widened, nothing else
    assert (m["width"], m["turns"]) == (h["width"], h["turns"])
    assert s["corridor_length"][0] <= h["length"] <= s["corridor_length"][1]
  return dict(layout=lay, rooms=nrooms, corridors=[head[p] for p in pairs])


# --------------------------------------------------------------------------------------------


def test_sweep_of_seeds_all_valid():
  turns, widths, rooms = set(), set(), set()
  for seed in SWEEP:
    r = check_map(G.generate_text(seed, num_rooms=(2, 4)), dict(num_rooms=(2, 4)))
    rooms.add(r["rooms"])
    for c in r["corridors"]:
      turns.add(c["turns"])
      widths.add(c["width"])
  # the sweep covers the ranges
  assert turns == {0, 1, 2, 3} and widths == {6, 7, 8} and rooms == {2, 3, 4}


@pytest.mark.parametrize("turns", [0, 1, 2, 3])
@pytest.mark.parametrize("width", [6, 7, 8])
def test_requested_turns_and_width_honoured(turns, width):
  spec = dict(corridor_turns=turns, corridor_width=width, num_rooms=3)
  for seed in range(3):
    r = check_map(G.generate_text(seed, **spec), spec)
    assert r["rooms"] == 3
    assert [(c["turns"], c["width"]) for c in r["corridors"]] == [(turns, width)] * 2


def test_many_rooms_and_fixed_length():
  spec = dict(num_rooms=6, corridor_length=(40, 40), corridor_turns=(1, 2))
  r = check_map(G.generate_text(5, **spec), spec)
  assert r["rooms"] == 6 and all(c["length"] == 40 for c in r["corridors"])


def test_small_rooms_wide_corridors():
  # rooms barely wider than a mouth: marks may then stand in front of one
  spec = dict(corridor_width=8, corridor_turns=3, room_size=(12, 16), num_rooms=5)
  for seed in range(10):
    check_map(G.generate_text(seed, **spec), spec)


def test_deterministic_in_seed():
  for seed in (0, 7, 123):
    a, b = G.generate_text(seed), G.generate_text(seed)
    assert a == b
    la, lb = G.generate(seed), G.generate(seed)
    np.testing.assert_array_equal(la.chars, lb.chars)


def test_different_seeds_differ():
  texts = [G.generate_text(s) for s in range(20)]
  grids = {t.split("; corridors:")[1] for t in texts}  # the part after the seed line
  assert len(grids) == 20


def test_spec_changes_the_map_and_is_recorded():
  a, b = G.generate_text(3), G.generate_text(3, corridor_turns=3)
  assert a != b
  spec = json.loads(re.search(r"^; spec (.*)$", b, re.M).group(1))
  assert spec["corridor_turns"] == [3, 3] and spec["num_rooms"] == [2, 2]


def _same(a, b):
  for f in ("chars", "walls", "region", "handover_zone", "handover_cells"):
    np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
  assert a.cell == b.cell
  np.testing.assert_array_equal(a.parcel_start, b.parcel_start)
  np.testing.assert_array_equal(a.target, b.target)
  assert sorted(a.robot_starts) == sorted(b.robot_starts)
  for i in a.robot_starts:
    np.testing.assert_array_equal(a.robot_starts[i], b.robot_starts[i])


def test_text_round_trip(tmp_path):
  for seed in range(5):
    text = G.generate_text(seed, num_rooms=3)
    lay = G.generate(seed, num_rooms=3)
    _same(lay, load_map(text))
    _same(lay, parse_map(lay.to_text()))  # without the comments
    f = tmp_path / f"m{seed}.txt"
    f.write_text(text)
    _same(lay, load_map(str(f)))
    assert G.corridors_in_comment(str(f)) == G.corridor_zones(str(f))


def test_unknown_spec_key_raises_naming_it():
  with pytest.raises(ValueError, match="'num_room'.*'widht'|'widht'.*'num_room'"):
    G.generate(0, num_room=3, widht=7)
  with pytest.raises(ValueError, match="cell"):
    G.generate_text(0, cell=0.05)


@pytest.mark.parametrize("spec,match", [
    (dict(corridor_width=5), "at least 6"),
    (dict(corridor_turns=3, corridor_width=8, corridor_length=(20, 40)), "needs at least"),
    (dict(num_rooms=11), "num_rooms"),
    (dict(num_rooms=1), "num_rooms"),
    (dict(room_size=(10, 12), corridor_width=8), "room_size"),
    (dict(corridor_turns=(3, 1)), "lo 3 > hi 1"),
    (dict(obstacles="many"), "obstacles"),
])
def test_spec_that_cannot_be_met_raises(spec, match):
  with pytest.raises(ValueError, match=match):
    G.generate_text(0, **spec)


def test_corridor_zones_of_shipped_maps():
  # the maps' own comments: corridor.txt zone 0 -> 1; maze.txt A->B 0 -> 3, B->C 2 -> 1
  assert G.corridor_zones("corridor") == [(0, 1)]
  assert G.corridor_zones("maze") == [(0, 3), (2, 1)]
  assert G.corridor_zones(load_map("room")) == []
  assert G.corridors_in_comment(open(load_map("maze").source).read()) is None


def test_corridor_zones_without_parcel_and_strictness():
  text = """\
##################
#......##........#
#......HH::::HH..#
#......HH::::HH..#
#......##........#
#......##::::H...#
#......##::::H...#
##################
"""
  lay = parse_map(text)
  with pytest.raises(ValueError, match=r"corridor at row 5 col 9 holds zones \[2\]"):
    G.corridor_zones(lay)
  assert G.corridor_zones(lay, strict=False) == [(0, 1)]
  assert G.corridor_pieces(lay) == [(0, 1), (2,)]  # the dead end keeps its one zone


def test_cli_writes_n_maps(tmp_path):
  out = tmp_path / "gen"
  rc = G.main(["--out", str(out), "--count", "3", "--seed", "40",
               "--spec", "num_rooms=3", "corridor_turns=1,2"])
  assert rc == 0
  files = sorted(os.listdir(out))
  assert files == ["map_40.txt", "map_41.txt", "map_42.txt"]
  for f in files:
    seed = int(f[4:-4])
    text = (out / f).read_text()
    assert text == G.generate_text(seed, num_rooms=3, corridor_turns=(1, 2))
    check_map(text, dict(num_rooms=3, corridor_turns=(1, 2)))
  with pytest.raises(SystemExit):
    G.main(["--out", str(out), "--spec", "bogus=1"])


# --------------------------------------------------------------------------------------------
# the held-out maps
# --------------------------------------------------------------------------------------------

HELDOUT_SHAPES = {  # seed -> (turns, width): straight, one turn, three turns, wide
    9001: (0, 6), 9002: (1, 6), 9003: (3, 6), 9004: (2, 8)}


def test_heldout_maps():
  files = sorted(p.name for p in HELDOUT.glob("*.txt"))
  assert files == [f"map_{s}.txt" for s in HELDOUT_SHAPES]
  for seed, (turns, width) in HELDOUT_SHAPES.items():
    assert seed in G.HELDOUT_SEEDS
    text = (HELDOUT / f"map_{seed}.txt").read_text()
    spec = json.loads(re.search(r"^; spec (.*)$", text, re.M).group(1))
    r = check_map(text, spec)
    (c,) = r["corridors"]
    assert (c["turns"], c["width"]) == (turns, width)
    assert sorted((c["za"], c["zb"])) == [0, 1]
    # the files are what the generator makes of their header (reproducible); if the generator
    # changes on purpose, keep these files as they are: they are fixed held-out data
    assert text == G.generate_text(seed, **spec), f"map_{seed}.txt differs from its seed"


def test_corridor_env_builds_on_heldout_map():
  # no jit: building the env computes the fields between the two zones
  path = str(HELDOUT / "map_9001.txt")
  (a, b), = G.corridor_zones(path)
  env = relay_mjx.make_env("corridor", map=path, lesson=1, start_zone=a, goal_zone=b)
  lay = env.layout
  start = np.asarray(env._start_xy)
  np.testing.assert_allclose(start, lay.zone_center(a), atol=1e-6)
  # the parcel fits at the start zone's centre and the goal zone is reachable from it
  assert lay.clearance()[tuple(lay.xy_to_cell(start))] >= PARCEL_CLEARANCE
  dist = np.asarray(env.fields.dist[0])
  assert dist[tuple(lay.xy_to_cell(start))] < fields.UNREACHABLE
  assert (dist[lay.handover_zone == b] == 0).all()
