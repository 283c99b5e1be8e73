"""`python -m relay_mjx.evaluate --maps DIR`: every map of a folder, per map and pooled, and a
malformed map reported by name while the others are evaluated."""

from __future__ import annotations

import json
import os

from relay_mjx.evaluate import main as evaluate_main
from relay_mjx.training.config import REPO

ROOM_L1 = os.path.join(REPO, "results", "policies", "room_l1")


def _room(w: int, h: int, p: tuple[int, int], t: tuple[int, int]) -> str:
  rows = ["#" * w] + ["#" + "." * (w - 2) + "#" for _ in range(h - 2)] + ["#" * w]
  grid = [list(r) for r in rows]
  grid[p[0]][p[1]], grid[t[0]][t[1]], grid[2][2] = "P", "T", "0"
  return "\n".join("".join(r) for r in grid) + "\n"


def test_evaluate_maps_reports_each_map_pooled_and_the_broken_one(tmp_path, capsys):
  d = tmp_path / "maps"
  d.mkdir()
  (d / "a_small.txt").write_text(_room(22, 18, (9, 6), (9, 15)))
  (d / "b_wide.txt").write_text(_room(30, 16, (8, 8), (8, 22)))
  (d / "c_broken.txt").write_text("#####\n#.P.#\n#.T.\n#####\n")  # a ragged, open border
  out = tmp_path / "r.json"
  rc = evaluate_main(["--run", ROOM_L1, "--maps", str(d), "--episodes", "6", "--out", str(out)])
  assert rc == 0
  text = capsys.readouterr().out
  assert "c_broken.txt: error:" in text and "1 map(s) failed: c_broken.txt" in text
  r = json.loads(out.read_text())
  assert sorted(r["maps"]) == ["a_small.txt", "b_wide.txt"] and list(r["errors"]) == [
      "c_broken.txt"]
  assert r["pooled"]["episodes"] == 12 and r["pooled"]["maps"] == 2
  wins = sum(m["success"] * m["episodes"] for m in r["maps"].values())
  assert abs(r["pooled"]["success"] - wins / 12) < 1e-6
  lo, hi = r["pooled"]["success_ci95"]
  assert 0.0 <= lo <= r["pooled"]["success"] <= hi <= 1.0
  assert r["commit"] and r["command"]


def test_evaluate_maps_needs_a_folder_of_maps(tmp_path, capsys):
  assert evaluate_main(["--run", ROOM_L1, "--maps", str(tmp_path / "none")]) == 2
  assert "no such folder" in capsys.readouterr().err
  assert evaluate_main(["--run", ROOM_L1, "--maps", str(tmp_path)]) == 2
  assert "holds no *.txt map" in capsys.readouterr().err


def test_the_heuristic_evaluates_as_a_run_and_a_kind_it_cannot_push_is_one_line(tmp_path,
                                                                                 capsys):
  # `--run heuristic:room`: the heuristic pusher where a trained policy would be (the transfer
  # benchmark's reference row); on an open room it delivers, within the env's own episode length
  d = tmp_path / "maps"
  d.mkdir()
  (d / "open.txt").write_text(_room(22, 18, (9, 6), (9, 15)))
  out = tmp_path / "h.json"
  assert evaluate_main(["--run", "heuristic:room", "--maps", str(d), "--episodes", "4",
                        "--out", str(out)]) == 0
  r = json.loads(out.read_text())
  assert r["run"] == "heuristic:room" and r["lesson"] == 3
  m = r["maps"]["open.txt"]
  assert m["episodes"] == 4 and m["success"] >= 0.75, m
  assert m["length"] < 250  # each success ended its episode early
  capsys.readouterr()
  assert evaluate_main(["--run", "heuristic:standby", "--maps", str(d)]) == 2
  err = capsys.readouterr().err.strip().splitlines()
  assert err == ["relay_mjx.evaluate: error: the heuristic pushes (room, corridor), not "
                 "'standby'"], err
