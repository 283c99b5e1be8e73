"""Named training configs: construction, loading by name, and dotted ``key=value`` overrides."""

from __future__ import annotations

import ast
import difflib
import importlib.util
import os

import ml_collections

from relay_mjx.agents import affordance, sac
from relay_mjx.envs import default_config as env_default_config

REPO = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
CONFIG_DIR = os.path.join(REPO, "configs")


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
      train=ml_collections.ConfigDict(dict(
          num_timesteps=20_000_000,  # env transitions (all envs together)
          max_wall_time_s=540.0,  # stop (and checkpoint) after this much wall time
          steps_per_call=50,  # train steps per jitted call (one progress update each)
          eval_every=500_000,  # env steps between evaluations (each also checkpoints)
          eval_episodes=256,
          final_eval_episodes=1024,
          target_success=0.9,  # stop early once an eval reaches it (when stop_at_target)
          stop_at_target=True,
          # before stopping (or advancing a curriculum) at the target, confirm it on a fresh
          # eval of final_eval_episodes (the final eval's episodes, reused as the final eval):
          # a lucky eval_episodes eval does not end the run
          confirm_at_target=True,
          publish=False,  # write results/NAME.json, curves and results/policies/NAME/
          progress_bar=True,
      )),
      checkpoint=ml_collections.ConfigDict(dict(
          keep=3,  # complete checkpoints kept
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


def apply_overrides(cfg: ml_collections.ConfigDict, overrides: list[str]) -> ml_collections.ConfigDict:
  """Applies ``key=value`` strings; an unknown key or a badly typed value raises `ConfigError`."""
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
  if lesson == 2:
    # lesson 2 trains as the curriculum 1 -> 2 in one process: from scratch the long maze
    # corridor gives almost no reward (the heuristic pusher succeeds 0.012 there)
    c.curriculum.lessons = (1, 2)
    c.curriculum.budget_s = (200.0, 340.0)
  return c
