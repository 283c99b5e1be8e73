"""Skills on maps they never saw: generated held-out maps and the shipped maps, every relay leg.

    python benchmarks/transfer.py --kind room|corridor|standby [--policies room_l3,room_l3_gen]
        [--heldout-seeds 9200-9299] [--episodes N] [--set env.KEY=VALUE ...]
        [--out results/transfer_<kind>_<device>.json]

Each policy runs every task its skill has in a relay on each map (``env.relay_legs=True``: the
room legs P -> first zone and last zone -> T; the corridor legs zone -> zone; the standby tasks
at every boundary between two legs), through
``relay_mjx.evaluate.evaluate_maps`` (one batch of maps per folder, ``--episodes`` per task, the
same seed for every policy; ``--set`` changes the env for every policy alike, e.g.
``env.episode_length=1000``; the policy name ``heuristic`` is the heuristic pusher of a room or
corridor, a reference of what the maps allow, ``heuristic_walls`` the one that slides along
walls, ``heuristic_walls_noisy`` that one with noise in its sampled action; ``--sample``: every
policy acts with its sampled action, SAC's own policy, instead of its mean), on two sets:

- ``heldout``: maps the generator makes from seeds in `HELDOUT_SEEDS` (9200-9299 by default;
  no config trains or tunes on 9000-9999), written to a temporary folder and recorded by seed;
- ``shipped``: ``maps/corridor.txt`` and ``maps/maze.txt`` (and ``maps/room.txt`` for the room
  skill: its one leg is P -> T).

The file holds per policy and set the pooled success with its 95% CI and per-map results, and is
rewritten after every row. ``--picture N`` (default 4) draws the first N held-out maps with one
episode of each policy on each (``results/transfer_<kind>_<device>.png``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

from relay_mjx import provenance
from relay_mjx.agents.heuristic import PUSHERS
from relay_mjx.evaluate import evaluate_maps
from relay_mjx.maps.generate import HELDOUT_SEEDS, generate_text
from relay_mjx.maps.sets import generated_seeds
from relay_mjx.shipped import REPO

SHIPPED = ("corridor", "maze")


def write_maps(folder: str, seeds) -> list[str]:
  os.makedirs(folder, exist_ok=True)
  out = []
  for s in seeds:
    path = os.path.join(folder, f"map_{s}.txt")
    with open(path, "w", encoding="utf-8") as f:
      f.write(generate_text(s))
    out.append(path)
  return out


def main(argv=None) -> dict:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--kind", required=True, choices=("room", "corridor", "standby"))
  p.add_argument("--policies", default=None,
                 help="names under results/policies, or heuristic / heuristic_walls (default: "
                      "KIND's single-map and _gen ones)")
  p.add_argument("--heldout-seeds", default="9200-9299")
  p.add_argument("--episodes", type=int, default=16, help="episodes per task of each map")
  p.add_argument("--set", dest="overrides", action="append", default=[], metavar="env.KEY=VALUE",
                 help="an env setting for every policy's evaluation (repeatable)")
  p.add_argument("--sample", action="store_true",
                 help="every policy acts with its sampled action (default: its mean)")
  p.add_argument("--out", default=None)
  p.add_argument("--picture", type=int, default=4, help="held-out maps drawn (0: none)")
  p.add_argument("--picture-only", action="store_true",
                 help="only draw the picture into the existing --out file's results (its "
                      "'picture' entry gets its own provenance)")
  a = p.parse_args(argv)
  seeds = generated_seeds(f"gen:{a.heldout_seeds}")
  if any(s not in HELDOUT_SEEDS for s in seeds):
    p.error(f"--heldout-seeds must lie in {HELDOUT_SEEDS.start}-{HELDOUT_SEEDS.stop - 1}")
  single = dict(room="room_l3", corridor="corridor_l2", standby="standby")[a.kind]
  names = (a.policies or f"{single},{single}_gen").split(",")
  pol_dir = os.path.join(REPO, "results", "policies")
  if any(n in PUSHERS for n in names) and a.kind == "standby":
    p.error("the heuristic pusher has no standby task: use --policies standby,standby_gen")
  names = [n for n in names if n in PUSHERS or os.path.isdir(os.path.join(pol_dir, n))]
  if not names:
    p.error("none of the policies is published under results/policies")
  prov = provenance.provenance(" ".join(["python benchmarks/transfer.py"]
                                        + (argv if argv is not None else sys.argv[1:])))
  import jax
  out = a.out or os.path.join(REPO, "results", f"transfer_{a.kind}_"
                              f"{'cpu' if jax.devices()[0].platform == 'cpu' else 'gpu'}.json")
  shipped = ("room",) * (a.kind == "room") + SHIPPED
  payload = dict(name=f"transfer_{a.kind}", kind=a.kind, episodes_per_task=a.episodes,
                 heldout_seeds=[seeds.start, seeds.stop - 1], shipped=list(shipped),
                 actions="sampled" if a.sample else "mean",
                 overrides=list(a.overrides),
                 policies={}, method=__doc__.split("\n\n", 2)[2].strip(), **prov)
  overrides = ["env.relay_legs=True", *a.overrides]
  run_of = lambda n: f"{n}:{a.kind}" if n in PUSHERS else os.path.join(pol_dir, n)
  with tempfile.TemporaryDirectory() as tmp:
    sets = dict(heldout=os.path.join(tmp, "heldout"), shipped=os.path.join(tmp, "shipped"))
    write_maps(sets["heldout"], seeds)
    os.makedirs(sets["shipped"])
    for m in shipped:
      with open(os.path.join(REPO, "maps", m + ".txt"), encoding="utf-8") as f, open(
          os.path.join(sets["shipped"], m + ".txt"), "w", encoding="utf-8") as g:
        g.write(f.read())
    if a.picture_only:
      import json
      with open(out, encoding="utf-8") as f:
        payload = json.load(f)
      names = list(payload["policies"])
    for name in names if not a.picture_only else ():
      payload["policies"][name] = {}
      for split, folder in sets.items():
        t = time.time()
        r = evaluate_maps(run_of(name), folder, episodes=a.episodes, seed=0,
                          overrides=overrides, log=lambda *_: None, sample=a.sample)
        row = dict(pooled=r["pooled"], maps=r["maps"], errors=r["errors"],
                   wall_time_s=time.time() - t)
        payload["policies"][name][split] = row
        pl = r["pooled"]
        print(f"[transfer] {a.kind} {name} on {split}: pooled success {pl['success']:.3f} "
              f"({pl['success_ci95'][0]:.3f}-{pl['success_ci95'][1]:.3f}), {pl['episodes']} "
              f"episodes on {pl['maps']} maps, {len(r['errors'])} map(s) without the task "
              f"({time.time() - t:.0f} s)", flush=True)
        provenance.write_json(out, payload)  # after every row
    if a.picture:
      maps = sorted(os.listdir(sets["heldout"]))[:a.picture]
      payload["picture"] = picture([os.path.join(sets["heldout"], m) for m in maps],
                                   [run_of(n) for n in names],
                                   os.path.splitext(out)[0] + ".png", overrides, a.sample)
      if a.picture_only:
        payload["picture"]["provenance"] = prov
      provenance.write_json(out, payload)
  return payload


def picture(map_paths, runs, png: str, overrides=("env.relay_legs=True",),
            sample: bool = False) -> dict:
  """One episode of each policy (columns) on each map (rows), every relay leg of its skill:
  the map from above, the parcel's path (orange) and the robot's (blue dashes); ``sample``:
  sampled actions, else the mean."""
  import jax
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  import numpy as np

  from relay_mjx import render
  from relay_mjx.envs import make_env
  from relay_mjx.evaluate import _prepare
  from relay_mjx.training.rollout import trace_policy
  fig, axes = plt.subplots(len(map_paths), len(runs), figsize=(4 * len(runs),
                                                                3.6 * len(map_paths)),
                           squeeze=False)
  drawn = []
  for j, run in enumerate(runs):
    policy, cfg, _ = _prepare(run, None, list(overrides))
    act = policy.sample if sample else policy
    for i, path in enumerate(map_paths):
      env = make_env(cfg.env_kind, map=path, config=cfg.env).for_evaluation()
      tr = trace_policy(env, act, jax.random.PRNGKey(i), 1, sample=sample)
      done = np.asarray(tr["done"][0])
      t = int(np.argmax(done)) + 1 if done.any() else done.shape[0]
      ax = axes[i, j]
      render.plot_layout(env.layout, ax)
      render.plot_trajectory(ax, np.asarray(tr["parcel_xy"][0, :t]),
                             np.asarray(tr["robot_xy"][0, :t]))
      ok = bool(tr["success"][0])
      # two short lines: one long line was cut off at the panel's edge
      ax.set_title(f"{os.path.basename(run)}\n{os.path.basename(path)}: "
                   f"{'delivered' if ok else 'not delivered'} in {t} steps", fontsize=8)
      drawn.append(dict(policy=os.path.basename(run), map=os.path.basename(path), success=ok,
                        steps=t))
  fig.tight_layout()
  fig.savefig(png, dpi=80)
  plt.close(fig)
  return dict(file=os.path.relpath(png, REPO), episodes=drawn)


if __name__ == "__main__":
  main()
