"""Evaluate a trained policy: python -m relay_mjx.evaluate --run DIR [--map FILE] [--lesson N]
[--episodes N] [--set env.KEY=VALUE ...] [--json]

``--run`` is a training workdir or a directory under results/policies/. ``--map`` takes any map
file in the shipped format (held-out maps included); the policy's env kind and settings come from
the run's saved config. ``--set env.scene.max_geom_pairs=4`` and the like evaluate the policy in a
changed env (scene fields newer than the run included); only ``env.*`` keys may be set.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import jax


def evaluate_run(run: str, map_file: str | None = None, lesson: int | None = None,
                 episodes: int = 1000, seed: int = 0, overrides: list[str] = ()) -> dict:
  import ml_collections

  from relay_mjx import provenance
  from relay_mjx.agents.policy import load_policy
  from relay_mjx.envs import lesson_config, make_env
  from relay_mjx.sim.scene import SceneSpec
  from relay_mjx.training.config import ConfigError, apply_overrides
  from relay_mjx.training.rollout import evaluate_policy, wilson_ci

  policy = load_policy(run)
  cfg = ml_collections.ConfigDict(policy.config.to_dict())
  # scene fields added since the run was saved are built at SceneSpec's defaults (what a config
  # without them builds); written out here so that --set can reach them
  for f in dataclasses.fields(SceneSpec):
    if f.name not in cfg.env.scene:
      cfg.env.scene[f.name] = f.default
  bad = [o for o in overrides if not o.strip().startswith("env.")]
  if bad:
    raise ConfigError(f"only env.* settings can be changed at evaluation, not {bad}")
  # the lesson first (its table may set the map and zones), then what the caller set
  lesson = int(lesson if lesson is not None else policy.lesson)
  cfg.env = lesson_config(cfg.env_kind, cfg.env, lesson)
  cfg = apply_overrides(cfg, list(overrides))
  if map_file is not None:
    cfg.env.map = map_file
  env = make_env(cfg.env_kind, config=cfg.env).for_evaluation()  # the task's own starts
  r = evaluate_policy(env, policy.apply, jax.random.PRNGKey(seed), episodes,
                      params=policy.params)
  lo, hi = wilson_ci(float(r["success"].sum()), episodes)
  return dict(run=run, map=cfg.env.map, lesson=lesson, episodes=episodes,
              overrides=list(overrides),
              success=float(r["success"].mean()), success_ci95=[lo, hi],
              **{"return": float(r["return"].mean())}, length=float(r["length"].mean()),
              nonfinite=int(r["nonfinite"].sum()), **provenance.provenance())


def main(argv=None) -> int:
  p = argparse.ArgumentParser(prog="python -m relay_mjx.evaluate",
                              description="Evaluate a trained policy: its success rate (95% CI), "
                                          "return and episode length.")
  p.add_argument("--run", required=True,
                 help="a training workdir (runs/NAME) or a published policy "
                      "(results/policies/NAME); required")
  p.add_argument("--map", default=None,
                 help="a shipped map name or a map file (default: the run's own map)")
  p.add_argument("--lesson", type=int, default=None,
                 help="the lesson to evaluate (default: the policy's own)")
  p.add_argument("--episodes", type=int, default=1000, help="episodes to run (default: 1000)")
  p.add_argument("--seed", type=int, default=0,
                 help="PRNG seed of the episodes' starts (default: 0)")
  p.add_argument("--set", dest="overrides", action="append", default=[], metavar="env.KEY=VALUE",
                 help="change an env setting for this evaluation, e.g. "
                      "env.scene.max_geom_pairs=-1 (repeatable; default: none)")
  p.add_argument("--json", action="store_true",
                 help="print the result as JSON on stdout (default: one line of text)")
  a = p.parse_args(argv)
  from relay_mjx.training.checkpoint import CheckpointError, quiet_orbax
  try:
    with quiet_orbax():  # a corrupt policy: one line below, not orbax's tracebacks
      res = evaluate_run(a.run, a.map, a.lesson, a.episodes, a.seed, a.overrides)
  except (FileNotFoundError, ValueError, CheckpointError) as e:  # ValueError: a bad --set too
    print(f"relay_mjx.evaluate: error: {e}", file=sys.stderr)
    return 2
  if a.json:
    print(json.dumps(res, indent=2))
  else:
    print(f"{res['run']} on {res['map']} lesson {res['lesson']}: success {res['success']:.3f} "
          f"(95% CI {res['success_ci95'][0]:.3f}-{res['success_ci95'][1]:.3f}), return "
          f"{res['return']:.1f}, length {res['length']:.0f}, {res['episodes']} episodes")
  return 0


if __name__ == "__main__":
  sys.exit(main())
