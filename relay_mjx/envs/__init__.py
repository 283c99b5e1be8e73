"""Pure-functional pushing envs and their registry."""

from __future__ import annotations

import difflib

import ml_collections

from relay_mjx.envs.base import Env, State
from relay_mjx.envs.corridor import CorridorEnv
from relay_mjx.envs.room import RoomEnv
from relay_mjx.envs.standby import StandbyEnv
from relay_mjx.envs.wrappers import TrainingEnv
from relay_mjx.envs import corridor as _corridor
from relay_mjx.envs import room as _room
from relay_mjx.envs import standby as _standby
from relay_mjx.maps.layout import Layout, load_map

_KINDS = {"room": (RoomEnv, lambda lesson: _room.default_config()),
          "corridor": (CorridorEnv, lambda lesson: _corridor.default_config(lesson or 1)),
          "standby": (StandbyEnv, lambda lesson: _standby.default_config())}
# What a lesson means, one table per kind: the env fields a lesson sets (beyond ``lesson``).
LESSONS = {"room": _room.LESSONS, "corridor": _corridor.LESSONS, "standby": _standby.LESSONS}


def lesson_config(kind: str, config: ml_collections.ConfigDict,
                  lesson: int) -> ml_collections.ConfigDict:
  """``config`` moved to ``lesson``: a copy with ``lesson`` and the fields that the kind's lesson
  table gives that lesson (a corridor lesson's map and zones, say). Moving to the lesson it is
  already at changes nothing, so explicit settings (a map of one's own) are kept."""
  if kind not in LESSONS:
    raise ValueError(f"unknown env kind {kind!r}; known: {', '.join(sorted(LESSONS))}")
  if int(lesson) not in LESSONS[kind]:
    raise ValueError(f"{kind} lessons are {sorted(LESSONS[kind])}, not {lesson}")
  cfg = config.copy_and_resolve_references()
  if int(lesson) != int(cfg.lesson):
    with cfg.unlocked():
      cfg.update(LESSONS[kind][int(lesson)])
  cfg.lesson = int(lesson)
  return cfg


def default_config(kind: str, lesson: int | None = None) -> ml_collections.ConfigDict:
  if kind not in _KINDS:
    raise ValueError(f"unknown env kind {kind!r}; known: {', '.join(sorted(_KINDS))} "
                     "(the relay is relay_mjx.envs.relay.RelayEnv, built from a route)")
  cfg = _KINDS[kind][1](lesson)
  if lesson is not None:
    cfg.lesson = lesson
  return cfg


def make_env(kind: str, map: str | Layout | None = None, lesson: int | None = None,
             config: ml_collections.ConfigDict | None = None, sizes: dict | None = None,
             headroom: bool = False, **overrides) -> Env:
  """Builds an env of ``kind`` ('room', 'corridor' or 'standby').

  ``map``: a shipped map name, a file path, map text or a `Layout` (default: the lesson's map).
  ``config``: a full env config (default: the kind's `default_config`); ``overrides`` are merged
  into it, nested dicts merging into sub-configs; an unknown key raises. ``sizes`` and
  ``headroom``, for a batch of maps (``maps``): how its arrays are padded
  (`relay_mjx.envs.push.PushEnv`).
  """
  cfg = config.copy_and_resolve_references() if config is not None else default_config(kind,
                                                                                          lesson)
  if lesson is not None:
    cfg.lesson = lesson
  layout = None
  if isinstance(map, Layout):
    layout = map
  elif map is not None:
    cfg.map = map
  if map is not None and overrides.get("maps"):
    raise ValueError("give one map (map=) or a batch of maps (maps=), not both")
  if map is not None and cfg.get("maps", ""):
    cfg.maps = ""  # the map given, not the config's batch of maps
  cfg.lock()
  _check_keys(kind, cfg, overrides)
  cfg.update(overrides)
  if layout is None and cfg.get("maps", ""):
    from relay_mjx.maps.sets import load_maps
    return _KINDS[kind][0](cfg, layouts=load_maps(cfg.maps), sizes=sizes, headroom=headroom)
  if layout is None:
    layout = load_map(cfg.map)
  return _KINDS[kind][0](cfg, layout)


def _check_keys(kind, cfg, overrides, prefix=""):
  """Unknown override keys raise a KeyError naming them and the closest known keys."""
  for k, v in overrides.items():
    if k not in cfg:
      close = difflib.get_close_matches(k, list(cfg.keys()), n=3)
      hint = f"; did you mean {', '.join(prefix + c for c in close)}?" if close else ""
      raise KeyError(f"unknown {kind} env option {prefix + k!r}{hint}")
    if isinstance(v, dict) and isinstance(cfg[k], ml_collections.ConfigDict):
      _check_keys(kind, cfg[k], v, prefix + k + ".")


__all__ = ["Env", "State", "RoomEnv", "CorridorEnv", "StandbyEnv", "TrainingEnv", "make_env", "default_config",
           "lesson_config", "LESSONS"]
