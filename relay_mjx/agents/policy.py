"""Trained policies without a learner: ``load_policy(run) -> Policy``.

A policy directory (a run's ``policy/`` or ``results/policies/NAME/``) holds the parameters
(normaliser, policy, Q, alpha, aux) and a marker with the run's whole config. `load_policy`
rebuilds the networks from that config alone (no mesh, no replay buffer, no optimizer) and
restores the parameters onto this process's device, so a policy trained on a GPU runs on a CPU.
Evaluation, the relay and the notebooks load policies through it.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any, Callable

import jax
import jax.numpy as jnp
import ml_collections
from brax.training.acme import running_statistics, specs
from brax.training.agents.sac import networks as sac_networks

from relay_mjx.agents.sac import network_inputs
from relay_mjx.training import checkpoint as ckpt


@dataclasses.dataclass(frozen=True)
class Policy:
  """A loaded policy: ``policy(obs) -> action`` (deterministic), batched over leading axes."""

  apply: Callable[[Any, jax.Array], jax.Array]  # apply(params, obs) -> action; one stable fn
  apply_sample: Callable[[Any, jax.Array, jax.Array], jax.Array]  # (params, obs, key) -> action
  params: Any  # (normaliser, policy params, aux params)
  config: ml_collections.ConfigDict  # the run's training config
  meta: dict[str, Any]  # the policy marker (name, env_kind, lesson, env_steps, commit, ...)
  affordance: Any = None  # the `Affordance` module when the policy was trained with one
  q_params: Any = None
  path: str = ""

  @property
  def env_kind(self) -> str:
    return self.config.env_kind

  @property
  def lesson(self) -> int:
    return int(self.meta.get("lesson", self.config.env.lesson))

  def __call__(self, obs):
    return self.apply(self.params, obs)

  def sample(self, obs, key):
    """An action drawn from the policy's tanh-Gaussian (the mean is `__call__`'s action)."""
    return self.apply_sample(self.params, obs, key)

  def affordance_map(self, obs):
    """A_t (..., M) and the candidates relative to the robot (..., M, 2) at ``obs``."""
    if self.affordance is None:
      raise ValueError(f"{self.path}: this policy was trained without the affordance net")
    return self.affordance.affordance_map(self.params[2], obs)


def policy_dir(run: str) -> str:
  """The policy directory of ``run`` (a training workdir, or a policy directory itself)."""
  inner = os.path.join(run, "policy")
  return inner if os.path.isdir(inner) else run


def policy_digest(run: str) -> str:
  """A digest of the files of ``run``'s policy directory (its parameters and marker): two
  policies of one digest are the same policy, wherever their directories lie. A report that
  resumes checks it, so that a policy republished or found under another ``--runs`` since is
  not mixed into the rows of the one it replaced."""
  import hashlib
  root = policy_dir(run)
  paths = []
  for dirpath, dirs, files in os.walk(root):
    dirs.sort()
    paths += [os.path.join(dirpath, f) for f in files]
  h = hashlib.sha256()
  for path in sorted(paths):
    h.update(os.path.relpath(path, root).encode() + b"\0")
    with open(path, "rb") as f:
      h.update(f.read())
  return h.hexdigest()[:16]


def read_marker(run: str) -> dict[str, Any]:
  path = policy_dir(run)
  marker = os.path.join(path, ckpt.MARKER)
  if not os.path.exists(marker):
    raise ckpt.CheckpointError(f"{run}: no policy checkpoint ({marker} missing)")
  try:
    with open(marker, encoding="utf-8") as f:
      return json.load(f)
  except ValueError as e:
    raise ckpt.CheckpointError(f"{marker} is corrupt: {e}") from None


def observation_size(cfg: ml_collections.ConfigDict, meta: dict[str, Any]) -> int:
  """The env's observation size (recorded in newer markers; else from the env it builds)."""
  if "obs_size" in meta:
    return int(meta["obs_size"])
  from relay_mjx.envs import make_env
  return make_env(cfg.env_kind, config=cfg.env).observation_size


def make_affordance(cfg, meta, env=None):
  """The run's `Affordance` module, or None (configs before it have no ``affordance`` group)."""
  aff_cfg = cfg.get("affordance", None)
  if aff_cfg is None or not aff_cfg.get("enabled", False):
    return None
  from relay_mjx.agents.affordance import Affordance, ObsSlices
  if env is not None:
    slices = ObsSlices.from_env(env)
  else:
    slices = ObsSlices(layout={k: tuple(v) for k, v in meta["obs_layout"].items()},
                       num_candidates=int(cfg.env.num_candidates),
                       patch_shape=(int(cfg.env.aff_angles), len(cfg.env.aff_radii)),
                       push_gap=float(cfg.env.push_gap))
  return Affordance(slices, aff_cfg)


def load_policy(run: str) -> Policy:
  """Loads the policy of ``run`` (a workdir or a policy directory) onto this device."""
  path = policy_dir(run)
  meta = read_marker(run)
  cfg = ml_collections.ConfigDict(meta["config"])
  aux = make_affordance(cfg, meta)
  obs_size = observation_size(cfg, meta)
  in_size = obs_size + (aux.extra_size if aux is not None else 0)
  sc = cfg.sac
  normalize = (running_statistics.normalize if sc.normalize_observations
               else (lambda x, y: x))
  nets = sac_networks.make_sac_networks(
      observation_size=in_size, action_size=int(meta.get("action_size", 2)),
      preprocess_observations_fn=normalize, hidden_layer_sizes=tuple(sc.hidden_sizes),
      q_network_layer_norm=bool(sc.layer_norm))
  k = jax.random.PRNGKey(0)

  def shapes():
    return dict(normalizer_params=running_statistics.init_state(
                    specs.Array((in_size,), jnp.dtype("float32"))),
                policy_params=nets.policy_network.init(k), q_params=nets.q_network.init(k),
                log_alpha=jnp.zeros((), jnp.float32),
                aux_params=aux.init(k) if aux is not None else {})

  target = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(shapes))
  params, _ = ckpt.load_policy(path, target)
  inference = sac_networks.make_inference_fn(nets)

  def act(p, obs, key, deterministic):
    normalizer, policy, aux_params = p
    x = network_inputs(aux, aux_params, obs)
    return inference((normalizer, policy), deterministic=deterministic)(x, key)[0]

  def apply(p, obs):
    return act(p, obs, jax.random.PRNGKey(0), True)

  def apply_sample(p, obs, key):
    return act(p, obs, key, False)

  params = jax.tree.map(jnp.asarray, params)
  return Policy(apply=apply, apply_sample=apply_sample,
                params=(params["normalizer_params"], params["policy_params"],
                        params["aux_params"]),
                config=cfg, meta=meta, affordance=aux, q_params=params["q_params"], path=path)


def heuristic_policy(kind: str, lesson: int | None = None, pusher: str = "heuristic") -> Policy:
  """The heuristic pusher ``pusher`` (a name of `relay_mjx.agents.heuristic.PUSHERS`) as a
  `Policy` of env kind ``kind`` ("room" or "corridor") at ``lesson`` (default: the kind's last),
  so that evaluation can run it wherever it runs a trained policy (a reference: what the task
  asks is possible on these maps with these episode lengths). It acts on the observation alone
  and has no parameters; its sampled action is its action plus its noise (`Pusher.sample`:
  none but for a noisy pusher)."""
  from relay_mjx.agents.heuristic import make_pusher
  from relay_mjx.envs import LESSONS, default_config, make_env
  if kind not in ("room", "corridor"):
    raise ValueError(f"the heuristic pushes (room, corridor), not {kind!r}")
  lesson = int(lesson if lesson is not None else max(LESSONS[kind]))
  cfg = ml_collections.ConfigDict(dict(env_kind=kind, env=default_config(kind, lesson)))
  # the observation's layout is the kind's, whatever the map: the default map's env gives it
  act = make_pusher(pusher, make_env(kind, lesson=lesson))
  apply = lambda p, obs: act(obs)
  return Policy(apply=apply, apply_sample=lambda p, obs, key: act.sample(obs, key), params=(),
                config=cfg,
                meta=dict(name=pusher, env_kind=kind, lesson=lesson),
                path=f"{pusher}:{kind}")


def heuristic_run(run: str) -> tuple[str, str] | None:
  """``(pusher, kind)`` when ``run`` names a heuristic pusher (``heuristic:room``,
  ``heuristic_walls:corridor``, ...: a name of `PUSHERS`, a colon, an env kind), else None."""
  from relay_mjx.agents.heuristic import PUSHERS
  name, sep, kind = run.partition(":")
  return (name, kind) if sep and name in PUSHERS else None


def load_any(run: str) -> Policy:
  """`load_policy(run)`, or `heuristic_policy(KIND, pusher=NAME)` for ``run == "NAME:KIND"``
  (`heuristic_run`)."""
  h = heuristic_run(run)
  if h is not None:
    return heuristic_policy(h[1], pusher=h[0])
  return load_policy(run)
