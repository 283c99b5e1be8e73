"""The pure-functional env API (MuJoCo Playground / Brax convention).

An `Env` holds only static things (models, numpy ids, locked config) and per-map arrays; all that
changes lives in `State`. ``reset(key) -> State`` and ``step(state, action) -> State`` are pure,
so they jit, vmap and scan.
"""

from __future__ import annotations

import abc
import contextlib
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from mujoco import mjx


@struct.dataclass
class State:
  data: mjx.Data  # physics state of one scene
  obs: jax.Array  # (observation_size,) float32
  reward: jax.Array  # () float32, scaled sum of the reward terms
  done: jax.Array  # () float32, 1.0 when the episode ended at this step
  metrics: dict[str, jax.Array] = struct.field(default_factory=dict)  # () float32 each
  info: dict[str, Any] = struct.field(default_factory=dict)  # per-episode bookkeeping


class Env(abc.ABC):
  """Base class: subclasses implement `reset` and `step` and set ``action_size``."""

  @abc.abstractmethod
  def reset(self, key: jax.Array) -> State:
    ...

  @abc.abstractmethod
  def step(self, state: State, action: jax.Array) -> State:
    ...

  @property
  @abc.abstractmethod
  def action_size(self) -> int:
    ...

  @property
  def observation_size(self) -> int:
    shape = jax.eval_shape(self.reset, jax.random.PRNGKey(0)).obs.shape
    return int(shape[-1])

  @property
  def unwrapped(self) -> "Env":
    return self

  @property
  def params(self) -> Any:
    """The env's data that jitted functions take as an argument (a pytree; None: none, all of
    it is the compiled step's constants). A batch of maps returns its map arrays."""
    return None

  @contextlib.contextmanager
  def bind(self, params: Any):
    """Within the block the env reads its data from ``params`` (e.g. the tracers of a jitted
    function's argument); no data (the default): nothing to bind."""
    if params is not None:
      raise ValueError(f"{type(self).__name__} holds no data to bind")
    yield self

  def for_evaluation(self) -> "Env":
    """The env that evaluations run: the task itself. An env whose training starts differ from
    the task's (the corridor's spread starts) returns one without them; most return self."""
    return self


def strong_types(tree):
  """Drops weak types from every leaf (a weak-typed leaf makes the second jit call retrace)."""
  return jax.tree.map(lambda x: jnp.asarray(x, dtype=jnp.asarray(x).dtype), tree)
