"""What each reward term adds up to in an episode, for the heuristic pusher and trained policies on
the same starts: whether the reward ranks the policies as their success does.

    python benchmarks/reward_terms.py [--kind room] [--maps gen:0-15 | --map room] [--lesson N]
        [--policies room_l3,runs/NAME,...] [--episodes 64] [--set env.KEY=VALUE ...]
        [--out results/reward_terms_<kind>_<device>.json]

Every policy acts with its mean action (``--sample``: its sampled action, a noisy pusher's noise
included, with a key per episode and step), in the env it was trained in (its
observation frame, residual, scene), from the same ``--episodes`` starts of the kind's last
lesson (``--lesson``: another) on ``--maps`` (every relay leg of each map, ``env.relay_legs=True``;
training seeds by default: a diagnosis of the reward must not look at held-out maps), or on one
shipped ``--map`` with its own task, each episode to its first
``done`` or ``env.episode_length`` steps. Per policy the file holds the success rate, the
mean episode length and return, and each term's mean sum per episode, scaled as the reward
scales it (``env.reward.scales``; a `--set env.reward.scales.KEY=V` changes them for every
policy alike).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp

from relay_mjx import make_env, provenance
from relay_mjx.agents.heuristic import PUSHERS
from relay_mjx.agents.policy import load_any
from relay_mjx.envs import LESSONS, default_config
from relay_mjx.shipped import REPO
from relay_mjx.training.config import ConfigError, apply_overrides
from relay_mjx.training.rollout import action_key
from relay_mjx.maps.generate import HELDOUT_SEEDS
from relay_mjx.maps.sets import generated_seeds


def episode_terms(env, act, key, episodes: int, sample: bool = False) -> dict[str, float]:
  """Means over ``episodes`` episodes of ``act(obs)`` (``sample``: ``act(obs, key)``, one obs at
  a time) on ``env``: success, length, return and each reward term's scaled sum."""
  steps = int(env.config.episode_length)

  def run(keys):
    def body(c, t):
      s, alive = c
      a = (jax.vmap(lambda o, k: act(o, action_key(k, t)))(s.obs, keys) if sample
           else act(s.obs))
      ns = jax.vmap(env.step)(s, a)
      out = {k.split("/", 1)[1]: v * alive for k, v in ns.metrics.items()
             if k.startswith("reward/")}
      out.update(success=ns.metrics["success"] * alive, length=alive, reward=ns.reward * alive)
      return (ns, alive * (1.0 - ns.done)), out
    s0 = jax.vmap(env.reset)(keys)
    _, per_step = jax.lax.scan(body, (s0, jnp.ones(keys.shape[0])), jnp.arange(steps))
    return jax.tree.map(lambda x: x.sum(0).mean(), per_step)

  r = jax.jit(run)(jax.random.split(key, episodes))
  scales = env.config.reward.scales
  return dict(success=float(r["success"]), length=float(r["length"]),
              **{"return": float(r["reward"])},
              terms={k: float(r[k]) * float(scales[k]) for k in scales})


def main(argv=None) -> dict:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--kind", default="room", choices=("room", "corridor"))
  p.add_argument("--maps", default="gen:0-15")
  p.add_argument("--map", default=None,
                 help="one shipped map (maps/NAME.txt) with its own task, instead of --maps")
  p.add_argument("--lesson", type=int, default=None,
                 help="the lesson whose starts the episodes use (default: the kind's last)")
  p.add_argument("--policies", default="room_l3,room_l3_gen",
                 help="names under results/policies, run directories (e.g. runs/NAME) or "
                      "heuristic_walls, beside the heuristic")
  p.add_argument("--episodes", type=int, default=64)
  p.add_argument("--seed", type=int, default=1)
  p.add_argument("--set", dest="overrides", action="append", default=[], metavar="env.KEY=VALUE")
  p.add_argument("--sample", action="store_true",
                 help="every policy acts with its sampled action (default: its mean)")
  p.add_argument("--out", default=None)
  a = p.parse_args(argv)
  if a.maps.startswith("gen:") and any(s in HELDOUT_SEEDS for s in generated_seeds(a.maps)):
    p.error(f"--maps {a.maps}: seeds {HELDOUT_SEEDS.start}-{HELDOUT_SEEDS.stop - 1} are held "
            "out; diagnose the reward on training seeds")
  prov = provenance.provenance(" ".join(["python benchmarks/reward_terms.py"]
                                        + (argv if argv is not None else sys.argv[1:])))
  if a.map and "heldout" in a.map:
    p.error(f"--map {a.map}: a held-out map; diagnose the reward on training maps")
  lesson = max(LESSONS[a.kind]) if a.lesson is None else a.lesson
  if lesson not in LESSONS[a.kind]:
    p.error(f"--lesson {lesson}: {a.kind} lessons are {sorted(LESSONS[a.kind])}")
  cfg = default_config(a.kind, lesson)
  with cfg.unlocked():
    if a.map:
      cfg.map = a.map
    else:
      cfg.maps, cfg.relay_legs = a.maps, True
  try:
    env_cfg = apply_overrides(_wrap(cfg), a.overrides).env
  except ConfigError as e:
    p.error(str(e))
  env = make_env(a.kind, config=env_cfg)
  names = [n for n in a.policies.split(",") if n]
  pol_dir = os.path.join(REPO, "results", "policies")
  rows = {}
  for name in ["heuristic", *[n for n in names if n != "heuristic"]]:
    t = time.time()
    run = (f"{name}:{a.kind}" if name in PUSHERS
           else name if os.path.isdir(name) else os.path.join(pol_dir, name))
    pol = load_any(run)
    if pol.env_kind != a.kind:
      p.error(f"{name}: a {pol.env_kind} policy, not a {a.kind} one")
    penv = env if name in PUSHERS else make_env(a.kind, config=_acting(run, env_cfg))
    act = pol.sample if a.sample else pol
    rows[name] = dict(episode_terms(penv, act, jax.random.PRNGKey(a.seed), a.episodes,
                                    a.sample),
                      wall_time_s=time.time() - t)
    r = rows[name]
    print(f"[reward_terms] {name}: success {r['success']:.3f}, return {r['return']:.2f}, "
          + ", ".join(f"{k} {v:+.2f}" for k, v in r["terms"].items()), flush=True)
  out = a.out or os.path.join(REPO, "results", f"reward_terms_{a.kind}_"
                              f"{'cpu' if jax.devices()[0].platform == 'cpu' else 'gpu'}.json")
  payload = dict(name=f"reward_terms_{a.kind}", kind=a.kind, lesson=lesson,
                 maps=a.map or a.maps,
                 episodes=a.episodes, seed=a.seed, overrides=list(a.overrides),
                 actions="sampled" if a.sample else "mean",
                 scales=env.config.reward.scales.to_dict(), policies=rows,
                 method=__doc__.split("\n\n", 2)[2].strip(), **prov)
  provenance.write_json(out, payload)
  return payload


# what the benchmark sets for every policy alike (the task: maps, starts, episode length,
# reward); the rest of the env (what a policy observes and how its action moves the robot: the
# observation frame, a residual, the scene) is each policy's own, as it was trained
TASK_KEYS = ("map", "maps", "relay_legs", "lesson", "start", "episode_length", "reward")


def _acting(run: str, env_cfg):
  """The env config policy ``run`` runs in here: its own, with this run's task (`TASK_KEYS`)."""
  from relay_mjx.evaluate import _prepare
  _, cfg, _ = _prepare(run, None, [])
  own = cfg.env.copy_and_resolve_references()
  with own.unlocked():
    for k in TASK_KEYS:
      if k in env_cfg:
        own[k] = env_cfg[k]
  return own


def _wrap(env_cfg):
  import ml_collections
  return ml_collections.ConfigDict(dict(env=env_cfg))


if __name__ == "__main__":
  main()
