"""The relay on every map of some folders, for one or more variants of its skills (the
heuristic in every role with each variant of the standby heuristic, or named skills), on the
same episode starts.

    python benchmarks/relay_sweep.py --maps maps/heldout_relay maps/heldout_relay_b \
        [--episodes 64] [--variants before,after] [--patience STEPS] \
        [--out results/relay_heuristic_standby_fix_cpu.json]

Variants of `relay_mjx.agents.heuristic.make_standby_heuristic`:
- ``after``: today's heuristic (its defaults);
- ``before``: ``cross_clear=inf, slide=False``, the heuristic before it could cross the route
  far ahead of the parcel or slide along it (docs/relay.md, "Held-out maps");
- ``policy:NAME``: the learned standby policy ``results/policies/NAME`` (sampled, as the relay
  CLI runs it) in place of the heuristic standby;
- ``skills:ROOM/CORRIDOR/STANDBY``: any skills, as the relay CLI's ``--room ROOM --corridor
  CORRIDOR --standby STANDBY`` (policy names under results/policies, ``heuristic``, or a
  pusher such as ``heuristic_walls``), in the order of the relay table's skills column.

Except under ``skills:``, the room and corridor pushers are `make_heuristic`, as in the relay
CLI's ``--heuristic``. The file holds, per map and variant, the report row of
`relay_mjx.relay.run.summarise` (success with its 95% CI, time to delivery, handovers,
collisions, interference, wait steps), and per folder and variant the pooled success. It is
rewritten after every row; ``--resume`` keeps the rows of an earlier file of the same episodes,
seed and handover patience. ``--patience``: the relay's ``handover_patience`` (default: the
relay config's; 0: a parcel waits at a zone for ever, as every relay did before the rule; files
without the field are of 0).
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import json
import os
import sys
import time

import jax

from relay_mjx import compile_cache, provenance
from relay_mjx.envs.relay import RelayEnv
from relay_mjx.maps.layout import MapError, load_map
from relay_mjx.relay.route import NoRelay, derive_route
from relay_mjx.relay.run import (_bind_heuristics, evaluate_relay, heuristic_skills,
                                 relay_env_config, summarise)
from relay_mjx.shipped import REPO
from relay_mjx.training.rollout import pooled_success

VARIANTS = {"after": {}, "before": dict(cross_clear=float("inf"), slide=False)}


def skills_for(variant: str):
  if variant.startswith(("skills:", "policy:")):  # named skills: ROOM/CORRIDOR/STANDBY
    from relay_mjx.relay.run import trained_skills
    form, arg = variant.split(":", 1)
    names = arg.split("/") if form == "skills" else ["heuristic", "heuristic", arg]
    if len(names) != 3 or not all(names):
      raise ValueError(f"{variant}: give the skills as skills:ROOM/CORRIDOR/STANDBY")
    return trained_skills(os.path.join(REPO, "results", "policies"),
                          dict(zip(("room", "corridor", "standby"), names)))
  sk = heuristic_skills(**VARIANTS[variant])
  return dataclasses.replace(sk, sources=dict(sk.sources, standby=f"heuristic ({variant})"))


def main(argv=None) -> dict:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--maps", nargs="+", required=True,
                 help="folders of map files (their map_*.txt) or map files; rows are pooled by "
                      "folder (a file's own folder)")
  p.add_argument("--episodes", type=int, default=64)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--variants", default="before,after")
  p.add_argument("--out", default="results/relay_heuristic_standby_fix_cpu.json")
  p.add_argument("--resume", action="store_true")
  p.add_argument("--patience", type=int, default=None, metavar="STEPS",
                 help="the relay's handover_patience (default: its config's; 0: wait for ever)")
  a = p.parse_args(argv)
  try:
    rcfg = relay_env_config(a.patience)
  except ValueError as e:  # a negative patience
    p.error(f"--patience: {e}")
  patience = int(rcfg.handover_patience)
  variants = [v for v in a.variants.split(",") if v]
  bad = sorted(v for v in variants if v not in VARIANTS
               and not v.startswith(("policy:", "skills:")))
  if bad or not variants:
    p.error(f"--variants: unknown {bad}; choose from {sorted(VARIANTS)}, policy:NAME or "
            "skills:ROOM/CORRIDOR/STANDBY")
  if a.episodes < 1:
    p.error("--episodes must be at least 1")
  compile_cache.enable()
  prov = provenance.provenance(" ".join(["python benchmarks/relay_sweep.py"] + (
      argv if argv is not None else sys.argv[1:])))
  maps: dict[str, list[str]] = {}
  for m in a.maps:
    files = [m] if os.path.isfile(m) else sorted(glob.glob(os.path.join(m, "map_*.txt")))
    if not files:
      p.error(f"--maps: {m} is neither a map file nor a folder with map_*.txt")
    group = os.path.basename(os.path.normpath(os.path.dirname(m) if os.path.isfile(m) else m))
    maps.setdefault(group, []).extend(f for f in files if f not in maps.get(group, []))
  from relay_mjx.training.checkpoint import CheckpointError
  try:
    skills = {v: skills_for(v) for v in variants}
  except (CheckpointError, ValueError) as e:
    p.error(f"--variants: {e}")
  digests = {v: dict(sk.digests) for v, sk in skills.items()}
  done: dict = {}
  if a.resume and os.path.exists(a.out):
    with open(a.out, encoding="utf-8") as f:
      old = json.load(f)
    if (old.get("episodes") == a.episodes and old.get("seed") == a.seed
        and old.get("handover_patience", 0) == patience):
      done = _same_policies(old, digests)
  payload = dict(name="relay_sweep", episodes=a.episodes, seed=a.seed,
                 handover_patience=patience, variants={
      v: VARIANTS.get(v, "learned") for v in variants}, policy_digests=digests,
      folders={g: [os.path.basename(f) for f in fs] for g, fs in maps.items()}, maps=done)
  key = jax.random.PRNGKey(a.seed)
  for group, files in maps.items():
    for path in files:
      name = f"{group}/{os.path.basename(path)}"
      row = payload["maps"].setdefault(name, {})
      try:
        layout = load_map(path)
        route = derive_route(layout)
      except (MapError, NoRelay) as e:
        row["error"] = str(e)
        print(f"[sweep] {name}: {e}")
        continue
      for v in variants:
        if v in row:
          continue
        t = time.time()
        env = RelayEnv(layout, route, skills[v].configs, rcfg)
        sk = _bind_heuristics(env, skills[v])
        res = summarise(evaluate_relay(env, sk.act, key, a.episodes))
        # each row names where it ran: a resumed file can hold rows of several machines
        row[v] = dict(res, wall_time_s=time.time() - t, device=prov["device"],
                      commit=prov["commit"])
        print(f"[sweep] {name} {v}: success {res['success']:.3f}, wait "
              f"{res['wait_steps']:.0f} steps, handovers {res['handovers']:.2f} (forced "
              f"{res['forced_handovers']:.2f}) "
              f"({time.time() - t:.0f} s)", flush=True)
        payload["pooled"] = {g: {vv: pooled_success(
            r[vv] for f, r in payload["maps"].items() if f.startswith(g + "/") and vv in r)
            for vv in variants} for g in maps}
        provenance.write_json(a.out, dict(payload, **prov))
  return payload


def _same_policies(old: dict, digests: dict) -> dict:
  """The map rows of an earlier sweep ``old`` whose variants ran the policies of ``digests``
  (variant -> skill -> `policy_digest`): a variant whose policy was republished since runs
  again. A file written before sweeps recorded digests keeps its rows."""
  was = old.get("policy_digests")
  keep = lambda v: was is None or was.get(v) == digests.get(v)
  # rows from before rows named their machine ran on the file's
  stamp = lambda r: dict(r, device=r.get("device", old.get("device")),
                         commit=r.get("commit", old.get("commit")))
  return {m: {k: (r if k == "error" else stamp(r)) for k, r in row.items()
              if k == "error" or keep(k)}
          for m, row in old.get("maps", {}).items()}


if __name__ == "__main__":
  main()
