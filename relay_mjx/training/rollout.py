"""Evaluation rollouts: many parallel episodes of a policy, counted to their first end."""

from __future__ import annotations

import contextlib
import functools
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec as P


def evaluate_policy(env, policy: Callable, key: jax.Array, episodes: int,
                    episode_length: int | None = None, batch: int | None = None,
                    params: Any = None, compiler_options: dict | None = None,
                    maps: np.ndarray | None = None, mesh: Mesh | None = None,
                    sample: bool = False) -> dict:
  """Runs ``episodes`` episodes of ``policy(obs) -> action`` (batched, deterministic given key).

  ``sample``: ``policy(obs, key) -> action`` draws the action (a SAC policy's sampled action,
  `relay_mjx.agents.policy.Policy.apply_sample`), one obs at a time, with a key of its episode
  and step (from the episode's key: an episode draws the same actions in any batch).

  With ``params`` given, ``policy`` is ``policy(params, obs) -> action`` and the params are an
  argument of the jitted rollout, which is cached per (env, policy, episode_length): evaluating
  new params of the same shapes (every eval of a training run) reuses the compiled rollout.
  (A policy closing over its params is a new function each time and recompiles the whole env
  rollout at every call: tens of seconds per eval for the MJX envs.)

  Each episode runs to its first ``done`` or ``episode_length`` steps; the rollout stops as soon
  as every episode of a batch is done (what it returns is the same as running all
  ``episode_length`` steps: a done episode adds nothing). Returns numpy arrays per
  episode: ``success``, ``return``, ``length``, and ``nonfinite``. ``compiler_options`` go to
  the rollout's `jax.jit` (e.g. XLA's optimisation level; they change speed, not results).
  ``maps`` (episodes,), for an env on a batch of maps: the map of each episode (default: each
  reset draws one); such an env's results also hold ``map``, each episode's map.

  ``mesh`` (a learner's `jax.sharding.Mesh`): the episodes of each batch are split over its
  devices (``batch`` is rounded up to a multiple of their number) and ``params`` must be
  replicated on it, as a training state is. The results are the same as without it. Besides
  using every device, it traces the rollout in the same context as the learner's own
  `shard_map` programs, so the physics step a training process has traced already (its jitted
  `relay_mjx.sim.scene` step) is reused rather than traced again for its evaluations.
  """
  run, calls = _rollout_calls(env, policy, key, episodes, episode_length, batch, params,
                              compiler_options, maps, mesh, sample)
  out = [jax.device_get(run(*args, **kw)) for args, kw in calls]
  res = {name: np.concatenate([o[name] for o in out])[:episodes] for name in out[0]}
  return res


def lower_evaluate(env, policy: Callable, key: jax.Array, episodes: int,
                   episode_length: int | None = None, batch: int | None = None,
                   params: Any = None, compiler_options: dict | None = None,
                   maps: np.ndarray | None = None, mesh: Mesh | None = None,
                   sample: bool = False, also: tuple[int, ...] = ()) -> jax.stages.Lowered:
  """The rollout program `evaluate_policy` with these arguments (``params`` given) runs,
  traced and lowered but not compiled. Compiling it (in any thread) fills the cache that
  `evaluate_policy` looks in, so its call then compiles nothing. ``also``: other episode
  counts run through the same program (a ``batch``): their keys' split, slices and padding,
  small programs of their own, are compiled here, so their calls compile nothing either."""
  if params is None:
    raise ValueError("lower_evaluate needs params: only a rollout taking them is cached")
  for n in also:
    _rollout_calls(env, policy, key, n, episode_length, batch, params, compiler_options, maps,
                   mesh, sample)
  run, calls = _rollout_calls(env, policy, key, episodes, episode_length, batch, params,
                              compiler_options, maps, mesh, sample)
  args, kw = calls[0]  # every batch has one shape: one program
  return run.lower(*args, **kw)


def _rollout_calls(env, policy, key, episodes, episode_length, batch, params, compiler_options,
                   maps, mesh, sample):
  """-> (the jitted rollout, [(args, kwargs) of each batch's call])."""
  opts = tuple(sorted((compiler_options or {}).items()))  # hashable: part of the cache key
  episode_length = int(episode_length or env.config.episode_length)
  batch = int(batch or episodes)
  if mesh is not None:
    batch = -(-batch // mesh.devices.size) * mesh.devices.size
  if params is None:
    closed = policy
    run = _batched_rollout(env, lambda _, *x: closed(*x), episode_length, opts, mesh, sample)
  else:
    run = _cached_rollout(env, policy, episode_length, opts, mesh, sample)
  # the env's data (a batch of maps' arrays) is an argument, so that an env that moved on to
  # other maps of the same sizes (`PushEnv.load`) reuses the compiled rollout
  env_params = getattr(env, "params", None)
  keys = jax.random.split(key, episodes)
  ms = None if maps is None else jnp.asarray(np.asarray(maps).reshape(episodes), jnp.int32)
  calls = []
  for i in range(0, episodes, batch):
    k = keys[i:i + batch]
    m = None if ms is None else ms[i:i + batch]
    if k.shape[0] < batch:  # pad the last batch so the jitted rollout keeps one shape
      k = jnp.concatenate([k, keys[:batch - k.shape[0]]])
      m = None if m is None else jnp.concatenate([m, ms[:batch - m.shape[0]]])
    calls.append(((k,), dict(params=params, maps=m, env_params=env_params)))
  return run, calls


def action_key(episode_key: jax.Array, t) -> jax.Array:
  """The key a sampled policy draws its action with at step ``t`` of the episode whose reset
  key is ``episode_key`` (another stream of that key than its reset's). Every sampled rollout
  (`evaluate_policy`, `trace_policy`, benchmarks/reward_terms.py) draws with it, so an episode
  draws the same actions in any of them and in any batch."""
  return jax.random.fold_in(jax.random.fold_in(episode_key, 1), t)


def trace_policy(env, policy: Callable, key: jax.Array, episodes: int,
                 episode_length: int | None = None, sample: bool = False,
                 metrics: tuple[str, ...] = ()) -> dict:
  """Like `evaluate_policy` (``sample`` too: ``policy(obs, key)``, the same keys), and every
  step's poses, for pictures and videos: one jitted, vmapped scan. Returns numpy arrays ``qpos``
  (E, T, nq), ``parcel_xy`` (E, T, 2), ``robot_xy`` (E, T, 2) (the env's driven robot) and
  ``done`` (E, T) (True from the step that ended the episode on; the env stops moving its robot
  there), ``success`` (E,). ``metrics``: names of the env's ``State.metrics`` (e.g.
  ``"dist_to_goal"``) also returned per step, (E, T) each, frozen like the poses."""
  episode_length = int(episode_length or env.config.episode_length)
  sc = env.unwrapped.scene if hasattr(env, "unwrapped") else env.scene
  rob = sc.robot_qpos[getattr(env, "active", 0)]

  @jax.jit
  def run(keys):
    def one(k):
      def body(c, t):
        s, done, ok = c
        a = policy(s.obs, action_key(k, t)) if sample else policy(s.obs)
        a = jnp.where(done, 0.0, a)
        s2 = env.step(s, a)
        s = jax.tree.map(lambda x, y: jnp.where(done, x, y), s, s2)
        ok = ok | (~done & (s.metrics["success"] > 0))
        done = done | (s.done > 0)
        q = s.data.qpos
        return (s, done, ok), dict(qpos=q, parcel_xy=q[sc.parcel_qpos[:2]], robot_xy=q[rob],
                                   done=done, **{m: s.metrics[m] for m in metrics})
      s0 = env.reset(k)
      (_, _, ok), tr = jax.lax.scan(body, (s0, jnp.bool_(False), jnp.bool_(False)),
                                    jnp.arange(episode_length))
      return tr | dict(success=ok)
    return jax.vmap(one)(keys)
  return jax.tree.map(np.asarray, jax.device_get(run(jax.random.split(key, episodes))))


def _batched_rollout(env, policy, episode_length, opts=(), mesh=None, sample=False):
  @functools.partial(jax.jit, compiler_options=dict(opts) or None)
  def run(keys, params, maps=None, env_params=None):
    if mesh is None:
      return rollout(reset(keys, maps, env_params), keys, params, env_params)
    # as the learner does it: the resets in one shard_map, the episodes in another that takes
    # their states as split inputs. The physics step is then traced with the same types as in
    # the learner's programs (whose env states are split inputs), and its traced form is reused.
    split = P(mesh.axis_names)  # the episodes over every device of the mesh
    on_mesh = functools.partial(jax.shard_map, mesh=mesh, check_vma=False)
    state = on_mesh(reset, in_specs=(split, split, P()), out_specs=split)(keys, maps, env_params)
    return on_mesh(rollout, in_specs=(split, split, P(), P()), out_specs=split)(
        state, keys, params, env_params)

  def reset(keys, maps, env_params):
    with _bound(env, env_params):
      return (jax.vmap(env.reset)(keys) if maps is None
              else jax.vmap(lambda k, m: env.reset(k, m))(keys, maps))

  def act(params, obs, keys, t):  # keys: the episodes' reset keys
    if not sample:
      return policy(params, obs)
    return jax.vmap(lambda o, k: policy(params, o, action_key(k, t)))(obs, keys)

  def rollout(state, keys, params, env_params):
    b = state.reward.shape[0]
    z = jnp.zeros(b, jnp.float32)

    def body(carry):
      t, s, alive, ret, length, succ, bad = carry
      ns = jax.vmap(env.step)(s, act(params, s.obs, keys, t))
      ret = ret + alive * ns.reward
      length = length + alive
      succ = jnp.maximum(succ, alive * ns.metrics["success"])
      bad = jnp.maximum(bad, alive * ns.metrics["nonfinite"])
      alive = alive * (1.0 - ns.done)
      return t + 1, ns, alive, ret, length, succ, bad

    def running(carry):  # an episode that is done adds nothing: stop once all of them are
      return (carry[0] < episode_length) & jnp.any(carry[2] > 0)

    init = (jnp.int32(0), state, jnp.ones(b, jnp.float32), z, z, z, z)
    with _bound(env, env_params):
      _, _, _, ret, length, succ, bad = jax.lax.while_loop(running, body, init)
    out = {"success": succ, "return": ret, "length": length, "nonfinite": bad}
    if "map" in state.info:  # a batch of maps: which map each episode ran on
      out["map"] = state.info["map"]
    return out
  return run


_cached_rollout = functools.lru_cache(maxsize=16)(_batched_rollout)


def _bound(env, env_params):
  """``env.bind(env_params)``, for any env (one without `bind` holds no data)."""
  return env.bind(env_params) if env_params is not None else contextlib.nullcontext()


def wilson_ci(successes: float, n: int, z: float = 1.96) -> tuple[float, float]:
  """95% Wilson score interval of a success rate."""
  if n == 0:
    return (0.0, 1.0)
  p = successes / n
  den = 1 + z * z / n
  c = (p + z * z / (2 * n)) / den
  h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
  return (max(0.0, c - h), min(1.0, c + h))


def pooled_success(rows) -> dict | None:
  """Rows of ``success`` and ``episodes`` (per map, say) pooled into one: every episode counts
  once; None when there are none."""
  rows = list(rows)
  n = sum(r["episodes"] for r in rows)
  if not n:
    return None
  wins = sum(round(r["success"] * r["episodes"]) for r in rows)
  lo, hi = wilson_ci(float(wins), n)
  return dict(success=wins / n, success_ci95=[lo, hi], episodes=n, maps=len(rows))
