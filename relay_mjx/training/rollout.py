"""Evaluation rollouts: many parallel episodes of a policy, counted to their first end."""

from __future__ import annotations

import functools
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np


def evaluate_policy(env, policy: Callable, key: jax.Array, episodes: int,
                    episode_length: int | None = None, batch: int | None = None,
                    params: Any = None) -> dict:
  """Runs ``episodes`` episodes of ``policy(obs) -> action`` (batched, deterministic given key).

  With ``params`` given, ``policy`` is ``policy(params, obs) -> action`` and the params are an
  argument of the jitted rollout, which is cached per (env, policy, episode_length): evaluating
  new params of the same shapes (every eval of a training run) reuses the compiled rollout.
  (A policy closing over its params is a new function each time and recompiles the whole env
  rollout at every call: tens of seconds per eval for the MJX envs.)

  Each episode runs to its first ``done`` or ``episode_length`` steps. Returns numpy arrays per
  episode: ``success``, ``return``, ``length``, and ``nonfinite``.
  """
  episode_length = int(episode_length or env.config.episode_length)
  batch = int(batch or episodes)
  if params is None:
    closed = policy
    run = functools.partial(_batched_rollout(env, lambda _, obs: closed(obs), episode_length),
                            params=None)
  else:
    run = functools.partial(_cached_rollout(env, policy, episode_length), params=params)
  out = []
  keys = jax.random.split(key, episodes)
  for i in range(0, episodes, batch):
    k = keys[i:i + batch]
    if k.shape[0] < batch:  # pad the last batch so the jitted rollout keeps one shape
      k = jnp.concatenate([k, keys[:batch - k.shape[0]]])
    out.append(jax.device_get(run(k)))
  res = {name: np.concatenate([o[name] for o in out])[:episodes] for name in out[0]}
  return res


def _batched_rollout(env, policy, episode_length):
  @jax.jit
  def run(keys, params):
    state = jax.vmap(env.reset)(keys)
    b = keys.shape[0]
    z = jnp.zeros(b, jnp.float32)

    def body(carry, _):
      s, alive, ret, length, succ, bad = carry
      ns = jax.vmap(env.step)(s, policy(params, s.obs))
      ret = ret + alive * ns.reward
      length = length + alive
      succ = jnp.maximum(succ, alive * ns.metrics["success"])
      bad = jnp.maximum(bad, alive * ns.metrics["nonfinite"])
      alive = alive * (1.0 - ns.done)
      return (ns, alive, ret, length, succ, bad), None

    init = (state, jnp.ones(b, jnp.float32), z, z, z, z)
    (_, _, ret, length, succ, bad), _ = jax.lax.scan(body, init, None, length=episode_length)
    return {"success": succ, "return": ret, "length": length, "nonfinite": bad}
  return run


_cached_rollout = functools.lru_cache(maxsize=16)(_batched_rollout)


def wilson_ci(successes: float, n: int, z: float = 1.96) -> tuple[float, float]:
  """95% Wilson score interval of a success rate."""
  if n == 0:
    return (0.0, 1.0)
  p = successes / n
  den = 1 + z * z / n
  c = (p + z * z / (2 * n)) / den
  h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
  return (max(0.0, c - h), min(1.0, c + h))
