"""Corridor policies on corridors they were and were not trained on: shipped and held-out maps.

  python benchmarks/corridor_transfer.py [--policies corridor_l2,corridor_l2_noaff]
      [--heldout maps/heldout] [--episodes N] [--out F]

Each corridor of each map (its two handover zones, from `relay_mjx.maps.generate.corridor_zones`,
pushed in the direction a parcel from ``P`` would go) is one case: the shipped straight corridor
(lesson 1's), the maze's long corridor (lesson 2's) and its short B-C corridor (trained on by no
lesson), and every corridor of the held-out maps (``maps/heldout/``: generator seeds no config
trains or tunes on). Each published policy and the heuristic pusher run the same episode starts
(same seed) from the start zone, with the episode length of lesson 2; the file records success
with its 95% interval, mean length and return per case.
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import time

import jax

from relay_mjx import provenance
from relay_mjx.agents.heuristic import make_heuristic
from relay_mjx.envs import make_env
from relay_mjx.evaluate import evaluate_run
from relay_mjx.maps.generate import corridor_zones
from relay_mjx.maps.layout import load_map
from relay_mjx.training.rollout import evaluate_policy, wilson_ci

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
EPISODE_LENGTH = 800  # corridor lesson 2's


def cases(heldout_dir: str) -> list[dict]:
  """(map, start zone, goal zone, shipped or held out) of every corridor to push through."""
  out = [dict(map="corridor", start_zone=0, goal_zone=1, split="shipped", note="lesson 1"),
         dict(map="maze", start_zone=0, goal_zone=3, split="shipped", note="lesson 2"),
         dict(map="maze", start_zone=2, goal_zone=1, split="shipped", note="no lesson")]
  for path in sorted(glob.glob(os.path.join(heldout_dir, "*.txt"))):
    for a, b in corridor_zones(load_map(path)):
      out.append(dict(map=os.path.relpath(path, ROOT), start_zone=a, goal_zone=b,
                      split="heldout", note=""))
  return out


def _map(case) -> str:
  """The case's map as make_env takes it: a shipped name, or the held-out file's path."""
  return os.path.join(ROOT, case["map"]) if case["split"] == "heldout" else case["map"]


def run_heuristic(case, episodes, seed):
  env = make_env("corridor", map=_map(case), lesson=2, start_zone=case["start_zone"],
                 goal_zone=case["goal_zone"], episode_length=EPISODE_LENGTH)
  r = evaluate_policy(env, make_heuristic(env), jax.random.PRNGKey(seed), episodes)
  lo, hi = wilson_ci(float(r["success"].sum()), episodes)
  return dict(success=float(r["success"].mean()), success_ci95=[lo, hi],
              length=float(r["length"].mean()), **{"return": float(r["return"].mean())},
              nonfinite=int(r["nonfinite"].sum()))


def run_policy(name, case, episodes, seed):
  mp = _map(case)
  run = name if os.path.isdir(name) else os.path.join(ROOT, "results", "policies", name)
  r = evaluate_run(run, map_file=mp, lesson=2,
                   episodes=episodes, seed=seed,
                   overrides=[f"env.start_zone={case['start_zone']}",
                              f"env.goal_zone={case['goal_zone']}",
                              f"env.episode_length={EPISODE_LENGTH}"])
  return {k: r[k] for k in ("success", "success_ci95", "length", "return", "nonfinite")}


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--policies", default="corridor_l2,corridor_l2_noaff",
                 help="comma list of names under results/policies/ or policy dirs (the "
                      "heuristic always runs)")
  p.add_argument("--skip-heuristic", action="store_true",
                 help="leave the heuristic out (it does not change when the policies do)")
  p.add_argument("--heldout", default=os.path.join(ROOT, "maps", "heldout"))
  p.add_argument("--episodes", type=int, default=1024)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--out", default=os.path.join(ROOT, "results", "corridor_transfer.json"))
  a = p.parse_args(argv)
  prov = provenance.provenance(" ".join(["python", "benchmarks/corridor_transfer.py"] + (
      argv if argv is not None else sys.argv[1:])))
  names = [x.strip() for x in a.policies.split(",") if x.strip()]
  rows, t_all = [], time.time()
  for case in cases(a.heldout):
    row = dict(case)
    for name in ([] if a.skip_heuristic else ["heuristic"]) + names:
      t = time.time()
      res = (run_heuristic(case, a.episodes, a.seed) if name == "heuristic"
             else run_policy(name, case, a.episodes, a.seed))
      row[name] = dict(res, wall_time_s=time.time() - t)
      print(f"{case['map']} {case['start_zone']}->{case['goal_zone']} {name}: success "
            f"{res['success']:.3f} ({time.time() - t:.0f} s)", flush=True)
    rows.append(row)
    provenance.write_json(a.out, dict(name="corridor_transfer", episodes=a.episodes,
                                      seeds=[a.seed], episode_length=EPISODE_LENGTH,
                                      policies=names, cases=rows, wall_time_s=time.time() - t_all,
                                      **prov))  # after every case: a cut run keeps what it ran
  return 0


if __name__ == "__main__":
  sys.exit(main())
