"""The training env under both physics backends: what SAC's replay would hold, MJX-JAX against
MJX-Warp, from the same keys and the same actions.

    python benchmarks/backend_train_env.py [--config room_l1] [--envs 64] [--steps 300]
        [--episode-length 100] [--seed 0] [--out results/backend_train_env_<device>.json]

`benchmarks/backend_agreement.py` compares trained policies' evaluations, which agree; no run
that trained on MJX-Warp has reached its target (`results/time_to_success_room_l1_gpu_warp.json`,
`..._s36_warp_kwarm.json`). Training differs from evaluation in its env: the lesson's
training env inside `relay_mjx.envs.wrappers.TrainingEnv` (truncation, auto-reset by selection
between the stepped and a fresh state) and exploratory actions. This steps exactly that env
(`relay_mjx.training.loop.build_envs` of ``--config``, with ``env.episode_length`` set to
``--episode-length`` so that truncations and resets happen within ``--steps``) under both
backends, with two drivers:
- ``uniform``: actions drawn uniformly in [-1, 1] from one key per step, the same for both
  backends (what the replay fill and an untrained policy's exploration do);
- ``heuristic``: the heuristic pusher (`relay_mjx.agents.heuristic.make_heuristic`) on each
  backend's own observation, closed loop.
Per backend and driver: each reward term's mean per env step, the reward's mean, the episodes
ended (``done``), their successes and truncations, the non-finite physics states; and, between
the backends, the largest and the median observation difference at each of the first
``--first`` steps and over the whole rollout, and the share of (step, env) pairs where both
ended an episode or neither did. Under ``heuristic`` the two backends' states drift apart (the
driver is closed loop and contact is chaotic), so its statistics, not its observations, are
what should agree. Needs warp-lang (pip install -e '.[warp]'); MJX-Warp also runs on a CPU.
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

def rollout(tenv, driver: str, keys: jax.Array, steps: int, seed: int) -> dict[str, np.ndarray]:
  """``steps`` steps of the training env ``tenv`` from ``reset(keys)`` -> per step (T, B) arrays
  (``obs``: (T, B, obs_size)), one per reward term of the env's ``reward.scales``."""
  terms = tuple(tenv.unwrapped.config.reward.scales)
  from relay_mjx.agents.heuristic import make_heuristic
  heuristic = make_heuristic(tenv.unwrapped)
  act_keys = jax.random.split(jax.random.PRNGKey(seed + 1), steps)

  def body(state, k):
    if driver == "uniform":
      a = jax.random.uniform(k, (keys.shape[0], tenv.action_size), minval=-1.0, maxval=1.0)
    else:
      a = heuristic(state.obs)
    ns = tenv.step(state, a)
    row = dict(obs=ns.info["terminal_obs"], reward=ns.reward, done=ns.done,
               truncation=ns.info["truncation"], solved=ns.metrics["success"],
               nonfinite=ns.metrics["nonfinite"],
               **{t: ns.metrics[f"reward/{t}"] for t in terms})
    return ns, row

  run = jax.jit(lambda s: jax.lax.scan(body, s, act_keys)[1])
  out = run(tenv.reset(keys))
  return {k: np.asarray(v) for k, v in out.items()}


def summary(tr: dict[str, np.ndarray], scales) -> dict:
  done = tr["done"] > 0
  return dict(
      terms_per_step={t: float(tr[t].mean()) for t in scales},
      paid_per_step={t: float(tr[t].mean() * scales[t]) for t in scales},
      reward_per_step=float(tr["reward"].mean()),
      episodes_ended=int(done.sum()), successes=int((tr["solved"] > 0).sum()),
      truncations=int((tr["truncation"] > 0).sum()), nonfinite=int((tr["nonfinite"] > 0).sum()))


def main(argv=None) -> dict:
  argv = sys.argv[1:] if argv is None else argv
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--config", default="room_l1")
  p.add_argument("--envs", type=int, default=64)
  p.add_argument("--steps", type=int, default=300)
  p.add_argument("--episode-length", type=int, default=100)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--first", type=int, default=10, help="steps whose obs difference is listed")
  p.add_argument("--out", default=None)
  a = p.parse_args(argv)
  if a.envs < 1 or a.steps < 1 or a.episode_length < 1:
    p.error("--envs, --steps and --episode-length must be >= 1")
  from relay_mjx.training import config as C
  from relay_mjx.training.loop import build_envs
  out = a.out or f"results/backend_train_env_{platform_name()}.json"
  t0 = time.perf_counter()
  keys = jax.random.split(jax.random.PRNGKey(a.seed), a.envs)
  res = dict(name="backend_train_env", config_name=a.config, envs=a.envs, steps=a.steps,
             episode_length=a.episode_length, seed=a.seed, drivers={})
  for driver in ("uniform", "heuristic"):
    traces, row = {}, {}
    for impl in ("jax", "warp"):
      cfg = C.load(a.config)
      C.apply_overrides(cfg, [f"env.scene.impl={impl}", f"env.episode_length={a.episode_length}",
                              f"sac.num_envs={a.envs}", f"train.eval_episodes={a.envs}",
                              f"train.final_eval_episodes={a.envs}"])
      t = time.perf_counter()
      _, tenv = build_envs(cfg)
      traces[impl] = tr = rollout(tenv, driver, keys, a.steps, a.seed)
      row[impl] = dict(summary(tr, cfg.env.reward.scales), wall_time_s=time.perf_counter() - t)
      print(f"[train env] {driver} {impl}: {row[impl]}", flush=True)
    diff = np.abs(traces["jax"]["obs"] - traces["warp"]["obs"]).max(axis=-1)  # (T, B)
    first_done = int(np.argmax(traces["jax"]["done"].any(axis=1))) if traces["jax"]["done"].any() \
        else None
    row["obs_diff"] = dict(
        max_first_steps=[float(x) for x in diff[:a.first].max(axis=1)],
        median_first_steps=[float(x) for x in np.median(diff[:a.first], axis=1)],
        median_all=float(np.median(diff)), max_all=float(diff.max()),
        done_agreement=float(np.mean((traces["jax"]["done"] > 0)
                                     == (traces["warp"]["done"] > 0))),
        first_done_step=first_done)
    res["drivers"][driver] = row
  res["wall_time_s"] = time.perf_counter() - t0
  res["command"] = " ".join(["python", "benchmarks/backend_train_env.py"]
                            + [shlex.quote(x) for x in argv])
  provenance.write_json(out, res)
  print(f"wrote {out} ({res['wall_time_s']:.0f} s)")
  return res


if __name__ == "__main__":
  main()
