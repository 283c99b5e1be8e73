"""A point mass reaching a goal: a tiny task in the same Env API, for testing learners fast."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import ml_collections

from relay_mjx.envs.base import Env, State


def default_config() -> ml_collections.ConfigDict:
  return ml_collections.ConfigDict(dict(
      episode_length=50, dt=0.1, max_speed=1.0, arena=1.0, success_radius=0.1))


class PointMass(Env):
  """Velocity-controlled point in [-arena, arena]^2; reward = decrease of distance to the goal."""

  kind = "point_mass"

  def __init__(self, config: ml_collections.ConfigDict | None = None):
    self.config = config or default_config()

  @property
  def action_size(self) -> int:
    return 2

  def _obs(self, pos, goal):
    return jnp.concatenate([pos, goal - pos])

  def reset(self, key):
    a = self.config.arena
    kp, kg = jax.random.split(key)
    pos = jax.random.uniform(kp, (2,), minval=-a, maxval=a)
    goal = jax.random.uniform(kg, (2,), minval=-a, maxval=a)
    z = jnp.float32(0)
    return State(data=dict(pos=pos, goal=goal), obs=self._obs(pos, goal), reward=z, done=z,
                 metrics=dict(success=z, nonfinite=z), info={})

  def step(self, state, action):
    c = self.config
    d = state.data
    a = jnp.clip(action, -1.0, 1.0)
    pos = jnp.clip(d["pos"] + a * c.max_speed * c.dt, -c.arena, c.arena)
    before = jnp.linalg.norm(d["goal"] - d["pos"])
    after = jnp.linalg.norm(d["goal"] - pos)
    success = after < c.success_radius
    reward = (before - after) * 10.0 + success * 5.0
    data = dict(pos=pos, goal=d["goal"])
    return state.replace(data=data, obs=self._obs(pos, d["goal"]), reward=reward,
                         done=success.astype(jnp.float32),
                         metrics=dict(success=success.astype(jnp.float32),
                                      nonfinite=jnp.float32(0)))
