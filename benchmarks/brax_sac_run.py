"""Brax's stock SAC trained on a config's env to the config's target: the other learner of the
time-to-success comparison (`benchmarks/time_to_success.py --learner brax` runs one per point).

    python benchmarks/brax_sac_run.py --config room_l1 --workdir DIR [--seed N] [--set KEY=VALUE ...]

``brax.training.agents.sac.train.train`` trains on the config's `TrainingEnv` (the env and
lesson `relay_mjx.training.loop.build_envs` builds for our learner) with the config's ``sac.*``
settings mapped as `benchmarks/sac_throughput.py` maps them (``brax_kwargs``: num_envs,
batch_size, grad_updates_per_step, hidden_sizes and the Q LayerNorm, learning_rate, discounting,
reward_scaling, tau, normalize_observations, min and max replay size; Brax has no separate alpha
learning rate, it uses 3e-4). Brax evaluates after every epoch with its own evaluator; here an
epoch is ``ceil(train.eval_every / num_envs)`` train steps, so it evaluates as often as our loop,
and its evaluator runs ``train.final_eval_episodes`` episodes of the evaluation env (a
`TrainingEnv` around ``env.for_evaluation()``, the env our evaluations use), each to its first
done. Its ``eval/episode_success`` is then the success rate of as many episodes as our loop's
confirmation, so an eval at or above ``train.target_success`` counts as confirmed and ends the
run. The time to success runs from just before the envs are built (where our loop's clock
starts) to that eval, Brax's compiles included; ``train.max_wall_time_s`` stops it at the first
epoch past it. It uses the persistent compile cache as train.py does (`relay_mjx.compile_cache`).
Configs with a curriculum or a stream of fresh maps are refused: Brax's train would run one
lesson's env. ``DIR/eval.json`` holds the fields `benchmarks/time_to_success.py` reads,
``learner: "brax"``, and every eval (``evals``).

Brax 0.14.2's two incompatibilities are handled by `sac_throughput.run_brax_train`: the
``jax.device_put_replicated`` shim, and ``wrap_env=False``'s UnboundLocalError (retried with
``wrap_env=True`` and an identity wrapper).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import types
from typing import Any, Callable

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from relay_mjx import provenance  # noqa: E402


class _Stop(Exception):
  """Raised from Brax's progress_fn to end its train: ``why`` is "target" or "wall_time"."""

  def __init__(self, why: str):
    super().__init__(why)
    self.why = why


def train_to_target(tenv, eval_env, cfg, seed: int, episode_length: int,
                    budget_s: float | None = None, say: Callable[[str], None] = print,
                    t_start: float | None = None) -> dict[str, Any]:
  """Brax's SAC on ``tenv`` until an eval on ``eval_env`` (both batched envs with
  ``info['steps']``, as `TrainingEnv` is) reaches ``cfg.train.target_success``, the budget
  (default ``cfg.train.max_wall_time_s``) runs out or ``cfg.train.num_timesteps`` are done.
  Times count from ``t_start`` (a `time.perf_counter` value; default: now), which `main` takes
  before it builds the envs, as our loop's times include its build."""
  from sac_throughput import brax_kwargs, run_brax_train, short
  from relay_mjx.training.rollout import wilson_ci
  budget_s = float(cfg.train.max_wall_time_s if budget_s is None else budget_s)
  target = float(cfg.train.target_success)
  num_envs = int(cfg.sac.num_envs)
  spe = max(1, -(-int(cfg.train.eval_every) // num_envs))
  prefill = -(-int(cfg.sac.min_replay_size) // num_envs) * num_envs
  epochs = max(1, math.ceil((int(cfg.train.num_timesteps) - prefill) / (spe * num_envs)))
  episodes = int(cfg.train.final_eval_episodes)
  evals: list[dict[str, Any]] = []
  reached: list[dict[str, Any]] = []
  t0 = [time.perf_counter() if t_start is None else float(t_start)]

  def progress_fn(step, metrics):
    t = time.perf_counter() - t0[0]
    if "eval/episode_success" in metrics:
      row = dict(env_steps=int(step), success=float(metrics["eval/episode_success"]),
                 wall_time_s=round(t, 2))
      evals.append(row)
      say(f"[brax] env_steps {row['env_steps']:,} success {row['success']:.3f} wall {t:.0f}s")
      if step > 0 and row["success"] >= target:
        reached.append(row)
        raise _Stop("target")
    if t > budget_s:
      raise _Stop("wall_time")

  kw = brax_kwargs(tenv, cfg, types.SimpleNamespace(seed=int(seed)), epochs, spe, progress_fn)
  kw.update(eval_env=eval_env, num_eval_envs=episodes, episode_length=int(episode_length),
            deterministic_eval=not bool(cfg.train.get("eval_sample", False)))
  out: dict[str, Any] = dict(learner="brax", steps_per_epoch=spe, epochs_planned=epochs)
  stopped_by = "num_timesteps"
  try:  # the clock keeps running through a failed wrap_env=False attempt: it is Brax's time
    run_brax_train(kw, out, started=lambda: bool(evals))
  except _Stop as s:
    stopped_by = s.why
  except Exception as e:  # noqa: BLE001 - a failed Brax run is recorded, not a number
    out["error"] = short(e)
    stopped_by = "error"
  last = reached[0] if reached else (evals[-1] if evals else None)
  s = None if last is None else last["success"]
  out.update(
      success=s, episodes=episodes,
      success_ci95=None if s is None else list(wilson_ci(round(s * episodes), episodes)),
      env_steps=None if last is None else last["env_steps"],
      wall_time_s=round(time.perf_counter() - t0[0], 2), stopped_by=stopped_by,
      first_success_at_target=reached[0] if reached else None, evals=evals,
      compile_s=None, startup=None)
  return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--config", required=True)
  p.add_argument("--workdir", required=True)
  p.add_argument("--seed", type=int, default=None)
  p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
  a = p.parse_args(argv)
  from relay_mjx import xla_flags
  xla_flags.apply_defaults()  # train.py's XLA flags: the two learners compared at equal flags
  import jax
  from relay_mjx import compile_cache
  from relay_mjx.envs.wrappers import TrainingEnv
  from relay_mjx.training import config as C
  from relay_mjx.training import loop
  try:
    cfg = C.load(a.config)
    cfg.unlock()
    C.apply_overrides(cfg, a.set)
    if a.seed is not None:
      cfg.seed = a.seed
    C.validate(cfg, num_devices=jax.device_count())
  except C.ConfigError as e:
    raise SystemExit(f"error: {e}")
  if len(tuple(cfg.curriculum.lessons)) > 1 or loop.map_stream_every(cfg):
    raise SystemExit(f"error: {a.config} runs a curriculum or a stream of fresh maps; this "
                     "runs Brax's train on one lesson's env, so it would time another task")
  if cfg.sac.get("fill_with", "uniform") != "uniform":
    raise SystemExit(f"error: sac.fill_with={cfg.sac.fill_with!r}: Brax's train fills its "
                     "replay with uniform random actions only; set sac.fill_with=uniform")
  # the persistent compile cache as train.py uses it (time_to_success points it at an empty
  # directory per point, or at one shared by --cache-dir)
  cache = compile_cache.enable()
  entries_before = compile_cache.entries(cache)
  os.makedirs(a.workdir, exist_ok=True)
  t_start = time.perf_counter()  # where our loop's clock starts: before the envs are built
  env, tenv = loop.build_envs(cfg, cfg.env.lesson)
  eval_env = TrainingEnv(env, cfg.env.episode_length)
  r = train_to_target(tenv, eval_env, cfg, int(cfg.seed), int(cfg.env.episode_length),
                      t_start=t_start)
  cmd = " ".join(["python", "benchmarks/brax_sac_run.py", *(argv if argv is not None
                                                            else sys.argv[1:])])
  res = dict(name=cfg.name, seeds=[int(cfg.seed)], **r, cache_entries_before=entries_before,
             config=json.loads(cfg.to_json_best_effort()), **provenance.provenance(cmd))
  provenance.write_json(os.path.join(a.workdir, "eval.json"), res)
  print(f"[brax] {cfg.name}: stopped by {r['stopped_by']}, success {r['success']}, "
        f"{r['wall_time_s']:.0f} s -> {os.path.join(a.workdir, 'eval.json')}", flush=True)
  return res


if __name__ == "__main__":
  main()
