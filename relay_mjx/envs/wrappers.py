"""Training wrappers: batch, episode length, truncation and full auto-reset.

`TrainingEnv` vmaps an env over a batch and, on every step, replaces each finished episode by a
*fresh* random start (a new key per reset, never a cached first state). It keeps what a learner
needs to bootstrap correctly across resets:

- ``info['truncation']``: 1.0 where the episode hit ``episode_length`` without terminating;
- ``info['terminal_obs']``: the observation reached by this step, before any reset replaced it;
- ``info['steps']``: steps taken in the current episode;
- ``info['episode_return']`` / ``info['episode_length']`` / ``info['episode_success']``: the
  totals of the episode that ended at this step (valid where ``done``), for logging.

Non-finite physics is handled inside the env (ends the episode with zero reward); the wrapper
resets such an episode like any other and its count flows through ``metrics['nonfinite']``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from relay_mjx.envs.base import Env, State


class TrainingEnv(Env):
  def __init__(self, env: Env, episode_length: int):
    self.env = env
    self.episode_length = int(episode_length)

  @property
  def action_size(self) -> int:
    return self.env.action_size

  @property
  def observation_size(self) -> int:
    return self.env.observation_size

  @property
  def unwrapped(self) -> Env:
    return self.env.unwrapped

  @property
  def params(self):
    return self.env.params

  def bind(self, params):
    return self.env.bind(params)

  def _init_info(self, state: State, key: jax.Array) -> State:
    z = jnp.zeros_like(state.reward)
    info = dict(state.info, rng=key, steps=z, truncation=z, terminal_obs=state.obs,
                ret=z, episode_return=z, episode_length=z, episode_success=z)
    return state.replace(info=info)

  def reset(self, keys: jax.Array) -> State:
    """``keys``: (B, 2) PRNG keys (one per episode)."""
    def one(key):
      k_reset, k_next = jax.random.split(key)
      return self._init_info(self.env.reset(k_reset), k_next)
    return jax.vmap(one)(keys)

  def step(self, state: State, action: jax.Array) -> State:
    """``action``: (B, action_size)."""
    def one(s: State, a: jax.Array) -> State:
      bookkeeping = {k: s.info[k] for k in ("rng", "steps", "ret")}
      inner = s.replace(info={k: v for k, v in s.info.items()
                              if k not in ("rng", "steps", "truncation", "terminal_obs", "ret",
                                           "episode_return", "episode_length",
                                           "episode_success")})
      ns = self.env.step(inner, a)
      steps = bookkeeping["steps"] + 1
      ret = bookkeeping["ret"] + ns.reward
      truncation = jnp.where((steps >= self.episode_length) & (ns.done == 0), 1.0, 0.0)
      done = jnp.maximum(ns.done, truncation)
      k_reset, k_next = jax.random.split(bookkeeping["rng"])
      fresh = self.env.reset(k_reset)
      pick = lambda new, old: jnp.where(done > 0, new, old)
      data = jax.tree.map(pick, fresh.data, ns.data)
      obs = pick(fresh.obs, ns.obs)
      info = jax.tree.map(pick, fresh.info, ns.info)
      info.update(rng=k_next, steps=jnp.where(done > 0, 0.0, steps), truncation=truncation,
                  terminal_obs=ns.obs, ret=jnp.where(done > 0, 0.0, ret), episode_return=ret,
                  episode_length=steps, episode_success=ns.metrics["success"])
      return ns.replace(data=data, obs=obs, done=done, info=info)
    return jax.vmap(one)(state, action)
