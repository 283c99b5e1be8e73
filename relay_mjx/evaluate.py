"""Evaluate a trained policy: python -m relay_mjx.evaluate --run DIR [--map FILE | --maps DIR]
[--lesson N] [--episodes N] [--set env.KEY=VALUE ...] [--json] [--out FILE]

``--run`` is a training workdir or a directory under results/policies/ (or ``heuristic:room``,
``heuristic:corridor``: the heuristic pusher, a reference on the same episodes;
``heuristic_walls:room``: the one that slides along walls, `relay_mjx.agents.heuristic`).
``--map`` takes any map file in the shipped format (held-out maps included); the policy's env
kind and settings come from the run's saved config. ``--maps DIR`` evaluates it on every
``*.txt`` map of a folder and reports success per map and pooled over them, with 95% CIs; a map
that fails to load or to build the env is reported by name with its error, and the others are
evaluated.
``--set env.scene.max_geom_pairs=4`` and the like evaluate the policy in a changed env (scene
fields newer than the run included); only ``env.*`` keys may be set.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import jax


def _prepare(run: str, lesson: int | None, overrides: list[str]):
  """(policy, env config with lesson and overrides applied, lesson) of ``run``."""
  import ml_collections

  from relay_mjx.agents.policy import load_any
  from relay_mjx.envs import default_config as env_default_config
  from relay_mjx.envs import lesson_config
  from relay_mjx.sim.scene import SceneSpec
  from relay_mjx.training.config import ConfigError, apply_overrides

  policy = load_any(run)
  cfg = ml_collections.ConfigDict(policy.config.to_dict())
  # scene fields added since the run was saved are built at SceneSpec's defaults (what a config
  # without them builds); written out here so that --set can reach them
  for f in dataclasses.fields(SceneSpec):
    if f.name not in cfg.env.scene:
      cfg.env.scene[f.name] = f.default
  # likewise env options added since (maps, relay_legs, ...): at their defaults, which build
  # what the run was trained on
  defaults = env_default_config(cfg.env_kind, cfg.env.get("lesson"))
  for k in defaults:
    if k not in cfg.env:
      cfg.env[k] = defaults[k]
  bad = [o for o in overrides if not o.strip().startswith("env.")]
  if bad:
    raise ConfigError(f"only env.* settings can be changed at evaluation, not {bad}")
  # the lesson first (its table may set the map and zones), then what the caller set
  lesson = int(lesson if lesson is not None else policy.lesson)
  cfg.env = lesson_config(cfg.env_kind, cfg.env, lesson)
  cfg = apply_overrides(cfg, list(overrides))
  return policy, cfg, lesson


ACTIONS = {False: "mean", True: "sampled"}  # what the policy acted with (``sample``)
MAPS_BATCH = 4096  # evaluate --maps runs its episodes in batches of at most this many


def _acting(policy, sample: bool) -> dict:
  """`evaluate_policy`'s policy arguments: the mean action, or (``sample``) the sampled one."""
  return dict(policy=policy.apply_sample if sample else policy.apply, params=policy.params,
              sample=bool(sample))


def _evaluate(policy, cfg, map_file, episodes: int, seed: int, sample: bool = False) -> dict:
  from relay_mjx.envs import make_env
  from relay_mjx.sim.scene import size_warp_batch
  from relay_mjx.training.rollout import evaluate_policy, wilson_ci

  cfg = cfg.copy_and_resolve_references()
  if map_file is not None:
    cfg.env.map = map_file
    if cfg.env.get("maps", ""):  # a policy trained on a batch of maps, on this one map
      cfg.env.maps = ""
  cfg.env = size_warp_batch(cfg.env, episodes)  # MJX-Warp's contact buffer: one batch
  env = make_env(cfg.env_kind, config=cfg.env).for_evaluation()  # the task's own starts
  r = evaluate_policy(env, key=jax.random.PRNGKey(seed), episodes=episodes,
                      **_acting(policy, sample))
  lo, hi = wilson_ci(float(r["success"].sum()), episodes)
  return dict(map=cfg.env.map, actions=ACTIONS[sample], episodes=episodes,
              success=float(r["success"].mean()),
              success_ci95=[lo, hi], **{"return": float(r["return"].mean())},
              length=float(r["length"].mean()), nonfinite=int(r["nonfinite"].sum()))


def evaluate_run(run: str, map_file: str | None = None, lesson: int | None = None,
                 episodes: int = 1000, seed: int = 0, overrides: list[str] = (),
                 sample: bool = False) -> dict:
  from relay_mjx import provenance
  policy, cfg, lesson = _prepare(run, lesson, list(overrides))
  res = _evaluate(policy, cfg, map_file, episodes, seed, sample)
  return dict(run=run, lesson=lesson, overrides=list(overrides), **res,
              **provenance.provenance())


def evaluate_maps(run: str, maps_dir: str, lesson: int | None = None, episodes: int = 1000,
                  seed: int = 0, overrides: list[str] = (), log=print,
                  sample: bool = False) -> dict:
  """``run`` on every ``*.txt`` map of ``maps_dir``: per map and pooled (all maps' episodes
  together), each with its 95% CI. A map that fails to load or build is listed under
  ``errors`` by file name with its one-line error, and the others are evaluated.

  The maps are evaluated as one batch of maps (`relay_mjx.envs.push.PushEnv`: one compiled
  rollout for all of them), ``episodes`` per task of each map: one task, or with
  ``env.relay_legs`` one per leg of the map's relay that the skill serves. ``sample``: the
  policy acts with its sampled action (SAC's policy; a noisy pusher's noise), else its mean."""
  import glob
  import os

  import numpy as np

  from relay_mjx import provenance
  from relay_mjx.envs import make_env
  from relay_mjx.maps.layout import MapError
  from relay_mjx.sim.scene import size_warp_batch
  from relay_mjx.training.rollout import evaluate_policy, pooled_success, wilson_ci
  if not os.path.isdir(maps_dir):
    raise FileNotFoundError(f"{maps_dir}: no such folder of maps")
  files = sorted(glob.glob(os.path.join(maps_dir, "*.txt")))
  if not files:
    raise FileNotFoundError(f"{maps_dir}: holds no *.txt map")
  policy, cfg, lesson = _prepare(run, lesson, list(overrides))
  ok, errors = [], {}
  for path in files:  # each map alone first (nothing compiles): a bad one is named, not fatal
    name = os.path.basename(path)
    try:
      make_env(cfg.env_kind, map=path, config=cfg.env)
      ok.append(path)
    except (MapError, ValueError) as e:
      errors[name] = str(e).splitlines()[0]
      log(f"[evaluate] {name}: error: {errors[name]}")
  per_map = {}
  if ok:
    env_cfg = cfg.env.copy_and_resolve_references()
    env_cfg.maps = ",".join(ok)
    env_cfg = size_warp_batch(env_cfg, MAPS_BATCH)
    env = make_env(cfg.env_kind, config=env_cfg).for_evaluation()
    entries = getattr(env, "num_maps", 1)
    n = episodes * entries
    which = np.repeat(np.arange(entries), episodes)
    r = evaluate_policy(env, key=jax.random.PRNGKey(seed), episodes=n,
                        batch=min(n, MAPS_BATCH), maps=which if entries > 1 else None,
                        **_acting(policy, sample))
    # each episode's map, as the rollout reports it (one map: no "map")
    of_map = np.asarray(env.map_index)[r["map"]] if "map" in r else np.zeros(n, int)
    for i, path in enumerate(ok):
      sel = of_map == i
      k = int(sel.sum())
      lo, hi = wilson_ci(float(r["success"][sel].sum()), k)
      name = os.path.basename(path)
      per_map[name] = dict(map=path, episodes=k, success=float(r["success"][sel].mean()),
                           success_ci95=[lo, hi], **{"return": float(r["return"][sel].mean())},
                           length=float(r["length"][sel].mean()),
                           nonfinite=int(r["nonfinite"][sel].sum()))
      log(f"[evaluate] {name}: success {per_map[name]['success']:.3f} ({lo:.3f}-{hi:.3f}), "
          f"{k} episodes")
  return dict(run=run, maps_dir=maps_dir, lesson=lesson, overrides=list(overrides),
              actions=ACTIONS[bool(sample)], episodes_per_task=episodes, seed=seed,
              pooled=pooled_success(per_map.values()), maps=per_map, errors=errors,
              **provenance.provenance())


def main(argv=None) -> int:
  p = argparse.ArgumentParser(prog="python -m relay_mjx.evaluate",
                              description="Evaluate a trained policy: its success rate (95% CI), "
                                          "return and episode length.")
  p.add_argument("--run", required=True,
                 help="a training workdir (runs/NAME) or a published policy "
                      "(results/policies/NAME), or heuristic:room / heuristic:corridor (the "
                      "heuristic pusher; heuristic_walls:KIND slides along walls, "
                      "heuristic_walls_noisy:KIND adds noise to that when sampled); required")
  where = p.add_mutually_exclusive_group()
  where.add_argument("--map", default=None,
                     help="a shipped map name or a map file (default: the run's own map)")
  where.add_argument("--maps", default=None, metavar="DIR",
                     help="evaluate on every *.txt map of DIR: per map and pooled")
  p.add_argument("--lesson", type=int, default=None,
                 help="the lesson to evaluate (default: the policy's own)")
  p.add_argument("--episodes", type=int, default=1000, help="episodes to run (default: 1000)")
  p.add_argument("--seed", type=int, default=0,
                 help="PRNG seed of the episodes' starts (default: 0)")
  p.add_argument("--set", dest="overrides", action="append", default=[], metavar="env.KEY=VALUE",
                 help="change an env setting for this evaluation, e.g. "
                      "env.scene.max_geom_pairs=-1 (repeatable; default: none)")
  p.add_argument("--sample", action="store_true",
                 help="act with the policy's sampled action (SAC's own policy; a noisy "
                      "pusher's noise) instead of its mean (default: the mean)")
  p.add_argument("--json", action="store_true",
                 help="print the result as JSON on stdout (default: one line of text)")
  p.add_argument("--out", default=None, help="also write the result here (JSON, provenance)")
  a = p.parse_args(argv)
  if a.episodes < 1:
    p.error("--episodes must be at least 1")
  from relay_mjx import compile_cache, xla_flags
  from relay_mjx.training.checkpoint import CheckpointError, quiet_orbax
  xla_flags.apply_defaults()
  compile_cache.enable()
  try:
    with quiet_orbax():  # a corrupt policy: one line below, not orbax's tracebacks
      if a.maps:
        res = evaluate_maps(a.run, a.maps, a.lesson, a.episodes, a.seed, a.overrides,
                            log=(lambda *_: None) if a.json else print, sample=a.sample)
      else:
        res = evaluate_run(a.run, a.map, a.lesson, a.episodes, a.seed, a.overrides,
                           sample=a.sample)
  except (FileNotFoundError, ValueError, CheckpointError) as e:  # ValueError: a bad --set too
    print(f"relay_mjx.evaluate: error: {e}", file=sys.stderr)
    return 2
  if a.out:
    from relay_mjx import provenance
    provenance.write_json(a.out, res)
  acted = " (sampled actions)" if a.sample else ""
  if a.json:
    print(json.dumps(res, indent=2))
  elif a.maps:
    pl = res["pooled"]
    print(f"{res['run']} on {len(res['maps'])} maps of {a.maps}{acted}: pooled success " + (
        f"{pl['success']:.3f} (95% CI {pl['success_ci95'][0]:.3f}-{pl['success_ci95'][1]:.3f}),"
        f" {pl['episodes']} episodes" if pl else "- (no map could be evaluated)") +
        (f"; {len(res['errors'])} map(s) failed: {', '.join(res['errors'])}"
         if res["errors"] else ""))
  else:
    lo, hi = res["success_ci95"]
    print(f"{res['run']} on {res['map']} lesson {res['lesson']}{acted}: success "
          f"{res['success']:.3f} (95% CI {lo:.3f}-{hi:.3f}), return "
          f"{res['return']:.1f}, length {res['length']:.0f}, {res['episodes']} episodes")
  return 0


if __name__ == "__main__":
  sys.exit(main())
