"""Agreement of the physics backends: published policies evaluated under MJX-JAX and MJX-Warp on
the same episode starts.

    python benchmarks/backend_agreement.py [--policies room_l1,room_l2,room_l3]
        [--episodes 256] [--seed 0] [--maps gen:0-15 [--maps-policies room_l3,corridor_l2]]
        [--out results/backend_agreement_<device>.json]

Each policy of ``--policies`` (names under results/policies) runs ``--episodes`` episodes of its
own task twice, with ``env.scene.impl=jax`` and ``env.scene.impl=warp`` (everything else as the
policy was trained, `relay_mjx.evaluate`), from the same key: the resets are the same, so
episode i starts from the same state under both backends and only the physics differs. Per
policy: each backend's success with its 95% Wilson CI, whether the two CIs overlap, and the
paired agreement (the share of episodes with the same outcome under both). The issue's rule:
MJX-Warp becomes the GPU default only if success is unchanged within the CIs on every policy.
``--maps SPEC`` adds each policy of ``--maps-policies`` on a batch of maps (`relay_mjx.maps.sets`
spec, every relay leg of its skill: ``env.relay_legs``), under ``NAME@SPEC``: there the walls are
a pool of boxes set into each env's physics model, the path that MJX-Warp's batched model fields
must carry. Needs warp-lang (pip install -e '.[warp]'); MJX-Warp also runs on a CPU, slowly.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from env_throughput import platform_name  # noqa: E402

from relay_mjx import provenance  # noqa: E402


def evaluate_both(run: str, episodes: int, seed: int, extra=()) -> dict:
  from relay_mjx.envs import make_env
  from relay_mjx.evaluate import _prepare
  from relay_mjx.sim.scene import size_warp_batch
  from relay_mjx.training.rollout import evaluate_policy, wilson_ci
  out, success = {}, {}
  for impl in ("jax", "warp"):
    t = time.perf_counter()
    policy, cfg, lesson = _prepare(run, None, [f"env.scene.impl={impl}", *extra])
    cfg.env = size_warp_batch(cfg.env, episodes)
    env = make_env(cfg.env_kind, config=cfg.env).for_evaluation()
    r = evaluate_policy(env, policy.apply, jax.random.PRNGKey(seed), episodes,
                        params=policy.params)
    ok = np.asarray(r["success"], bool)
    lo, hi = wilson_ci(float(ok.sum()), episodes)
    success[impl] = ok
    out[impl] = dict(success=float(ok.mean()), success_ci95=[lo, hi], episodes=episodes,
                     length=float(np.mean(r["length"])), nonfinite=int(np.sum(r["nonfinite"])),
                     wall_time_s=time.perf_counter() - t, lesson=lesson,
                     map=cfg.env.get("maps", "") or cfg.env.map)
    print(f"[agreement] {run} {impl}: success {ok.mean():.3f} ({lo:.3f}-{hi:.3f}), "
          f"{episodes} episodes, {out[impl]['wall_time_s']:.0f} s", flush=True)
  a, b = out["jax"]["success_ci95"], out["warp"]["success_ci95"]
  out["cis_overlap"] = bool(a[0] <= b[1] and b[0] <= a[1])
  out["paired_agreement"] = float(np.mean(success["jax"] == success["warp"]))
  return out


def main(argv=None) -> dict:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--policies", default="room_l1,room_l2,room_l3")
  p.add_argument("--runs", default="results/policies")
  p.add_argument("--episodes", type=int, default=256)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--maps", default=None, help="also on this batch of maps (e.g. gen:0-15)")
  p.add_argument("--maps-policies", default="room_l3,corridor_l2")
  p.add_argument("--out", default=None)
  a = p.parse_args(argv)
  import importlib.util
  if importlib.util.find_spec("warp") is None:
    p.error("needs warp-lang for MJX-Warp: pip install -e '.[warp]'")
  from relay_mjx import compile_cache
  compile_cache.enable()
  out = a.out or os.path.join("results", f"backend_agreement_{platform_name()}.json")
  t0 = time.perf_counter()
  rep = dict(name="backend_agreement", episodes=a.episodes, seeds=[a.seed], policies={},
             **provenance.provenance(shlex.join(["python", "benchmarks/backend_agreement.py"]
                                                + (argv if argv is not None else sys.argv[1:]))))
  jobs = [(name, name, ()) for name in a.policies.split(",") if name]
  if a.maps:  # the same policies' skills on a batch of maps, every relay leg
    jobs += [(f"{name}@{a.maps}", name, (f"env.maps={a.maps}", "env.relay_legs=True"))
             for name in a.maps_policies.split(",") if name]
  for label, name, extra in jobs:
    rep["policies"][label] = evaluate_both(os.path.join(a.runs, name), a.episodes, a.seed, extra)
    rep["all_within_cis"] = all(r["cis_overlap"] for r in rep["policies"].values())
    rep["wall_time_s"] = time.perf_counter() - t0
    provenance.write_json(out, rep)  # after each policy: a run cut short keeps what it did
  print(f"wrote {out}: success within the CIs on every policy: {rep.get('all_within_cis')}")
  return rep


if __name__ == "__main__":
  main()
