"""Named training configs: construction, loading by name, and dotted ``key=value`` overrides."""

from __future__ import annotations

import ast
import difflib
import importlib.util
import os

import ml_collections

from relay_mjx.agents import affordance, sac
from relay_mjx.agents.heuristic import PUSHERS, is_noisy
from relay_mjx.envs import default_config as env_default_config
from relay_mjx.shipped import REPO, shipped_dir

CONFIG_DIR = shipped_dir("configs")  # the repository's configs/, or the installed copy


class ConfigError(ValueError):
  pass


def train_config(name: str, env_kind: str, lesson: int) -> ml_collections.ConfigDict:
  """The shared skeleton every named config starts from (GPU-scale defaults)."""
  return ml_collections.ConfigDict(dict(
      name=name,
      env_kind=env_kind,
      env=env_default_config(env_kind, lesson),
      sac=sac.default_config(),
      affordance=affordance.default_config(),  # the Affordance Net (corridor configs)
      seed=0,
      init_from="",  # a run dir or results/policies/NAME: warm start policy, Q and normalizer
      # with init_from: also start from that policy's entropy temperature (sac's log_alpha)
      # instead of sac.init_log_alpha. Alpha's optimiser state starts fresh either way (a
      # saved policy has none). Off: a warm start's alpha starts at sac.init_log_alpha, as
      # every published warm-started run did
      init_from_alpha=False,
      train=ml_collections.ConfigDict(dict(
          num_timesteps=20_000_000,  # env transitions (all envs together)
          # stop (and checkpoint) after this much wall time, counted from the first lesson's
          # start: after the build and a fresh run's precompile (start-up is then not budget)
          max_wall_time_s=540.0,
          steps_per_call=50,  # train steps per jitted call (one progress update each)
          # compile a lesson's train step (which also fills the replay) and evaluations side by
          # side before the first call (loop.precompile), instead of one by one at each first call
          precompile=True,
          # with precompile: a fresh run's evaluation programs lower and compile in the
          # background while training starts (the first eval waits for them, if it must) instead
          # of before the first train call. Off until measured on a GPU
          precompile_evals_later=False,
          eval_every=500_000,  # env steps between evaluations (each also checkpoints)
          # > 0: an eval due at eval_every runs only if the training episodes that ended in the
          # last eval_every env steps succeeded at least this often (sampled actions; free to count).
          # Evals of a policy far from the target cost wall time and say little; 0: every eval
          # runs. The lesson's last eval (budget, num_timesteps) always runs.
          eval_gate=0.0,
          eval_episodes=256,
          final_eval_episodes=1024,
          # > 0: every evaluation runs in batches of this many episodes, through one compiled
          # rollout for both sizes (the last batch padded). The episodes are the same as in one
          # batch (each draws from its own key); programs of other batch sizes can round
          # floats differently, which a contact-rich episode can amplify into another outcome
          # now and then. At sac.num_envs, the rollout also
          # reuses the train step's batching of the physics step, traced once. 0: each size in
          # one batch, a rollout program per size.
          eval_batch=0,
          # evaluations (and the final one, and the target's confirmation) act on the policy's
          # sampled actions, not its mean: for a skill whose noise is part of how it works
          eval_sample=False,
          target_success=0.9,  # stop early once an eval reaches it (when stop_at_target)
          stop_at_target=True,
          # before stopping (or advancing a curriculum) at the target, confirm it on a fresh
          # eval of final_eval_episodes (the final eval's episodes, reused as the final eval):
          # a lucky eval_episodes eval does not end the run
          confirm_at_target=True,
          publish=False,  # write results/NAME.json, curves and results/policies/NAME/
          # with env.maps = "gen:A-B": every this many env steps the batch moves on to the next
          # block of as many fresh generated maps (relay_mjx.maps.sets.map_block; 0: never)
          map_refresh_every=0,
          progress_bar=True,
      )),
      checkpoint=ml_collections.ConfigDict(dict(
          keep=3,  # complete checkpoints kept
          every_s=300.0,  # also checkpoint when this much wall time passed since the last (0: off)
          save_replay=False,  # include env states and the replay buffer (large)
      )),
      parallel=ml_collections.ConfigDict(dict(
          devices=0,  # devices of the data-parallel mesh (0: all visible, over every host)
      )),
      curriculum=ml_collections.ConfigDict(dict(
          lessons=(),  # e.g. (1, 2, 3): run these lessons in one process
          advance_at=0.9,  # eval success that moves to the next lesson
          budget_s=(),  # wall-time budget per lesson (s); empty: split max_wall_time_s evenly
      )),
  ))


def available() -> list[str]:
  return sorted(f[:-3] for f in os.listdir(CONFIG_DIR) if f.endswith(".py")
                and not f.startswith("_"))


def load(name: str) -> ml_collections.ConfigDict:
  """``configs/NAME.py``'s ``get_config()``, locked."""
  names = available()
  if name not in names:
    close = difflib.get_close_matches(name, names, n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise ConfigError(f"unknown config {name!r}{hint} (available: {', '.join(names)})")
  spec = importlib.util.spec_from_file_location(f"relay_mjx_configs.{name}",
                                                os.path.join(CONFIG_DIR, name + ".py"))
  mod = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(mod)
  cfg = mod.get_config()
  cfg.lock()
  return cfg


def _all_keys(cfg, prefix=""):
  for k, v in cfg.items():
    key = prefix + k
    yield key
    if isinstance(v, ml_collections.ConfigDict):
      yield from _all_keys(v, key + ".")


def _parse_value(text: str):
  low = text.strip().lower()
  if low in ("true", "false"):
    return low == "true"
  try:
    return ast.literal_eval(text)
  except (ValueError, SyntaxError):
    return text


# settings whose default is None ("off") and that a --set may turn off again (KEY=None)
NULLABLE = ("env.reward.contact_min_progress",)


def apply_overrides(cfg: ml_collections.ConfigDict, overrides: list[str]) -> ml_collections.ConfigDict:
  """Applies ``key=value`` strings; an unknown key or a badly typed value raises `ConfigError`.
  A key of `NULLABLE` also takes ``None``."""
  keys = list(_all_keys(cfg))
  for item in overrides:
    if "=" not in item:
      raise ConfigError(f"override {item!r} is not of the form key=value")
    key, text = item.split("=", 1)
    key = key.strip()
    if key not in keys:
      close = difflib.get_close_matches(key, keys, n=3, cutoff=0.5)
      hint = f"; close matches: {', '.join(close)}" if close else ""
      raise ConfigError(f"unknown config key {key!r}{hint}")
    *path, leaf = key.split(".")
    node = cfg
    for p in path:
      node = node[p]
    old = node[leaf]
    if isinstance(old, ml_collections.ConfigDict):
      raise ConfigError(f"{key!r} is a group of settings; set one of its fields")
    value = _parse_value(text)
    if value is None and key in NULLABLE:
      node[leaf] = None
      continue
    if isinstance(old, (tuple, list)) and isinstance(value, (int, float)):
      value = (value,)
    if isinstance(old, bool) != isinstance(value, bool) or (
        isinstance(old, (int, float)) and not isinstance(old, bool)
        and not isinstance(value, (int, float))) or (
        isinstance(old, str) and not isinstance(value, str)) or (
        isinstance(old, (tuple, list)) and not isinstance(value, (tuple, list))):
      raise ConfigError(f"{key}={text!r}: expected a value of type {type(old).__name__}, "
                        f"got {type(value).__name__}")
    if isinstance(old, int) and not isinstance(old, bool) and isinstance(value, float):
      if not value.is_integer():
        raise ConfigError(f"{key}={text!r}: expected an integer")
      value = int(value)
    try:
      node[leaf] = type(old)(value) if isinstance(old, (tuple, list)) else value
    except (TypeError, ValueError) as e:
      raise ConfigError(f"{key}={text!r}: {e}") from None
  return cfg


# ---- the CPU profile --------------------------------------------------------------------------

# What `train.py` applies with no accelerator (before any --set, so an explicit --set wins),
# with `CPU_PROFILE_BY_KIND`'s settings for the config's env kind after it: a learner sized for
# a 2-core CPU, where SGD, not the env, costs the time. Found by measurement
# (results/cpu_profile_room_l1.json, from benchmarks/cpu_profile.py).
CPU_PROFILE = (
    "sac.num_envs=8",
    "sac.batch_size=128",
    "sac.grad_updates_per_step=4",
    "sac.hidden_sizes=(64,64)",
    "sac.learning_rate=0.001",
    "sac.alpha_learning_rate=0.001",
    "sac.min_replay_size=2048",
    "sac.max_replay_size=200000",
    "train.steps_per_call=100",
    "train.eval_every=30000",
    "train.eval_episodes=64",
    "train.final_eval_episodes=256",
    # one compiled rollout for both evaluation sizes (the final eval's 256 episodes in 4 calls
    # of 64): a program fewer to compile at start-up, on a CPU where compiling is most of it
    # (results/time_to_success_room_l1_cpu_eval_batch.json)
    "train.eval_batch=64",
)


# The smallest sizes at which a run still goes through the whole loop (replay fill, train calls,
# evals, checkpoints): a smoke run, not a trained skill. Applied after `CPU_PROFILE`. The test
# suite's train.py runs (tests/test_training.py) and notebook 02's small mode both use exactly
# these, so that they lower to the same programs and one compile, kept in the session's XLA
# cache, serves both (a different size here would be a different program to compile).
SMOKE = (
    "sac.num_envs=8",
    "sac.batch_size=32",
    "sac.grad_updates_per_step=2",
    "sac.hidden_sizes=(32,32)",
    "sac.min_replay_size=16",
    "sac.max_replay_size=1000",
    "env.episode_length=30",
    "train.steps_per_call=5",
    "train.eval_episodes=8",
    "train.final_eval_episodes=8",
    "train.eval_batch=0",  # both sizes are 8: one program without batches
    # the first calls compile their own programs (tests that fake evaluations compile none)
    "train.precompile=False",
)


# What the CPU profile adds for one env kind, after `CPU_PROFILE`. For the room skill:
# - The contact bonus is paid only on steps that move the parcel: at the profile's settings,
#   some seeds otherwise push the parcel partway and then hold it in contact to the episode's
#   end (results/reward_terms_room_l1_cpu_profile_seeds.json). On a 2-core CPU, seeds 0-7 of
#   room_l1 reached the target 5 times of 8 ungated (results/cpu_profile_room_l1_seed{1..7}
#   .json, seed 0 the profile's own run before the gate: results/cpu_profile_room_l1.json at
#   6e32647) and 8 times of 8 gated (results/cpu_profile_room_l1_seed*_cgate.json). Under the
#   fast GPU settings the gate moved which seeds fail without curing them (README, "Training
#   runs"), so it is not the configs' default.
# - The replay fill acts with the heuristic pusher for 1,024 steps of the 8 envs (about four
#   heuristic episodes each; `sac.fill_with`). Gated, seeds 0-7 were confirmed after the env
#   steps of results/cpu_profile_room_l1_seed*_cgate_hfill8k.json, against
#   ..._cgate.json's with the uniform fill of 2,048 (README, "On a CPU"); a fill of 2,048 by
#   the pusher (..._cgate_hfill.json) was faster on some seeds and slower on others.
# A fresh run's alone take the fill's settings (`FRESH_FILL`): a warm start fills with its
# policy, and a residual env's zero action already is a pusher's (`validate` refuses a pusher
# fill beside it).
FRESH_FILL = ("sac.fill_with", "sac.min_replay_size")
CPU_PROFILE_BY_KIND = {
    "room": ("env.reward.contact_min_progress=0.001", "sac.fill_with=heuristic",
             "sac.min_replay_size=8192"),
}


def cpu_profile_items(env_kind: str, init_from: bool = False,
                      residual: bool = False) -> tuple[str, ...]:
  """The CPU profile's overrides for a config of ``env_kind``: `CPU_PROFILE`, then the kind's
  own (`CPU_PROFILE_BY_KIND`). A warm start (``init_from``) keeps the network sizes of the
  policy it starts from; it and a residual env (``residual``) take no `FRESH_FILL` setting."""
  items = tuple(o for o in CPU_PROFILE
                if not (init_from and o.startswith("sac.hidden_sizes=")))
  return items + tuple(o for o in CPU_PROFILE_BY_KIND.get(env_kind, ())
                       if not ((init_from or residual) and o.split("=", 1)[0] in FRESH_FILL))


def cpu_profile_of(cfg) -> tuple[str, ...]:
  """`cpu_profile_items` for config ``cfg`` (a ConfigDict, or a saved run's config as a dict):
  its env kind, whether it warm-starts and whether its env is residual."""
  env = cfg.get("env") or {}
  return cpu_profile_items(str(cfg.get("env_kind", "")), init_from=bool(cfg.get("init_from")),
                           residual=bool(env.get("residual")))


def apply_cpu_profile(cfg: ml_collections.ConfigDict) -> list[str]:
  """Applies the CPU profile (`cpu_profile_of` the config) to ``cfg`` (in place); -> the
  overrides applied."""
  items = list(cpu_profile_of(cfg))
  apply_overrides(cfg, items)
  return items


# ---- range checks -----------------------------------------------------------------------------

# key -> (check, what it must be); checked before anything is built, so that a bad value is a
# one-line error naming its key instead of a crash deep inside jax later
_POSITIVE = "an integer > 0"
_CHECKS = {
    "sac.num_envs": (lambda v: v > 0, _POSITIVE),
    "sac.batch_size": (lambda v: v > 0, _POSITIVE),
    "sac.grad_updates_per_step": (lambda v: v > 0, _POSITIVE),
    "sac.max_replay_size": (lambda v: v > 0, _POSITIVE),
    "sac.min_replay_size": (lambda v: v >= 0, "an integer >= 0"),
    "sac.critic_warmup_steps": (lambda v: v >= 0, "an integer >= 0"),
    "sac.mean_penalty": (lambda v: v >= 0, ">= 0"),
    "sac.target_entropy": (lambda v: -10 <= v < 0.693,
                           "in [-10, log 2 = 0.693) nats per action dimension"),
    "sac.hidden_sizes": (lambda v: len(v) > 0 and all(int(h) > 0 for h in v),
                         "a non-empty tuple of layer sizes > 0"),
    "sac.learning_rate": (lambda v: v > 0, "> 0"),
    "sac.alpha_learning_rate": (lambda v: v > 0, "> 0"),
    "sac.discounting": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    "sac.tau": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    "sac.reward_scaling": (lambda v: v > 0, "> 0"),
    "sac.fill_with": (lambda v: v == "uniform" or v in PUSHERS,
                      "'uniform' or a heuristic pusher: " + ", ".join(repr(n) for n in PUSHERS)),
    "env.episode_length": (lambda v: v > 0, _POSITIVE),
    "env.residual": (lambda v: v == "" or (v in PUSHERS and not is_noisy(v)),
                     "'' (off) or a heuristic pusher without noise: "
                     + ", ".join(repr(n) for n in PUSHERS if not is_noisy(n))),
    "env.residual_scale": (lambda v: v > 0, "> 0"),
    "env.reward.contact_min_progress": (
        lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and -0.2 < v < 0.2,
        "None (off) or a number of metres per step in (-0.2, 0.2)"),
    "train.num_timesteps": (lambda v: v > 0, _POSITIVE),
    "train.max_wall_time_s": (lambda v: v > 0, "> 0 (seconds)"),
    "train.steps_per_call": (lambda v: v > 0, _POSITIVE),
    "train.eval_every": (lambda v: v > 0, _POSITIVE),
    "train.eval_episodes": (lambda v: v > 0, _POSITIVE),
    "train.eval_gate": (lambda v: 0 <= v <= 1, "in [0, 1] (0: every eval runs)"),
    "train.eval_batch": (lambda v: v >= 0, "an integer >= 0 (episodes; 0: one batch per eval)"),
    "train.final_eval_episodes": (lambda v: v > 0, _POSITIVE),
    "train.target_success": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    "train.map_refresh_every": (lambda v: v >= 0, "an integer >= 0 (env steps; 0: never)"),
    "curriculum.advance_at": (lambda v: 0 <= v <= 1, "in [0, 1]"),
    "checkpoint.keep": (lambda v: v > 0, _POSITIVE),
    "checkpoint.every_s": (lambda v: v >= 0, ">= 0 (seconds; 0: off)"),
    "parallel.devices": (lambda v: v >= 0, "an integer >= 0 (0: all visible devices)"),
}
_SPLIT_OVER_DEVICES = ("sac.num_envs", "sac.batch_size", "sac.max_replay_size")


def _get(cfg, key):
  node = cfg
  for k in key.split("."):
    if k not in node:
      return None
    node = node[k]
  return node


def validate(cfg: ml_collections.ConfigDict, num_devices: int | None = None) -> None:
  """Range checks; the first bad value raises a one-line `ConfigError` naming its key.

  ``num_devices``: the devices visible (for ``parallel.devices=0``); without it the split over
  devices is checked only where ``parallel.devices`` names a count.
  """
  for key, (ok, what) in _CHECKS.items():
    v = _get(cfg, key)
    if v is not None and not ok(v):
      raise ConfigError(f"{key}={v!r}: must be {what}")
  n = int(_get(cfg, "parallel.devices") or 0) or num_devices
  if n:
    for key in _SPLIT_OVER_DEVICES:
      v = int(_get(cfg, key))
      if v % n:
        raise ConfigError(f"{key}={v} does not split evenly over {n} devices (make it a "
                          f"multiple of {n}, or set parallel.devices)")
  scene = _get(cfg, "env.scene")
  if scene is not None:
    from relay_mjx.sim.scene import SceneSpec, check_impl
    try:
      check_impl(SceneSpec(**{k: v for k, v in scene.items()
                              if k in SceneSpec.__dataclass_fields__}))
    except ValueError as e:
      raise ConfigError(f"env.{e}") from None
    if scene.get("impl", "jax") == "warp" and (n or 1) > 1:
      raise ConfigError("env.scene.impl='warp' runs on one device: set parallel.devices=1")
  if _get(cfg, "sac.fill_with") not in (None, "uniform") and _get(cfg, "env.residual"):
    raise ConfigError(f"sac.fill_with={cfg.sac.fill_with!r} fills the replay with a heuristic "
                      f"pusher's actions, but env.residual={cfg.env.residual!r} adds that "
                      "pusher to every action already: set sac.fill_with=uniform")
  if cfg.get("init_from_alpha") and not cfg.get("init_from"):
    raise ConfigError("init_from_alpha=True starts from a saved policy's alpha, but init_from "
                      "is empty: set init_from=RUN (a run dir or results/policies/NAME), or "
                      "init_from_alpha=False")
  if cfg.sac.max_replay_size < cfg.sac.num_envs:
    raise ConfigError(f"sac.max_replay_size={cfg.sac.max_replay_size} must be at least "
                      f"sac.num_envs={cfg.sac.num_envs} (one step of every env)")
  if cfg.sac.min_replay_size > cfg.sac.max_replay_size:
    raise ConfigError(f"sac.min_replay_size={cfg.sac.min_replay_size} must be at most "
                      f"sac.max_replay_size={cfg.sac.max_replay_size} (the replay fill "
                      "would never end)")
  lessons = tuple(cfg.curriculum.lessons) or (cfg.env.lesson,)  # as the training loop reads it
  budgets = tuple(cfg.curriculum.budget_s)
  if budgets and len(budgets) != len(lessons):
    raise ConfigError(f"curriculum.budget_s={budgets!r}: one budget per lesson of "
                      f"curriculum.lessons={lessons!r}")
  if any(b <= 0 for b in budgets):
    raise ConfigError(f"curriculum.budget_s={budgets!r}: every budget must be > 0 (seconds)")


def describe(name: str) -> str:
  """The first line of ``configs/NAME.py``'s docstring (read without running the file)."""
  with open(os.path.join(CONFIG_DIR, name + ".py"), encoding="utf-8") as f:
    doc = ast.get_docstring(ast.parse(f.read())) or ""
  return (doc.strip().splitlines() or [""])[0]


def corridor_config(name: str, lesson: int, affordance: bool) -> ml_collections.ConfigDict:
  """A Corridor Helper Pushing config, with or without the Affordance Net.

  A config and its ``_noaff`` twin differ in ``affordance.enabled`` alone: with it, f_psi is
  harvested, pre-trained and trained jointly with SAC, and the networks see {obs, A_t, p_push};
  without it they see the observation alone (the same env, the same observation).
  """
  c = train_config(name, "corridor", lesson=lesson)
  c.affordance.enabled = affordance
  # a multiple of num_envs (the affordance windows index the ring by env)
  c.sac.max_replay_size = 1 << 20
  # training starts spread along the whole corridor, a quarter of them with the robot off a
  # random side of the parcel: every batch meets the bends (evaluations start at the zone)
  c.env.start.spread = 1.0
  c.env.start.robot_anywhere = 0.25
  # observation and action in the field's frame: a push down any corridor looks like a push
  # along +x (world-frame corridor policies failed on every corridor they were not trained on:
  # results/ablations/world_frame/corridor_transfer.json)
  c.env.obs_frame = "field"
  if lesson == 2:
    # lesson 2 trains as the curriculum 1 -> 2 in one process: the straight corridor first
    # teaches the push, then the long maze corridor with its two bends
    c.curriculum.lessons = (1, 2)
    c.curriculum.budget_s = (200.0, 340.0)
  return c


# room_l1_fast's small learner: 64x64 networks, learning rates 1e-3, 512 envs, batch 512, 16 SGD
# steps per env step (results/time_to_success_room_l1_fast_gpu.json)
FAST_SAC = dict(learning_rate=1e-3, alpha_learning_rate=1e-3, hidden_sizes=(64, 64),
                num_envs=512, batch_size=512, grad_updates_per_step=16)


def room_fast_link(name: str, lesson: int, init_from: str) -> ml_collections.ConfigDict:
  """A link of the fast room chain (room_l2_fast, room_l3_fast): room lesson ``lesson``,
  warm-started from ``init_from`` (the lesson before's published 64x64 policy, with its entropy
  temperature) with `FAST_SAC`, evals every 100,000 env steps gated at 0.5 and compiled in
  the background. The fill acts with the warm-started policy (a warm start's default)."""
  c = train_config(name, "room", lesson=lesson)
  c.sac.update(**FAST_SAC)
  c.train.update(eval_every=100_000, eval_gate=0.5, precompile_evals_later=True)
  c.init_from = init_from
  c.init_from_alpha = True
  return c
