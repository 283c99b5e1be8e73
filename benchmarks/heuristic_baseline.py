"""Success of the heuristic pusher on every lesson, written to results/heuristic_baseline.json.

  python benchmarks/heuristic_baseline.py [--episodes N] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax

from relay_mjx import make_env, provenance
from relay_mjx.agents.heuristic import make_heuristic
from relay_mjx.training.rollout import evaluate_policy, wilson_ci

LESSONS = [("room", 1), ("room", 2), ("room", 3), ("corridor", 1), ("corridor", 2)]


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--episodes", type=int, default=256)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "results",
                                               "heuristic_baseline.json"))
  a = p.parse_args(argv)
  rows = []
  t_all = time.time()
  # provenance of the code that runs: taken before the runs, not after
  prov = provenance.provenance(" ".join(["python", "benchmarks/heuristic_baseline.py"] + (
      argv if argv is not None else sys.argv[1:])))
  for kind, lesson in LESSONS:
    t = time.time()
    env = make_env(kind, lesson=lesson)
    r = evaluate_policy(env, make_heuristic(env), jax.random.PRNGKey(a.seed), a.episodes)
    lo, hi = wilson_ci(float(r["success"].sum()), a.episodes)
    rows.append(dict(name=f"{kind}_l{lesson}", env=kind, lesson=lesson, map=env.config.map,
                     success=float(r["success"].mean()), success_ci95=[lo, hi],
                     episodes=a.episodes, episode_length=int(env.config.episode_length),
                     mean_length=float(r["length"].mean()), mean_return=float(r["return"].mean()),
                     nonfinite=int(r["nonfinite"].sum()), wall_time_s=time.time() - t))
    print(f"{kind} lesson {lesson}: success {rows[-1]['success']:.3f} "
          f"[{lo:.3f}, {hi:.3f}] ({time.time() - t:.0f} s)", flush=True)
  provenance.write_json(a.out, dict(
      name="heuristic_baseline", policy="relay_mjx.agents.heuristic.make_heuristic (defaults)",
      seeds=[a.seed], lessons=rows, wall_time_s=time.time() - t_all, **prov))
  return 0


if __name__ == "__main__":
  sys.exit(main())
