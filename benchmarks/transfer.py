"""Skills on maps they never saw: generated held-out maps and the shipped maps, every relay leg.

    python benchmarks/transfer.py --kind room|corridor [--policies room_l3,room_l3_gen]
        [--heldout-seeds 9200-9299] [--episodes N] [--out results/transfer_<kind>_<device>.json]

Each policy runs every task its skill has in a relay on each map (``env.relay_legs=True``: the
room legs P -> first zone and last zone -> T; the corridor legs zone -> zone), through
``relay_mjx.evaluate.evaluate_maps`` (one batch of maps per folder, ``--episodes`` per task, the
same seed for every policy), on two sets:

- ``heldout``: maps the generator makes from seeds in `HELDOUT_SEEDS` (9200-9299 by default;
  no config trains or tunes on 9000-9999), written to a temporary folder and recorded by seed;
- ``shipped``: ``maps/corridor.txt`` and ``maps/maze.txt`` (and ``maps/room.txt`` for the room
  skill: its one leg is P -> T).

The file holds per policy and set the pooled success with its 95% CI and per-map results, and is
rewritten after every row.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

from relay_mjx import provenance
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
  p.add_argument("--kind", required=True, choices=("room", "corridor"))
  p.add_argument("--policies", default=None,
                 help="names under results/policies (default: KIND's single-map and _gen ones)")
  p.add_argument("--heldout-seeds", default="9200-9299")
  p.add_argument("--episodes", type=int, default=16, help="episodes per task of each map")
  p.add_argument("--out", default=None)
  a = p.parse_args(argv)
  seeds = generated_seeds(f"gen:{a.heldout_seeds}")
  if any(s not in HELDOUT_SEEDS for s in seeds):
    p.error(f"--heldout-seeds must lie in {HELDOUT_SEEDS.start}-{HELDOUT_SEEDS.stop - 1}")
  single = "room_l3" if a.kind == "room" else "corridor_l2"
  names = (a.policies or f"{single},{single}_gen").split(",")
  pol_dir = os.path.join(REPO, "results", "policies")
  names = [n for n in names if os.path.isdir(os.path.join(pol_dir, n))]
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
                 policies={}, method=__doc__.split("\n\n", 2)[2].strip(), **prov)
  with tempfile.TemporaryDirectory() as tmp:
    sets = dict(heldout=os.path.join(tmp, "heldout"), shipped=os.path.join(tmp, "shipped"))
    write_maps(sets["heldout"], seeds)
    os.makedirs(sets["shipped"])
    for m in shipped:
      with open(os.path.join(REPO, "maps", m + ".txt"), encoding="utf-8") as f, open(
          os.path.join(sets["shipped"], m + ".txt"), "w", encoding="utf-8") as g:
        g.write(f.read())
    for name in names:
      payload["policies"][name] = {}
      for split, folder in sets.items():
        t = time.time()
        r = evaluate_maps(os.path.join(pol_dir, name), folder, episodes=a.episodes, seed=0,
                          overrides=["env.relay_legs=True"], log=lambda *_: None)
        row = dict(pooled=r["pooled"], maps=r["maps"], errors=r["errors"],
                   wall_time_s=time.time() - t)
        payload["policies"][name][split] = row
        pl = r["pooled"]
        print(f"[transfer] {a.kind} {name} on {split}: pooled success {pl['success']:.3f} "
              f"({pl['success_ci95'][0]:.3f}-{pl['success_ci95'][1]:.3f}), {pl['episodes']} "
              f"episodes on {pl['maps']} maps, {len(r['errors'])} map(s) without the task "
              f"({time.time() - t:.0f} s)", flush=True)
        provenance.write_json(out, payload)  # after every row
  return payload


if __name__ == "__main__":
  main()
