"""How a policy's episodes end: which succeed and, for the rest, how far from the goal the parcel
stopped and whether the robot was still pushing it. This is for diagnosing a run whose success
stays at 0 while its return climbs.

    python benchmarks/episode_ends.py --run runs/NAME [--episodes 256] [--seed 0]
        [--out results/episode_ends_<name>_<device>.json]

The policy (a training workdir or results/policies/NAME) runs in the env it was trained in,
facing the task (``for_evaluation``). It runs ``--episodes`` episodes of its own lesson twice,
from the same starts: once with its mean action and once with its sampled action (one key per
episode and step, as `relay_mjx.training.rollout.evaluate_policy` draws them), through
`relay_mjx.training.rollout.trace_policy`. Each episode
runs to its first ``done`` or ``episode_length`` steps. For each kind of action the file holds:
- the success rate;
- the median start distance of the parcel to the goal, along the distance field;
- for the episodes that failed, the median and 10%/90% quantiles of the final distance and the
  median closest distance;
- the median share of their last 50 steps spent in effective contact (the pushing side), the
  ``contact`` reward term.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from relay_mjx import provenance  # noqa: E402
from relay_mjx.training.rollout import trace_policy  # noqa: E402

TAIL = 50  # the last steps of an episode whose contact share is reported


def episode_traces(env, policy, episodes: int, seed: int, sample: bool) -> dict[str, np.ndarray]:
  """`trace_policy`'s episodes with ``dist`` (parcel to goal, (E, T)), ``contact`` (1 in
  effective contact, (E, T)), ``success`` (E,) and ``start`` (the distance at the reset, (E,))."""
  if sample:
    act = lambda obs, k: policy.apply_sample(policy.params, obs, k)
  else:
    act = lambda obs: policy.apply(policy.params, obs)
  key = jax.random.PRNGKey(seed)
  tr = trace_policy(env, act, key, episodes, sample=sample,
                    metrics=("dist_to_goal", "reward/contact"))
  # the same keys as trace_policy's resets: the same starts
  s0 = jax.jit(jax.vmap(env.reset))(jax.random.split(key, episodes))
  return dict(dist=tr["dist_to_goal"], contact=tr["reward/contact"], success=tr["success"],
              start=np.asarray(s0.metrics["dist_to_goal"]))


def summarise(tr: dict[str, np.ndarray]) -> dict:
  ok = np.asarray(tr["success"], bool)
  fail = ~ok
  out = dict(success=float(ok.mean()), episodes=int(len(ok)),
             start_dist_median=float(np.median(tr["start"])), failed=int(fail.sum()))
  if fail.any():
    final, closest = tr["dist"][fail, -1], tr["dist"][fail].min(axis=1)
    out.update(final_dist_median=float(np.median(final)),
               final_dist_q10_q90=[float(np.quantile(final, q)) for q in (0.1, 0.9)],
               closest_dist_median=float(np.median(closest)),
               contact_share_last_steps_median=float(np.median(
                   tr["contact"][fail, -TAIL:].mean(axis=1))))
  return out


def main(argv=None) -> dict:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--run", required=True)
  p.add_argument("--episodes", type=int, default=256)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--out", default=None)
  a = p.parse_args(argv)
  if a.episodes < 1:
    raise SystemExit("--episodes must be at least 1")
  from relay_mjx.agents.policy import load_any
  from relay_mjx.envs import make_env
  from env_throughput import platform_name
  policy = load_any(a.run)
  env = make_env(policy.config.env_kind, config=policy.config.env).for_evaluation()
  name = os.path.basename(os.path.normpath(a.run))
  out = a.out or os.path.join("results", f"episode_ends_{name}_{platform_name()}.json")
  prov = provenance.provenance("python benchmarks/episode_ends.py " + " ".join(
      argv if argv is not None else sys.argv[1:]))
  t = time.perf_counter()
  rep = dict(name="episode_ends", run=a.run, lesson=int(policy.lesson),
             success_radius=float(env.config.success_radius),
             reward_scales=dict(env.config.reward.scales), tail_steps=TAIL,
             method=__doc__.split("\n\n")[2])
  for sample in (False, True):
    key = "sampled" if sample else "mean"
    rep[key] = summarise(episode_traces(env, policy, a.episodes, a.seed, sample))
    print(f"[episode_ends] {name} {key}: {rep[key]}", flush=True)
  rep["wall_time_s"] = time.perf_counter() - t
  print("wrote", provenance.write_json(out, dict(rep, **prov)))
  return rep


if __name__ == "__main__":
  main()
