"""Harvest and pre-train the Affordance Net alone (no SAC): held-out metrics into results/.

  python benchmarks/affordance_pretrain.py [--config corridor_l2] [--lesson 1]
      [--set affordance.KEY=VALUE ...] [--out results/affordance.json] [--save DIR]

Runs what ``train.py`` runs before SAC starts (`relay_mjx.training.harvest`: rollouts of the
heuristic and the room policy with exploration noise, K-step labels, cross-entropy fit) and
writes accuracy, balanced accuracy, ROC AUC on held-out rollouts and the class counts, with
provenance. ``--save DIR`` keeps the net, for ``--set affordance.init_from=DIR``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from relay_mjx import provenance  # noqa: E402
from relay_mjx.agents.policy import make_affordance  # noqa: E402
from relay_mjx.envs import lesson_config, make_env  # noqa: E402
from relay_mjx.training import config as C  # noqa: E402
from relay_mjx.training import harvest as H  # noqa: E402
from relay_mjx.training.loop import _resolve  # noqa: E402


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--config", default="corridor_l2")
  p.add_argument("--lesson", type=int, default=None, help="default: the config's first lesson")
  p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--out", default="results/affordance.json")
  p.add_argument("--save", default=None)
  a = p.parse_args(argv)
  argv = sys.argv[1:] if argv is None else argv
  cfg = C.apply_overrides(C.load(a.config), a.set)
  with cfg.unlocked():
    cfg.affordance.enabled = True
  lesson = a.lesson or (tuple(cfg.curriculum.lessons) or (cfg.env.lesson,))[0]
  env = make_env(cfg.env_kind, config=lesson_config(cfg.env_kind, cfg.env, lesson))
  aff = make_affordance(cfg, {}, env)
  prov = provenance.provenance(" ".join(["python", "benchmarks/affordance_pretrain.py", *argv]))
  key = jax.random.PRNGKey(a.seed)
  t0 = time.time()
  data, counts = H.harvest(env, aff, cfg.affordance, jax.random.fold_in(key, 1), resolve=_resolve)
  t_h = time.time() - t0
  params, rep = H.pretrain(aff, aff.init(jax.random.fold_in(key, 0xA0)), data, cfg.affordance,
                           jax.random.fold_in(key, 2))
  rep.update(name="affordance", config_name=cfg.name, lesson=lesson, map=str(env.config.map),
             harvest=counts, harvest_s=t_h, horizon=int(cfg.affordance.horizon),
             margin=float(cfg.affordance.margin), wall_time_s=time.time() - t0,
             affordance_config=json.loads(cfg.affordance.to_json_best_effort()), seeds=[a.seed],
             **prov)
  provenance.write_json(a.out, rep)
  if a.save:
    H.save_net(os.path.join(a.save, "affordance"), params, dict(name=cfg.name))
  print(f"wrote {a.out}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
