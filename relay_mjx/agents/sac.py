"""A jitted SAC learner built from brax.training parts.

Brax's own ``sac.train`` cannot serve (it breaks on jax >= 0.10 where
``jax.device_put_replicated`` is gone, refuses dict observations, saves only the policy, and has
no room for a second network), so this module composes its parts instead:

- networks: ``brax.training.agents.sac.networks.make_sac_networks`` (tanh-normal policy, twin Q);
- losses: ``brax.training.agents.sac.losses.make_losses`` (Haarnoja et al. 2018, eqs. 5, 7, 18);
- updates: ``brax.training.gradients.gradient_update_fn``;
- acting: ``brax.training.acting.actor_step``;
- observation normaliser: ``brax.training.acme.running_statistics``;
- replay: a ring buffer on ``brax.training.replay_buffers.QueueBase`` (Brax's
  ``UniformSamplingQueue`` rolls the whole buffer on every insert once it is full, which costs a
  full copy per step on a GPU; a ring write costs only the rows inserted).

Two departures from Brax's SAC, both deliberate:

- Truncated episodes bootstrap from the true final observation (the training wrapper keeps it in
  ``info['terminal_obs']``) with discount 1, instead of being masked out of the critic loss.
- ONE jitted `train_step` does everything per iteration: step all envs with the current policy,
  insert, and run ``grad_updates_per_step`` SGD steps. `train_steps` scans it. No ``pmap``: the
  leading (env) axis of every batch is a plain array axis, so the step can later be sharded over
  a device mesh with ``jax.sharding`` without a rewrite.

Everything that must survive a restart lives in one `TrainingState`.
"""

from __future__ import annotations

import functools
from typing import Any, Callable

import jax
import jax.numpy as jnp
import ml_collections
import optax
from brax.training import acting, gradients, replay_buffers, types
from brax.training.acme import running_statistics, specs
from brax.training.agents.sac import losses as sac_losses
from brax.training.agents.sac import networks as sac_networks
from flax import struct

from relay_mjx.envs.base import strong_types


def default_config() -> ml_collections.ConfigDict:
  return ml_collections.ConfigDict(dict(
      num_envs=512,  # parallel training envs
      batch_size=512,  # transitions per SGD step
      grad_updates_per_step=16,  # SGD steps per env step of all envs
      learning_rate=3e-4,
      alpha_learning_rate=3e-4,
      discounting=0.99,
      reward_scaling=1.0,
      tau=0.005,  # Polyak rate of the target Q
      hidden_sizes=(256, 256),
      layer_norm=True,  # LayerNorm in the Q network (stabilises high update-to-data ratios)
      normalize_observations=True,
      max_replay_size=1_000_000,
      min_replay_size=16384,  # transitions collected before learning (and after a bufferless resume)
      init_log_alpha=-2.3,  # alpha = 0.1: the shaped rewards are ~0.1-0.5 per step
  ))


@struct.dataclass
class TrainingState:
  """Everything that must survive a restart (the env state and replay buffer ride beside it)."""

  policy_params: Any
  policy_optimizer_state: Any
  q_params: Any
  q_optimizer_state: Any
  target_q_params: Any
  log_alpha: jax.Array  # ()
  alpha_optimizer_state: Any
  normalizer_params: running_statistics.RunningStatisticsState
  env_steps: jax.Array  # () int32, environment transitions collected
  grad_steps: jax.Array  # () int32
  key: jax.Array  # PRNG key driving acting and SGD
  # A second network trained in the same jitted step (the affordance net); empty when unused.
  aux_params: Any = struct.field(default_factory=dict)
  aux_optimizer_state: Any = struct.field(default_factory=dict)


class RingReplay(replay_buffers.QueueBase):
  """Uniform-sampling replay with a ring write (overwrites the oldest rows, no roll).

  State: ``insert_position`` is the next row to write (mod capacity); ``sample_position`` holds the
  number of valid rows (capped at capacity).
  """

  def insert_internal(self, buffer_state, samples):
    update = self._flatten_fn(samples)
    cap = self._data_shape[0]
    n = update.shape[0]
    rows = (buffer_state.insert_position + jnp.arange(n)) % cap
    data = buffer_state.data.at[rows].set(update.astype(self._data_dtype))
    return buffer_state.replace(
        data=data,
        insert_position=(buffer_state.insert_position + n) % cap,
        sample_position=jnp.minimum(buffer_state.sample_position + n, cap))

  def check_can_sample(self, buffer_state, shards):
    del buffer_state, shards

  def sample_internal(self, buffer_state):
    key, sample_key = jax.random.split(buffer_state.key)
    idx = jax.random.randint(sample_key, (self._sample_batch_size,), 0,
                             jnp.maximum(buffer_state.sample_position, 1))
    batch = jnp.take(buffer_state.data, idx, axis=0)
    return buffer_state.replace(key=key), self._unflatten_fn(batch)

  def size(self, buffer_state):
    return buffer_state.sample_position


class SAC:
  """SAC on a batched `TrainingEnv` (``reset(keys)``, ``step(states, actions)``)."""

  def __init__(self, env, config: ml_collections.ConfigDict):
    self.env = env
    self.config = c = config
    self.obs_size = env.observation_size
    self.action_size = env.action_size
    normalize = running_statistics.normalize if c.normalize_observations else (lambda x, y: x)
    self.networks = sac_networks.make_sac_networks(
        observation_size=self.obs_size, action_size=self.action_size,
        preprocess_observations_fn=normalize, hidden_layer_sizes=tuple(c.hidden_sizes),
        q_network_layer_norm=bool(c.layer_norm))
    self._make_policy = sac_networks.make_inference_fn(self.networks)
    self.policy_optimizer = optax.adam(c.learning_rate)
    self.q_optimizer = optax.adam(c.learning_rate)
    self.alpha_optimizer = optax.adam(c.alpha_learning_rate)
    dummy_obs = jnp.zeros((self.obs_size,))
    self._dummy_transition = types.Transition(
        observation=dummy_obs, action=jnp.zeros((self.action_size,)), reward=jnp.float32(0),
        discount=jnp.float32(0), next_observation=dummy_obs,
        extras={"state_extras": {"truncation": jnp.float32(0)}, "policy_extras": {}})
    if c.max_replay_size < c.num_envs:
      raise ValueError(f"max_replay_size {c.max_replay_size} < num_envs {c.num_envs}")
    self.replay = RingReplay(max_replay_size=int(c.max_replay_size),
                             dummy_data_sample=self._dummy_transition,
                             sample_batch_size=int(c.batch_size * c.grad_updates_per_step))
    alpha_loss, critic_loss, actor_loss = sac_losses.make_losses(
        self.networks, reward_scaling=c.reward_scaling, discounting=c.discounting,
        action_size=self.action_size)
    self._alpha_update = gradients.gradient_update_fn(alpha_loss, self.alpha_optimizer, None)
    self._critic_update = gradients.gradient_update_fn(critic_loss, self.q_optimizer, None)
    self._actor_update = gradients.gradient_update_fn(actor_loss, self.policy_optimizer, None)

  # ---- state ----
  def init(self, key: jax.Array):
    """-> (TrainingState, env_state, buffer_state), all fresh."""
    k_pol, k_q, k_env, k_buf, k_run = jax.random.split(key, 5)
    policy_params = self.networks.policy_network.init(k_pol)
    q_params = self.networks.q_network.init(k_q)
    log_alpha = jnp.asarray(self.config.init_log_alpha, jnp.float32)
    ts = TrainingState(
        policy_params=policy_params,
        policy_optimizer_state=self.policy_optimizer.init(policy_params),
        q_params=q_params, q_optimizer_state=self.q_optimizer.init(q_params),
        target_q_params=q_params, log_alpha=log_alpha,
        alpha_optimizer_state=self.alpha_optimizer.init(log_alpha),
        normalizer_params=running_statistics.init_state(
            specs.Array((self.obs_size,), jnp.dtype("float32"))),
        env_steps=jnp.zeros((), jnp.int32), grad_steps=jnp.zeros((), jnp.int32), key=k_run)
    env_state = self.reset_envs(k_env)
    # strong types: init_state leaves python scalars (std_eps); as weak-typed leaves they made
    # the first call of every jitted function on this state (an eval too) trace a second time
    return strong_types((ts, env_state, self.replay.init(k_buf)))

  @functools.partial(jax.jit, static_argnums=0)
  def reset_envs(self, key):
    # jitted: every output leaf gets a buffer of its own, so the env state can be donated
    return self.env.reset(jax.random.split(key, self.config.num_envs))

  # ---- policies ----
  def policy_params(self, ts: TrainingState):
    return (ts.normalizer_params, ts.policy_params)

  def make_policy(self, params, deterministic: bool = True) -> Callable:
    """-> ``policy(obs) -> action`` (deterministic: the tanh of the mean; else a sample)."""
    pol = self._make_policy(params, deterministic=deterministic)
    return lambda obs, key=jax.random.PRNGKey(0): pol(obs, key)[0]

  def policy_apply(self, params, obs):
    """Deterministic action of ``params`` (`policy_params`) at ``obs``. A bound method is one
    stable function, so a jitted rollout taking ``params`` as an argument compiles once."""
    return self._make_policy(params, deterministic=True)(obs, jax.random.PRNGKey(0))[0]

  # ---- acting ----
  def _act(self, ts: TrainingState, env_state, buffer_state, key, explore: bool = True):
    if explore:
      policy = self._make_policy(self.policy_params(ts), deterministic=False)
    else:  # uniform random actions (prefill before the policy is worth anything)
      policy = lambda obs, k: (jax.random.uniform(k, (obs.shape[0], self.action_size),
                                                  minval=-1.0, maxval=1.0), {})
    env_state, tr = acting.actor_step(self.env, env_state, policy, key,
                                      extra_fields=("truncation", "terminal_obs"))
    trunc = tr.extras["state_extras"]["truncation"]
    # Bootstrap through truncation from the true final observation; stop only at termination.
    tr = tr._replace(
        next_observation=tr.extras["state_extras"]["terminal_obs"],
        discount=tr.discount + trunc,  # = 1 - termination, termination = done - truncation
        extras={"state_extras": {"truncation": jnp.zeros_like(trunc)}, "policy_extras": {}})
    normalizer = ts.normalizer_params
    if self.config.normalize_observations:
      normalizer = running_statistics.update(normalizer, tr.observation)
    buffer_state = self.replay.insert(buffer_state, tr)
    ts = ts.replace(normalizer_params=normalizer, env_steps=ts.env_steps + env_state.obs.shape[0])
    return ts, env_state, buffer_state, _episode_metrics(env_state)

  # ---- learning ----
  def _sgd_step(self, carry, transitions):
    ts, key = carry
    c = self.config
    key, k_alpha, k_critic, k_actor = jax.random.split(key, 4)
    alpha_loss, log_alpha, alpha_opt = self._alpha_update(
        ts.log_alpha, ts.policy_params, ts.normalizer_params, transitions, k_alpha,
        optimizer_state=ts.alpha_optimizer_state)
    alpha = jnp.exp(log_alpha)
    critic_loss, q_params, q_opt = self._critic_update(
        ts.q_params, ts.policy_params, ts.normalizer_params, ts.target_q_params, alpha,
        transitions, k_critic, optimizer_state=ts.q_optimizer_state)
    actor_loss, policy_params, policy_opt = self._actor_update(
        ts.policy_params, ts.normalizer_params, q_params, alpha, transitions, k_actor,
        optimizer_state=ts.policy_optimizer_state)
    target = jax.tree.map(lambda t, q: t * (1 - c.tau) + q * c.tau, ts.target_q_params, q_params)
    ts = ts.replace(policy_params=policy_params, policy_optimizer_state=policy_opt,
                    q_params=q_params, q_optimizer_state=q_opt, target_q_params=target,
                    log_alpha=log_alpha, alpha_optimizer_state=alpha_opt,
                    grad_steps=ts.grad_steps + 1)
    return (ts, key), dict(critic_loss=critic_loss, actor_loss=actor_loss,
                           alpha_loss=alpha_loss, alpha=alpha)

  def train_step(self, ts: TrainingState, env_state, buffer_state):
    """One iteration: act in every env, insert, then ``grad_updates_per_step`` SGD steps."""
    key, k_act, k_sgd = jax.random.split(ts.key, 3)
    ts = ts.replace(key=key)
    ts, env_state, buffer_state, ep = self._act(ts, env_state, buffer_state, k_act)
    buffer_state, tr = self.replay.sample(buffer_state)
    g = self.config.grad_updates_per_step
    tr = jax.tree.map(lambda x: x.reshape((g, -1) + x.shape[1:]), tr)
    (ts, _), m = jax.lax.scan(self._sgd_step, (ts, k_sgd), tr)
    metrics = {k: jnp.mean(v) for k, v in m.items()}
    metrics.update(ep)
    return ts, env_state, buffer_state, metrics

  @functools.partial(jax.jit, static_argnums=(0, 4), donate_argnums=(2, 3))
  def train_steps(self, ts, env_state, buffer_state, n: int):
    """``n`` train steps in one jitted scan; metrics are summed (episode counts) or averaged."""
    def body(carry, _):
      ts, es, bs = carry
      ts, es, bs, m = self.train_step(ts, es, bs)
      return (ts, es, bs), m
    (ts, env_state, buffer_state), m = jax.lax.scan(body, (ts, env_state, buffer_state), None,
                                                    length=n)
    # strong types out (see `collect`)
    return (*strong_types((ts, env_state, buffer_state)), _reduce_metrics(m))

  @functools.partial(jax.jit, static_argnums=(0, 4, 5), donate_argnums=(2, 3))
  def collect(self, ts, env_state, buffer_state, n: int, explore: bool):
    """``n`` acting steps without learning (prefill / refill of the replay buffer)."""
    def body(carry, _):
      ts, es, bs = carry
      key, k = jax.random.split(ts.key)
      ts, es, bs, m = self._act(ts.replace(key=key), es, bs, k, explore=explore)
      return (ts, es, bs), m
    (ts, env_state, buffer_state), m = jax.lax.scan(body, (ts, env_state, buffer_state), None,
                                                    length=n)
    # Strong types out: acting leaves weak-typed leaves (the normalizer's std_eps, the wrapper's
    # info['truncation']); a state restored from a checkpoint has none, so a resumed run
    # retraced and recompiled train_steps (a full env compile) on its first call.
    return (*strong_types((ts, env_state, buffer_state)), _reduce_metrics(m))


def _episode_metrics(env_state) -> dict[str, jax.Array]:
  """Sums over the batch of what ended this step (the loop turns sums into means)."""
  done = env_state.done
  out = {"episodes": jnp.sum(done),
         "episode_return_sum": jnp.sum(done * env_state.info["episode_return"]),
         "episode_length_sum": jnp.sum(done * env_state.info["episode_length"]),
         "episode_success_sum": jnp.sum(done * env_state.info["episode_success"]),
         "nonfinite": jnp.sum(env_state.metrics["nonfinite"])}
  for k, v in env_state.metrics.items():
    if k.startswith("reward/"):
      out[k] = jnp.mean(v)
  return out


def _reduce_metrics(m: dict[str, jax.Array]) -> dict[str, jax.Array]:
  summed = ("episodes", "episode_return_sum", "episode_length_sum", "episode_success_sum",
            "nonfinite")
  return {k: (jnp.sum(v) if k in summed else jnp.mean(v)) for k, v in m.items()}
