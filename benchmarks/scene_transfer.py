"""Success of published policies in two scenes: a base scene and a changed one.

  python benchmarks/scene_transfer.py [--policies room_l1,room_l2,room_l3]
      [--base env.scene.max_geom_pairs=-1 ...] [--set env.scene.max_geom_pairs=4 ...]
      [--episodes N] [--out F]

Answers "does a speed setting of the scene (the geom-pair cap, shorter wall boxes) change what a
trained policy does?": each policy under results/policies/ is evaluated on the same episode
starts (same seed) with ``--base`` and with ``--set`` laid over its saved env settings (by
default: merged walls without the cap, and the capped short-wall scene), and the file records
both success rates with their 95% intervals and the scene each policy was trained in.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from relay_mjx import provenance
from relay_mjx.evaluate import evaluate_run

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
DEFAULT_BASE = ["env.scene.max_geom_pairs=-1", "env.scene.wall_max_cells=0"]
DEFAULT_SET = ["env.scene.max_geom_pairs=4", "env.scene.wall_max_cells=6"]


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--policies", default="room_l1,room_l2,room_l3",
                 help="comma list of names under results/policies/")
  p.add_argument("--base", dest="base", action="append", default=None,
                 metavar="env.KEY=VALUE", help=f"the base scene (default: {DEFAULT_BASE})")
  p.add_argument("--set", dest="overrides", action="append", default=None,
                 metavar="env.KEY=VALUE", help=f"the changed scene (default: {DEFAULT_SET})")
  p.add_argument("--episodes", type=int, default=256)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--out", default=os.path.join(ROOT, "results", "scene_transfer.json"))
  a = p.parse_args(argv)
  base, overrides = a.base or DEFAULT_BASE, a.overrides or DEFAULT_SET
  prov = provenance.provenance(" ".join(["python", "benchmarks/scene_transfer.py"] + (
      argv if argv is not None else sys.argv[1:])))
  rows, t_all = [], time.time()
  for name in (x.strip() for x in a.policies.split(",") if x.strip()):
    run = os.path.join(ROOT, "results", "policies", name)
    with open(os.path.join(run, "relay_mjx.json"), encoding="utf-8") as f:
      meta = json.load(f)
    row = dict(policy=name, trained_scene=meta["config"]["env"]["scene"],
               trained_at=meta.get("commit"))
    for tag, ov in (("base_scene", base), ("changed_scene", overrides)):
      t = time.time()
      r = evaluate_run(run, episodes=a.episodes, seed=a.seed, overrides=ov)
      row[tag] = dict(success=r["success"], success_ci95=r["success_ci95"],
                      mean_length=r["length"], mean_return=r["return"],
                      nonfinite=r["nonfinite"], wall_time_s=time.time() - t)
      print(f"{name} {tag}: success {r['success']:.3f} {r['success_ci95']} "
            f"({time.time() - t:.0f} s)", flush=True)
    row["success_change"] = row["changed_scene"]["success"] - row["base_scene"]["success"]
    rows.append(row)
  provenance.write_json(a.out, dict(
      name="scene_transfer", base=base, overrides=overrides, episodes=a.episodes, seed=a.seed,
      policies=rows, wall_time_s=time.time() - t_all, **prov))
  return 0


if __name__ == "__main__":
  sys.exit(main())
