"""A jitted, data-parallel SAC learner built from brax.training parts.

Brax's own ``sac.train`` cannot serve (it breaks on jax >= 0.10 where
``jax.device_put_replicated`` is gone, refuses dict observations, saves only the policy, and has
no room for a second network), so this module composes its parts instead:

- networks: ``brax.training.agents.sac.networks.make_sac_networks`` (tanh-normal policy, twin Q);
- acting: ``brax.training.acting.actor_step``;
- observation normaliser: ``brax.training.acme.running_statistics``;
- replay: a ring buffer on ``brax.training.replay_buffers.QueueBase`` (Brax's
  ``UniformSamplingQueue`` rolls the whole buffer on every insert once it is full, which costs a
  full copy per step on a GPU; a ring write costs only the rows inserted).

Departures from Brax's SAC, all deliberate:

- Truncated episodes bootstrap from the true final observation (the training wrapper keeps it in
  ``info['terminal_obs']``) with discount 1, instead of being masked out of the critic loss.
- The three SAC losses (Haarnoja et al. 2018, eqs. 5, 7, 18, as ``brax.training.agents.sac.
  losses``) are one function with one backward pass (`SAC.losses`): one policy forward pass
  (on current and next observations together) and one batched pass of the Q networks (target,
  current, frozen) serve all three; the actor and temperature terms share one sampled action,
  every term sees the parameters of the start of the SGD step, and ``stop_gradient`` keeps each
  term to its own parameters. Brax runs three updates, each with its own forward passes, in
  sequence.
- The policy noise is an input (``noise``, standard normal, one row per transition), drawn once
  per train step beside the replay sample. So an SGD step is a pure function of its batch, and
  the data-parallel step is exactly the single-device step on the same batch.
- ONE jitted `train_step` does everything per iteration: step all envs with the current policy,
  insert, and run ``grad_updates_per_step`` SGD steps. `train_steps` scans it. The replay fill
  is the same program: while a device's ring holds fewer rows than ``min_replay_size`` asks
  (`fill_rows`), an iteration acts (for a fresh run with ``fill_with``: uniform random actions,
  or a heuristic pusher) and its SGD updates are discarded, so no second program of the whole
  env step is compiled for it.

Data parallelism (``jax.sharding``, no ``pmap``): the learner runs under ``jax.shard_map`` over a
one-axis `Mesh` (axis ``'data'``) of ``devices`` devices (all by default; one device runs the
same code). The env batch is split over the devices, each device owns a ring buffer of
``max_replay_size / devices`` rows that its own envs fill and sample
``batch_size / devices`` rows per SGD step from; parameters, optimizer and normaliser states are
replicated, gradients and the normaliser's statistics are averaged over devices (``lax.pmean`` /
``psum``), so every device applies the same update. ``num_envs``, ``batch_size`` and
``max_replay_size`` are global and must divide by the device count. The buffer state carries a
leading device axis; `relayout_replay` moves a saved buffer onto another device count.

Everything that must survive a restart lives in one `TrainingState`.

The extension point (``aux``): an auxiliary module (the affordance net, `relay_mjx.agents.
affordance.Affordance`, is the first) joins the learner by bringing

- ``init(key) -> params`` and ``optimizer`` (its state rides in ``TrainingState.aux_*``);
- ``features(params, obs) -> (..., extra_size)``: appended to every network input. `SAC.inputs`
  is the one function that builds the networks' input from (obs, aux params); acting, the
  losses, the packed Q pass and evaluation all go through it, and the observation normaliser
  runs on its output;
- ``loss(params, window) -> (loss, metrics)``, when ``trainable``: added to the SAC losses in
  the same backward pass (its gradients averaged across devices like the rest), on ``window``,
  a batch of ``aux.window`` consecutive transitions of one env from the replay (`_windows`);
- ``replay_extras(done, truncation) -> dict``: kept in the replay beside each transition.

The replay stores raw observations; the aux features are recomputed with the current aux params
wherever they are used, and never carry the SAC gradients into the aux params.
"""

from __future__ import annotations

import functools
from typing import Any, Callable

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
import optax
from brax.training import acting, networks, replay_buffers, types
from brax.training.acme import running_statistics, specs
from brax.training.agents.sac import networks as sac_networks
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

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
      # start the policy's mean action at zero everywhere (its last layer's mean half zeroed):
      # with env.residual, the untrained policy is then the heuristic itself, not the
      # heuristic plus a random correction
      zero_init_mean=False,
      # SGD steps in which only the critics learn (the policy and alpha held): the critics
      # first learn the value of the policy as it starts (with env.residual and
      # zero_init_mean, the heuristic's) before the policy follows their gradient
      critic_warmup_steps=0,
      # the actor loss plus mean_penalty * mean|Q(s, a_pi)| (stopped) * mean |mean action|^2:
      # TD3+BC's normalised behaviour-cloning term (Fujimoto & Gu 2021) with the zero action as
      # the behaviour. With env.residual the zero action is the heuristic's, so the policy
      # corrects its heuristic only where the critics' gain outweighs the penalty (TD3+BC's
      # default, alpha = 2.5, is mean_penalty = 0.4); 0: off, SAC's actor loss
      mean_penalty=0.0,
      # the entropy alpha steers the policy to, per action dimension (Brax's SAC: -0.5). A
      # tanh-squashed action in [-1, 1] has at most log 2 = 0.693 nats a dimension, the
      # uniform's; a higher target would drive alpha up for ever
      target_entropy=-0.5,
      # what the replay fill of a fresh run acts with: "uniform" (uniform random actions), or
      # a heuristic pusher of relay_mjx.agents.heuristic.PUSHERS ("heuristic", ...), whose
      # episodes put successful pushes in the replay before the first SGD step (prior data,
      # as in RLPD, Ball et al. 2023): the critics see the success bonus from the start
      # instead of waiting for the policy to stumble on it. min_replay_size sets how much
      # (a room_l1 episode of the heuristic is ~175 steps). A warm start (init_from) fills
      # with its policy under "uniform", with the pusher otherwise
      fill_with="uniform",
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


AXIS = "data"  # the mesh axis the env batch and the replay buffer are split over


def make_mesh(devices: int = 0) -> Mesh:
  """A one-axis mesh (``'data'``) over the first ``devices`` devices (0: all, of every host)."""
  avail = jax.devices()
  n = len(avail) if int(devices) <= 0 else int(devices)
  if n > len(avail):
    raise ValueError(f"parallel.devices={devices}: only {len(avail)} {avail[0].platform} "
                     f"device(s) are visible")
  return Mesh(np.asarray(avail[:n]), (AXIS,))


def network_inputs(aux, aux_params, obs):
  """What every network of a learner with auxiliary module ``aux`` (or None) sees at ``obs``:
  the observation, then the aux module's features. Acting, the losses and evaluation (and
  `relay_mjx.agents.policy`, which loads a policy without a learner) all call this."""
  if aux is None:
    return obs
  return jnp.concatenate([obs, aux.features(aux_params, obs)], -1)


def zero_mean_head(policy_params, action_size: int):
  """Brax's SAC policy parameters with the mean half of the last layer zeroed (kernel and bias):
  its output is (mean, scale) of the action's distribution, so the mean action is tanh(0) = 0
  for every observation, while the scale half (the exploration) keeps its initialisation."""
  layers = policy_params["params"]
  last = max(layers, key=lambda k: int(k.rsplit("_", 1)[1]))
  head = layers[last]
  assert head["bias"].shape == (2 * action_size,), head["bias"].shape
  head = dict(kernel=head["kernel"].at[:, :action_size].set(0.0),
              bias=head["bias"].at[:action_size].set(0.0))
  return dict(policy_params, params=dict(layers, **{last: head}))


def _squeeze(tree):  # a device's block of a leading-device-axis tree -> that device's own tree
  return jax.tree.map(lambda x: x[0], tree)


def _unsqueeze(tree):
  return jax.tree.map(lambda x: x[None], tree)


class SAC:
  """SAC on a batched `TrainingEnv` (``reset(keys)``, ``step(states, actions)``).

  ``mesh``: the devices to run on (`make_mesh`; default all). Every public jitted method takes
  and returns global arrays: the `TrainingState` replicated, the env state split over
  ``'data'`` along its env axis, the replay state along its leading device axis.
  """

  def __init__(self, env, config: ml_collections.ConfigDict, mesh: Mesh | None = None,
               aux=None):
    self.env = env
    self.aux = aux
    self.config = c = config
    self.mesh = make_mesh() if mesh is None else mesh
    self.num_devices = n = int(self.mesh.devices.size)
    for k in ("num_envs", "batch_size", "max_replay_size"):
      if int(c[k]) % n:
        raise ValueError(f"sac.{k}={c[k]} does not split evenly over {n} devices "
                         "(set parallel.devices, or make it a multiple)")
    if c.max_replay_size < c.num_envs:
      raise ValueError(f"max_replay_size {c.max_replay_size} < num_envs {c.num_envs}")
    self.obs_size = env.observation_size  # what the env observes (and the replay stores)
    # what the networks see: the observation and the aux module's features (`inputs`)
    self.input_size = self.obs_size + (int(aux.extra_size) if aux is not None else 0)
    self.window = int(getattr(aux, "window", 0)) if aux is not None else 0
    if self.window and (int(c.max_replay_size) // n) % (int(c.num_envs) // n):
      raise ValueError(f"sac.max_replay_size={c.max_replay_size} must be a multiple of "
                       f"sac.num_envs={c.num_envs} for {aux.name}'s replay windows")
    self.action_size = env.action_size
    self._fill_policy = self._make_fill_policy(str(c.get("fill_with", "uniform")))
    self.target_entropy = float(c.target_entropy) * self.action_size
    normalize = running_statistics.normalize if c.normalize_observations else (lambda x, y: x)
    self.networks = sac_networks.make_sac_networks(
        observation_size=self.input_size, action_size=self.action_size,
        preprocess_observations_fn=normalize, hidden_layer_sizes=tuple(c.hidden_sizes),
        q_network_layer_norm=bool(c.layer_norm))
    self._make_policy = sac_networks.make_inference_fn(self.networks)
    # one critic of Brax's Q network (make_q_network: relu MLPs MLP_0, MLP_1), for `_q_packed`
    q_tree = jax.eval_shape(self.networks.q_network.init, jax.random.PRNGKey(0))["params"]
    self._n_critics = len(q_tree)
    assert sorted(q_tree) == [f"MLP_{i}" for i in range(self._n_critics)], sorted(q_tree)
    self._q_mlp = networks.MLP(layer_sizes=list(c.hidden_sizes) + [1],
                               layer_norm=bool(c.layer_norm))
    self.policy_optimizer = optax.adam(c.learning_rate)
    self.q_optimizer = optax.adam(c.learning_rate)
    self.alpha_optimizer = optax.adam(c.alpha_learning_rate)
    dummy_obs = jnp.zeros((self.obs_size,))
    self._dummy_transition = types.Transition(
        observation=dummy_obs, action=jnp.zeros((self.action_size,)), reward=jnp.float32(0),
        discount=jnp.float32(0), next_observation=dummy_obs,
        extras=self._extras(jnp.float32(0), jnp.float32(0)))
    # one ring per device, sampled for its share of every SGD batch
    self.replay = RingReplay(max_replay_size=int(c.max_replay_size) // n,
                             dummy_data_sample=self._dummy_transition,
                             sample_batch_size=int(c.batch_size * c.grad_updates_per_step) // n)
    # the replay fill: whole acting steps of every env up to min_replay_size (at least one),
    # as rows of each device's ring, capped at the ring's capacity (which a full ring reaches)
    self.fill_rows = min(max(1, -(-int(c.min_replay_size) // int(c.num_envs)))
                         * (int(c.num_envs) // n), int(c.max_replay_size) // n)
    self.replicated = NamedSharding(self.mesh, P())
    # On one device a split is a replication, and jit hands its outputs back as P(): placing
    # inputs as P('data') there would compile train_steps a second time for the same program.
    self.split = NamedSharding(self.mesh, P(AXIS)) if n > 1 else self.replicated

  def _make_fill_policy(self, name: str) -> Callable:
    """``fill_with``'s acting policy ``(obs, key) -> (action, extras)``, with the extras of the
    learner's (none: `_act` picks between the two with ``lax.cond``)."""
    if name == "uniform":
      return lambda obs, k: (jax.random.uniform(k, (obs.shape[0], self.action_size),
                                                minval=-1.0, maxval=1.0), {})
    from relay_mjx.agents.heuristic import PUSHERS, make_pusher
    if name not in PUSHERS:
      raise ValueError(f"sac.fill_with={name!r}: must be 'uniform' or a heuristic pusher: "
                       + ", ".join(repr(n) for n in PUSHERS))
    base = self.env.unwrapped
    if not hasattr(base, "obs_layout") or base.config.get("residual", ""):
      raise ValueError(f"sac.fill_with={name!r} drives the robot with a heuristic pusher, which "
                       + ("an env with env.residual already adds to every action (its zero "
                          "action is the heuristic's): leave sac.fill_with='uniform'"
                          if hasattr(base, "obs_layout") else
                          f"reads a pushing env's observation; {type(base).__name__} has none"))
    pusher = make_pusher(name, base)
    try:  # the observation blocks it reads (a standby env has no push point, say)
      jax.eval_shape(pusher, jax.ShapeDtypeStruct((1, self.obs_size), jnp.float32))
    except KeyError as e:
      raise ValueError(f"sac.fill_with={name!r}: {type(base).__name__}'s observation has no "
                       f"{e} block, which the pusher reads") from None
    return lambda obs, k: (pusher.sample(obs, k), {})

  def _extras(self, done, truncation):
    """What the replay keeps beside a transition (truncation is always stored as 0: truncated
    episodes bootstrap through ``discount``)."""
    ex = {"state_extras": {"truncation": jnp.zeros_like(truncation)}, "policy_extras": {}}
    if self.window:
      ex["aux"] = self.aux.replay_extras(done, truncation)
    return ex

  def inputs(self, aux_params, obs):
    """The networks' input at ``obs`` (..., obs_size): the observation and the aux features."""
    return network_inputs(self.aux, aux_params, obs)

  def _sharded(self, f, in_specs, out_specs):
    # check_vma off: parameters are kept replicated by averaging gradients explicitly (pmean),
    # as a pmapped learner does; with it on, jax would also psum the gradients of replicated
    # inputs on its own.
    return jax.shard_map(f, mesh=self.mesh, in_specs=in_specs, out_specs=out_specs,
                         check_vma=False)

  # ---- state ----
  def init(self, key: jax.Array):
    """-> (TrainingState, env_state, buffer_state), all fresh and placed on the mesh: two
    programs (`lower_init`), with nothing run eagerly (each eager op compiles a program of its
    own on first use)."""
    return self.shard(self._init_training_state(key),
                      *self._init_envs_and_replay(self.env.params, key))

  def lower_init(self, key: jax.Array) -> list[tuple[str, Callable[[], Any]]]:
    """``[(name, lower)]`` of the programs `init` runs on ``key``'s shape (`loop.precompile`
    compiles them beside the training programs)."""
    return [("init_state", lambda: type(self)._init_training_state.lower(self, key)),
            ("init_envs", lambda: type(self)._init_envs_and_replay.lower(
                self, self.env.params, key))]

  def abstract_state(self, key: jax.Array):
    """`init`'s result as `jax.ShapeDtypeStruct`s with its shardings (traced, not run): what
    the training programs can be lowered on before any state exists."""
    ts = jax.eval_shape(self._init_training_state, key)
    es, bs = jax.eval_shape(self._init_envs_and_replay, self.env.params, key)
    place = lambda tree, s: jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=s), tree)
    return place(ts, self.replicated), place(es, self.split), place(bs, self.split)

  @functools.partial(jax.jit, static_argnums=0)
  def _init_envs_and_replay(self, env_params, key: jax.Array):
    k_env, k_buf = jax.random.split(key, 5)[2:4]
    buffer_state = jax.vmap(self.replay.init)(jax.random.split(k_buf, self.num_devices))
    return strong_types((self._reset_envs(env_params, k_env), buffer_state))

  # one program: eagerly, the parameter and optimiser inits ran as dozens of small programs,
  # each compiled on first use (seconds of a GPU run's start-up)
  @functools.partial(jax.jit, static_argnums=0)
  def _init_training_state(self, key: jax.Array) -> "TrainingState":
    k_pol, k_q, _, _, k_run = jax.random.split(key, 5)
    policy_params = self.networks.policy_network.init(k_pol)
    if self.config.get("zero_init_mean", False):
      policy_params = zero_mean_head(policy_params, self.action_size)
    q_params = self.networks.q_network.init(k_q)
    log_alpha = jnp.asarray(self.config.init_log_alpha, jnp.float32)
    aux_params, aux_opt = {}, {}
    if self.aux is not None:  # its own key, so the other parameters are as without it
      aux_params = self.aux.init(jax.random.fold_in(key, 0xA0))
      aux_opt = self.aux.optimizer.init(aux_params) if self.aux.trainable else {}
    ts = TrainingState(
        policy_params=policy_params,
        policy_optimizer_state=self.policy_optimizer.init(policy_params),
        q_params=q_params, q_optimizer_state=self.q_optimizer.init(q_params),
        target_q_params=q_params, log_alpha=log_alpha,
        alpha_optimizer_state=self.alpha_optimizer.init(log_alpha),
        normalizer_params=running_statistics.init_state(
            specs.Array((self.input_size,), jnp.dtype("float32"))),
        env_steps=jnp.zeros((), jnp.int32), grad_steps=jnp.zeros((), jnp.int32), key=k_run,
        aux_params=aux_params, aux_optimizer_state=aux_opt)
    # strong types: init_state leaves python scalars (std_eps); as weak-typed leaves they made
    # the first call of every jitted function on this state (an eval too) trace a second time
    return strong_types(ts)

  def shard(self, ts, env_state, buffer_state):
    """Places the three states on the mesh (after a restore or a warm start, say)."""
    return (jax.device_put(ts, self.replicated), jax.device_put(env_state, self.split),
            jax.device_put(buffer_state, self.split))

  def replay_shapes(self, devices: int | None = None):
    """Shapes and dtypes of a replay state split over ``devices`` (default: this mesh's)."""
    n = self.num_devices if devices is None else int(devices)
    cap, dim = int(self.config.max_replay_size), self.replay._data_shape[1]
    if cap % n:
      raise ValueError(f"max_replay_size {cap} does not split over {n} devices")
    s = jax.ShapeDtypeStruct
    return replay_buffers.ReplayBufferState(
        data=s((n, cap // n, dim), self.replay._data_dtype),
        insert_position=s((n,), jnp.int32), sample_position=s((n,), jnp.int32),
        key=s((n, 2), jnp.uint32))

  def reset_envs(self, key):
    """Fresh starts of every env (of the env's current data, `Env.params`)."""
    return self._reset_envs(self.env.params, key)

  @functools.partial(jax.jit, static_argnums=0)
  def _reset_envs(self, env_params, key):
    # the keys are split globally, so the env states are the same on any number of devices;
    # jitted: every output leaf gets a buffer of its own, so the env state can be donated
    keys = jax.random.split(key, self.config.num_envs)

    def reset(p, keys):
      with self.env.bind(p):
        return self.env.reset(keys)
    return self._sharded(reset, (P(), P(AXIS)), P(AXIS))(env_params, keys)

  # ---- policies ----
  def policy_params(self, ts: TrainingState):
    """What acting needs: (normaliser, policy params, aux params)."""
    return (ts.normalizer_params, ts.policy_params, ts.aux_params)

  def _acting_policy(self, params, deterministic: bool):
    normalizer, policy, aux = params if len(params) == 3 else (*params, {})
    pol = self._make_policy((normalizer, policy), deterministic=deterministic)
    return lambda obs, key: pol(self.inputs(aux, obs), key)

  def make_policy(self, params, deterministic: bool = True) -> Callable:
    """-> ``policy(obs) -> action`` (deterministic: the tanh of the mean; else a sample)."""
    pol = self._acting_policy(params, deterministic)
    return lambda obs, key=jax.random.PRNGKey(0): pol(obs, key)[0]

  def policy_apply(self, params, obs):
    """Deterministic action of ``params`` (`policy_params`) at ``obs``. A bound method is one
    stable function, so a jitted rollout taking ``params`` as an argument compiles once."""
    return self._acting_policy(params, True)(obs, jax.random.PRNGKey(0))[0]

  def policy_sample(self, params, obs, key):
    """Sampled action of ``params`` at ``obs`` (`policy_apply`'s stochastic twin)."""
    return self._acting_policy(params, False)(obs, key)[0]

  # ---- acting (runs per device, inside shard_map) ----
  def _act(self, ts: TrainingState, env_state, buffer_state, key, explore=True):
    """One step of this device's envs, inserted into its ring. ``explore``: True, actions
    sampled from the policy; False, the fill policy's (``fill_with``: uniform random actions
    or a heuristic pusher, for a fill before the policy is worth anything); a traced bool
    picks between the two per step."""
    key = jax.random.fold_in(key, jax.lax.axis_index(AXIS))  # each device its own actions
    sampled = self._acting_policy(self.policy_params(ts), deterministic=False)
    fill = self._fill_policy
    if isinstance(explore, bool):
      policy = sampled if explore else fill
    else:  # one of the two runs (a pusher's observation reading is skipped after the fill)
      def policy(obs, k):
        return jax.lax.cond(explore, sampled, fill, obs, k)
    env_state, tr = acting.actor_step(self.env, env_state, policy, key,
                                      extra_fields=("truncation", "terminal_obs"))
    trunc = tr.extras["state_extras"]["truncation"]
    # Bootstrap through truncation from the true final observation; stop only at termination.
    tr = tr._replace(
        next_observation=tr.extras["state_extras"]["terminal_obs"],
        discount=tr.discount + trunc,  # = 1 - termination, termination = done - truncation
        extras=self._extras(1.0 - tr.discount, trunc))
    normalizer = ts.normalizer_params
    if self.config.normalize_observations:  # statistics of every device's network inputs
      normalizer = running_statistics.update(
          normalizer, self.inputs(ts.aux_params, tr.observation), pmap_axis_name=AXIS)
    buffer_state = self.replay.insert(buffer_state, tr)
    ts = ts.replace(normalizer_params=normalizer,
                    env_steps=ts.env_steps + int(self.config.num_envs))
    return ts, env_state, buffer_state, _episode_metrics(env_state)

  # ---- learning ----
  def losses(self, params, target_q_params, normalizer_params, batch, aux_params=None):
    """The SAC losses on ``batch = (transitions, noise)``, ``noise``: (B, 2, action_size).

    ``params = (q_params, policy_params, log_alpha)``; -> (sum, parts). Each term reaches only
    its own parameters (``stop_gradient`` elsewhere), so the gradient of the sum is the three
    gradients of Brax's three updates, each at the parameters of the start of the step.

    Packed for a GPU, where these small networks cost kernel launches, not FLOPs: the policy
    runs once on ``[obs; next_obs]`` (the next-state rows are stopped at its output, so they
    add nothing to its gradient), and the three Q evaluations (target params at (s', a'),
    Q at (s, a), frozen Q at (s, a_pi)), each over both critics, are one batched pass
    (`_q_packed`). Same values and gradients as the unpacked form (tests/test_training.py).

    The networks see `inputs` (with ``aux_params``, stopped: the SAC terms train no aux params).
    """
    q_params, policy_params, log_alpha = params
    tr, noise = batch
    c, sg = self.config, jax.lax.stop_gradient
    aux_params = sg(aux_params) if aux_params is not None else {}
    obs, next_obs = (self.inputs(aux_params, o) for o in (tr.observation, tr.next_observation))
    dist = self.networks.parametric_action_distribution
    alpha = jnp.exp(log_alpha)
    b = obs.shape[0]
    # one policy pass: rows [:b] at s (actor, temperature), rows [b:] at s' (critic target)
    p = self.networks.policy_network.apply(
        normalizer_params, policy_params, jnp.concatenate([obs, next_obs]))
    d = dist.create_dist(p)
    raw = d.loc + d.scale * jnp.concatenate([noise[:, 0], noise[:, 1]])
    a_all, logp_all = dist.postprocess(raw), dist.log_prob(p, raw)
    action, logp = a_all[:b], logp_all[:b]
    next_action, next_logp = sg(a_all[b:]), sg(logp_all[b:])
    next_q, q, q_pi = self._q_packed(
        normalizer_params, (target_q_params, q_params, sg(q_params)),
        (next_obs, obs, obs),
        (next_action, tr.action, action))
    # critic (eq. 5): Q(s, a) -> r + gamma d (min_i Q'_i(s', a') - alpha log pi(a'|s'))
    next_v = jnp.min(next_q, axis=-1) - sg(alpha) * next_logp
    target = sg(tr.reward * c.reward_scaling + tr.discount * c.discounting * next_v)
    critic_loss = 0.5 * jnp.mean(jnp.square(q - target[:, None]))
    # actor (eq. 7) and temperature (eq. 18), on one sampled action
    q_min = jnp.min(q_pi, axis=-1)
    actor_loss = jnp.mean(sg(alpha) * logp - q_min)
    if self.config.mean_penalty:  # keep the mean action near zero (see the config)
      mean_action = dist.postprocess(d.loc[:b])
      actor_loss += (self.config.mean_penalty * sg(jnp.mean(jnp.abs(q_min)))
                     * jnp.mean(jnp.sum(jnp.square(mean_action), -1)))
    alpha_loss = jnp.mean(alpha * sg(-logp - self.target_entropy))
    parts = dict(critic_loss=critic_loss, actor_loss=actor_loss, alpha_loss=alpha_loss)
    return critic_loss + actor_loss + alpha_loss, parts

  def _q_packed(self, normalizer_params, q_params_list, obs_list, action_list):
    """Brax's twin-Q network for G (params, obs, action) groups at once -> G arrays (B, critics).

    The critics' MLPs (Brax's ``MLP_i`` subtrees) of every group are stacked and applied with
    one vmapped `brax.training.networks.MLP`, so each layer is one batched matmul instead of
    2G. Equal to ``q_network.apply`` per group (tests/test_training.py)."""
    critics = [[qp["params"][f"MLP_{i}"] for i in range(self._n_critics)] for qp in q_params_list]
    stacked = jax.tree.map(lambda *x: jnp.stack(x).reshape((len(q_params_list), -1) + x[0].shape),
                           *[m for group in critics for m in group])
    norm = (running_statistics.normalize if self.config.normalize_observations
            else (lambda x, _: x))
    x = jnp.stack([jnp.concatenate([norm(o, normalizer_params), a], axis=-1)
                   for o, a in zip(obs_list, action_list)])
    one = lambda mp, xi: self._q_mlp.apply({"params": mp}, xi)[..., 0]
    q = jax.vmap(jax.vmap(one, in_axes=(0, None)))(stacked, x)  # (G, critics, B)
    return tuple(jnp.moveaxis(q, 1, 2))

  def _joint_losses(self, params, target_q_params, normalizer_params, batch):
    """The SAC losses plus the aux module's term: one function, one backward pass.
    ``params = (q, policy, log_alpha, aux)``, ``batch = (transitions, noise, window)``."""
    *sac_params, aux_params = params
    tr, noise, window = batch
    v, parts = self.losses(tuple(sac_params), target_q_params, normalizer_params, (tr, noise),
                           aux_params=aux_params)
    aux_loss, aux_parts = self.aux.loss(aux_params, window)
    return v + aux_loss, dict(parts, **aux_parts)

  def _sgd_step(self, ts: TrainingState, batch):
    """One SGD step on this device's share of the batch; gradients averaged over devices."""
    if self.window and self.aux.trainable:
      params = (ts.q_params, ts.policy_params, ts.log_alpha, ts.aux_params)
      (_, parts), grads = jax.value_and_grad(self._joint_losses, has_aux=True)(
          params, ts.target_q_params, ts.normalizer_params, batch)
      g_q, g_pi, g_alpha, g_aux = jax.lax.pmean(grads, AXIS)
      u, aux_opt = self.aux.optimizer.update(g_aux, ts.aux_optimizer_state)
      ts = ts.replace(aux_params=optax.apply_updates(ts.aux_params, u),
                      aux_optimizer_state=aux_opt)
    else:
      params = (ts.q_params, ts.policy_params, ts.log_alpha)
      (_, parts), grads = jax.value_and_grad(self.losses, has_aux=True)(
          params, ts.target_q_params, ts.normalizer_params, batch[:2],
          aux_params=ts.aux_params)
      g_q, g_pi, g_alpha = jax.lax.pmean(grads, AXIS)
    u, q_opt = self.q_optimizer.update(g_q, ts.q_optimizer_state)
    q_params = optax.apply_updates(ts.q_params, u)
    u, policy_opt = self.policy_optimizer.update(g_pi, ts.policy_optimizer_state)
    policy_params = optax.apply_updates(ts.policy_params, u)
    u, alpha_opt = self.alpha_optimizer.update(g_alpha, ts.alpha_optimizer_state)
    log_alpha = optax.apply_updates(ts.log_alpha, u)
    warmup = int(self.config.get("critic_warmup_steps", 0))
    if warmup:  # only the critics learn at first: the policy and alpha stay as they are
      keep = ts.grad_steps < warmup
      hold = lambda new, old: jax.tree.map(lambda n, o: jnp.where(keep, o, n), new, old)
      policy_params, policy_opt = hold((policy_params, policy_opt),
                                       (ts.policy_params, ts.policy_optimizer_state))
      log_alpha, alpha_opt = hold((log_alpha, alpha_opt),
                                  (ts.log_alpha, ts.alpha_optimizer_state))
    tau = self.config.tau
    target = jax.tree.map(lambda t, q: t * (1 - tau) + q * tau, ts.target_q_params, q_params)
    ts = ts.replace(policy_params=policy_params, policy_optimizer_state=policy_opt,
                    q_params=q_params, q_optimizer_state=q_opt, target_q_params=target,
                    log_alpha=log_alpha, alpha_optimizer_state=alpha_opt,
                    grad_steps=ts.grad_steps + 1)
    return ts, dict(jax.lax.pmean(parts, AXIS), alpha=jnp.exp(log_alpha))

  @functools.partial(jax.jit, static_argnums=0)
  def sgd_update(self, ts: TrainingState, batch):
    """One SGD step on a global ``batch = (transitions, noise)`` split over the mesh (its rows
    must divide by the device count); -> (TrainingState, losses). On any number of devices
    this is the same step: the mean of equal shards' mean gradients is the mean gradient."""
    return self._sharded(self._sgd_step, (P(), P(AXIS)), (P(), P()))(ts, batch)

  def train_step(self, ts: TrainingState, env_state, buffer_state, fill_prior: bool = True):
    """One iteration on this device (inside shard_map): act in its envs, insert, then
    ``grad_updates_per_step`` SGD steps on batches drawn from its own ring.

    While the ring holds fewer than `fill_rows` rows (before this step's insert) the iteration
    is a replay fill: it acts (with ``fill_with``'s policy if ``fill_prior``, else the policy's
    samples: a warm-started run, or a resumed one refilling a replay it did not save), and the
    SGD steps' updates and losses are discarded (the metric ``learned_steps`` is 1 for a step
    that learned, else 0). A fill step draws its keys as `collect` does and leaves the
    replay's sampling key alone, so ``train_steps(F + n)`` from a fresh state is
    ``collect(F)`` then ``train_steps(n)``, bit for bit (tests/test_training.py). A fill
    step's losses are 0; `_reduce_metrics` averages them over the steps that learned."""
    filling = buffer_state.sample_position < self.fill_rows
    key, k_act, k_noise = jax.random.split(ts.key, 3)
    fill_key, k_fill = jax.random.split(ts.key)  # `collect`'s
    ts = ts.replace(key=jnp.where(filling, fill_key, key))
    ts, env_state, buffer_state, ep = self._act(
        ts, env_state, buffer_state, jnp.where(filling, k_fill, k_act),
        explore=jnp.logical_not(filling) if fill_prior else True)
    acted, sample_key = ts, buffer_state.key
    buffer_state, tr = self.replay.sample(buffer_state)
    buffer_state = buffer_state.replace(key=jnp.where(filling, sample_key, buffer_state.key))
    g = self.config.grad_updates_per_step
    tr = jax.tree.map(lambda x: x.reshape((g, -1) + x.shape[1:]), tr)
    noise = jax.random.normal(jax.random.fold_in(k_noise, jax.lax.axis_index(AXIS)),
                              tr.action.shape[:2] + (2, self.action_size))
    batches = (tr, noise)
    if self.window and self.aux.trainable:
      n = g * int(self.aux.batch_size)
      win = self._windows(buffer_state, jax.random.fold_in(
          jax.random.fold_in(k_noise, 0xA1), jax.lax.axis_index(AXIS)), n, self.window)
      batches = (tr, noise, jax.tree.map(lambda x: x.reshape((g, -1) + x.shape[1:]), win))
    ts, m = jax.lax.scan(self._sgd_step, ts, batches)
    # a fill step keeps the state it acted to (the SGD ran on a part-filled ring: dropped)
    ts = jax.tree.map(lambda a, b: jnp.where(filling, a, b), acted, ts)
    learned = jnp.logical_not(filling).astype(jnp.float32)
    metrics = {k: jnp.mean(v) * learned for k, v in m.items()}
    # the episodes a fill step with ``fill_prior`` ends are the fill policy's (a heuristic
    # pusher's succeed): not counted as the learner's training episodes (train.csv,
    # train.eval_gate). An episode that began in the fill and ends after it counts, and the
    # reward terms' means and the non-finite states count every step, whoever acted
    if fill_prior:
      ep = {k: v * learned.astype(v.dtype) if k.startswith("episode") else v
            for k, v in ep.items()}
    metrics.update(ep, learned_steps=learned)
    return ts, env_state, buffer_state, metrics

  def _windows(self, buffer_state, key, n: int, k: int):
    """``n`` windows of ``k`` consecutive transitions of one env from this device's ring
    -> a Transition with leading shape (n, k). Each insert writes one row per local env, so
    row ``r + j * envs`` is row ``r``'s env ``j`` steps later; only windows whose last row
    is already written are drawn (episode boundaries inside a window are the aux module's
    to handle, through its replay extras)."""
    cap = self.replay._data_shape[0]
    envs = int(self.config.num_envs) // self.num_devices
    size, ins = buffer_state.sample_position, buffer_state.insert_position
    oldest = jnp.where(size >= cap, ins, 0)
    start = jax.random.randint(key, (n,), 0, jnp.maximum(size - (k - 1) * envs, 1))
    rows = (oldest + start[:, None] + envs * jnp.arange(k)) % cap
    flat = jnp.take(buffer_state.data, rows.reshape(-1), axis=0)
    return jax.tree.map(lambda x: x.reshape((n, k) + x.shape[1:]),
                        self.replay._unflatten_fn(flat))

  def _scan_on_mesh(self, step, env_params, ts, env_state, buffer_state, n):
    """``n`` calls of ``step(ts, es, bs) -> (ts, es, bs, metrics)`` per device, scanned, with
    the env bound to ``env_params`` (`Env.params`, replicated)."""
    def local(p, ts, es, bs):
      def body(carry, _):
        ts, es, bs, m = step(*carry)
        return (ts, es, bs), m
      with self.env.bind(p):
        (ts, es, bs), m = jax.lax.scan(body, (ts, es, _squeeze(bs)), None, length=n)
      return ts, es, _unsqueeze(bs), _reduce_metrics(m)
    specs = (P(), P(AXIS), P(AXIS))
    ts, es, bs, m = self._sharded(local, (P(),) + specs, specs + (P(),))(
        env_params, ts, env_state, buffer_state)
    # Strong types out: acting leaves weak-typed leaves (the normalizer's std_eps, the wrapper's
    # info['truncation']); a state restored from a checkpoint has none, so a resumed run
    # retraced and recompiled train_steps (a full env compile) on its first call.
    return (*strong_types((ts, es, bs)), m)

  # The env's data (`Env.params`: a batch of maps' arrays) is an argument of the jitted
  # functions, not a constant of their programs: a run moving on to fresh maps of the same
  # sizes (`relay_mjx.envs.push.PushEnv.load`) keeps every compiled step.
  def train_steps(self, ts, env_state, buffer_state, n: int, fill_prior: bool = True):
    """``n`` train steps in one jitted scan; metrics are summed (episode counts) or averaged
    (the losses over the steps that learned). Steps while the replay is short of `fill_rows`
    fill it (`train_step`; ``fill_prior``: with ``fill_with``'s policy, not the learner's)."""
    return self._train_steps(self.env.params, ts, env_state, buffer_state, n, fill_prior)

  @functools.partial(jax.jit, static_argnums=(0, 5, 6), donate_argnums=(3, 4))
  def _train_steps(self, env_params, ts, env_state, buffer_state, n: int,
                   fill_prior: bool = True):
    step = functools.partial(self.train_step, fill_prior=fill_prior)
    return self._scan_on_mesh(step, env_params, ts, env_state, buffer_state, n)

  # Traced and lowered, not compiled: the program `train_steps` runs on these states
  # (`jax.stages.Lowered`). Compiling it (``.compile()``, in any thread) fills the in-memory
  # caches the calls look in, so the calls then compile nothing.
  def lower_train_steps(self, ts, env_state, buffer_state, n: int, fill_prior: bool = True):
    return type(self)._train_steps.lower(self, self.env.params, ts, env_state, buffer_state,
                                         int(n), bool(fill_prior))

  def collect(self, ts, env_state, buffer_state, n: int, explore: bool):
    """``n`` acting steps without learning (a replay fill of its own: the training loop's is
    `train_steps`'s first steps; benchmarks and tests fill with this)."""
    return self._collect(self.env.params, ts, env_state, buffer_state, n, explore)

  @functools.partial(jax.jit, static_argnums=(0, 5, 6), donate_argnums=(3, 4))
  def _collect(self, env_params, ts, env_state, buffer_state, n: int, explore: bool):
    def step(ts, es, bs):
      key, k = jax.random.split(ts.key)
      return self._act(ts.replace(key=key), es, bs, k, explore=explore)
    return self._scan_on_mesh(step, env_params, ts, env_state, buffer_state, n)


def relayout_replay(buffer_state, devices: int) -> replay_buffers.ReplayBufferState:
  """A replay state saved on one device count, re-split over ``devices`` (numpy, host side).

  The valid rows of every saved ring are taken oldest first, interleaved by age across the rings,
  and dealt out in turn to the new rings, so each new ring holds an equal share of every age.
  The total capacity is unchanged, so no row is dropped.
  """
  data = np.asarray(buffer_state.data)
  n_old, cap_old, dim = data.shape
  total = n_old * cap_old
  if total % devices:
    raise ValueError(f"a replay of {total} rows does not split over {devices} devices")
  cap = total // devices
  size = np.asarray(buffer_state.sample_position, np.int64)
  ins = np.asarray(buffer_state.insert_position, np.int64)
  shard_rows, ages = [], []
  for s in range(n_old):
    order = (np.arange(size[s]) if size[s] < cap_old
             else (ins[s] + np.arange(cap_old)) % cap_old)  # oldest first
    shard_rows.append(data[s, order])
    ages.append(np.stack([np.arange(len(order)), np.full(len(order), s)], axis=1))
  rows = np.concatenate(shard_rows)
  age = np.concatenate(ages)
  rows = rows[np.lexsort((age[:, 1], age[:, 0]))]  # by age rank, then by old ring
  new = np.zeros((devices, cap, dim), data.dtype)
  counts = np.zeros((devices,), np.int32)
  for t in range(devices):
    mine = rows[t::devices]
    new[t, :len(mine)] = mine
    counts[t] = len(mine)
  keys = np.asarray(buffer_state.key)
  if devices <= n_old:
    new_keys = keys[:devices]
  else:
    new_keys = np.asarray(jax.random.split(jnp.asarray(keys[0]), devices))
  return replay_buffers.ReplayBufferState(
      data=new, insert_position=(counts % cap).astype(np.int32),
      sample_position=counts, key=new_keys.astype(keys.dtype))


def _episode_metrics(env_state) -> dict[str, jax.Array]:
  """Sums over the whole batch (every device) of what ended this step (the loop turns sums into
  means), and batch means of the reward terms."""
  done = env_state.done
  out = {"episodes": jnp.sum(done),
         "episode_return_sum": jnp.sum(done * env_state.info["episode_return"]),
         "episode_length_sum": jnp.sum(done * env_state.info["episode_length"]),
         "episode_success_sum": jnp.sum(done * env_state.info["episode_success"]),
         "nonfinite": jnp.sum(env_state.metrics["nonfinite"])}
  out = jax.lax.psum(out, AXIS)
  out.update(jax.lax.pmean({k: jnp.mean(v) for k, v in env_state.metrics.items()
                            if k.startswith("reward/")}, AXIS))
  return out


def _reduce_metrics(m: dict[str, jax.Array]) -> dict[str, jax.Array]:
  """A scan's per-step metrics -> one call's: episode counts summed, the env's reward terms
  averaged over the steps, the SGD losses (each step's, times whether it learned: `train_step`)
  averaged over the steps that learned (0 where none did; ``learned_steps`` says so)."""
  summed = ("episodes", "episode_return_sum", "episode_length_sum", "episode_success_sum",
            "nonfinite", "learned_steps")
  out = {k: (jnp.sum(v) if k in summed else jnp.mean(v)) for k, v in m.items()
         if k in summed or k.startswith("reward/")}
  if "learned_steps" in m:
    kept = jnp.maximum(out["learned_steps"], 1.0)
    out.update({k: jnp.sum(v) / kept for k, v in m.items() if k not in out})
  else:
    out.update({k: jnp.mean(v) for k, v in m.items() if k not in out})
  return out
