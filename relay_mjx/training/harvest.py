"""Affordance data and pre-training: harvest labelled pushes from rollouts, fit f_psi on them.

`harvest` runs batched, jitted rollouts in the (corridor) training env with the heuristic pusher
and with trained room policies, with injected exploration noise (Gaussian on the action, and a
uniform random action with some probability) so that both classes occur; each step gives one
sample: f_psi's input for the robot's own push and a label from the next K steps of the same
episode (`relay_mjx.agents.affordance.label_windows`; the end of the rollout counts as a cut).
`pretrain` fits f_psi with the cross-entropy of eq. (2) on the training episodes and reports
accuracy, balanced accuracy and ROC AUC on held-out episodes (whole rollouts of held-out envs).
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from relay_mjx.agents import affordance as A
from relay_mjx.agents.heuristic import make_heuristic
from relay_mjx.envs.wrappers import TrainingEnv
from relay_mjx.training import checkpoint as ckpt


def source_policy(source: str, env, resolve=lambda p: p):
  """``obs -> action`` for a harvest source: 'heuristic' or a policy directory (a room policy
  reads the leading blocks of the corridor observation, which are the room observation)."""
  if source == "heuristic":
    return make_heuristic(env)
  from relay_mjx.agents.policy import load_policy, observation_size
  pol = load_policy(resolve(source))
  n = observation_size(pol.config, pol.meta)
  if n > env.observation_size:
    raise ValueError(f"harvest source {source}: its observation ({n}) is larger than the "
                     f"{env.unwrapped.kind} env's ({env.observation_size})")
  return lambda obs: pol(obs[..., :n])


def rollout(env, policy, key, num_envs: int, steps: int, episode_length: int, noise: float,
            random_prob: float):
  """One batched, jitted rollout with exploration noise -> per step (T, B, ...) arrays."""
  tenv = TrainingEnv(env, episode_length)

  @jax.jit
  def run(key):
    k0, key = jax.random.split(key)
    state = tenv.reset(jax.random.split(k0, num_envs))

    def body(carry, k):
      s = carry
      k1, k2, k3 = jax.random.split(k, 3)
      a = policy(s.obs)
      a = a + noise * jax.random.normal(k1, a.shape)
      rand = jax.random.uniform(k2, a.shape, minval=-1.0, maxval=1.0)
      a = jnp.where(jax.random.uniform(k3, a.shape[:1] + (1,)) < random_prob, rand, a)
      ns = tenv.step(s, jnp.clip(a, -1.0, 1.0))
      out = dict(obs=s.obs, next_obs=ns.info["terminal_obs"], done=ns.done,
                 truncation=ns.info["truncation"], success=ns.metrics["success"])
      return ns, out

    _, out = jax.lax.scan(body, state, jax.random.split(key, steps))
    return out
  return run(key)


def label_rollout(aff: A.Affordance, out, horizon: int, margin: float):
  """Samples of one rollout: (patch (N, A, R), pose (N, 6), label (N,), mask (N,), env (N,),
  touching (N,))."""
  sl = aff.slices
  t, b = out["done"].shape
  pad = lambda x, v: jnp.concatenate([x, jnp.full((horizon,) + x.shape[1:], v, x.dtype)])
  dist_next = pad(sl.get(out["next_obs"], "field_dist")[..., 0], 0.0)
  ends = pad(out["done"], 0.0)
  terms = pad(out["done"] * (1.0 - out["truncation"]), 0.0)
  valid = pad(jnp.ones_like(out["done"]), 0.0)  # past the data: a cut (unknown outcome)
  idx = jnp.arange(t)[:, None] + jnp.arange(horizon)[None]  # (T, K)
  win = lambda x: jnp.moveaxis(x[idx], 1, -1)  # (T, B) -> (T, B, K)
  touching = sl.get(out["obs"], "contact")[..., 0] > 0.5
  label, mask = A.label_windows(
      touching, sl.get(out["obs"], "field_dist")[..., 0], win(dist_next),
      win(ends), win(terms), margin, win(valid))
  patch, pose = A.own_push(sl, out["obs"])
  env_id = jnp.broadcast_to(jnp.arange(b)[None], (t, b))
  flat = lambda x: x.reshape((t * b,) + x.shape[2:])
  return tuple(map(flat, (patch, pose, label, mask, env_id, touching)))


def harvest(env, aff: A.Affordance, cfg, key, resolve=lambda p: p, log=print):
  """All sources' labelled samples (numpy) and per-source counts."""
  h = cfg.harvest
  parts, counts = [], {}
  for si, source in enumerate(h.sources):
    policy = source_policy(source, env, resolve)
    for r in range(int(h.rounds)):
      k = jax.random.fold_in(jax.random.fold_in(key, si), r)
      out = rollout(env, policy, k, int(h.num_envs), int(h.steps), int(env.config.episode_length),
                    float(h.noise), float(h.random_prob))
      p, pose, y, m, e, touch = jax.device_get(label_rollout(aff, out, int(cfg.horizon),
                                                             float(cfg.margin)))
      # env ids unique across sources and rounds, for the held-out split by whole rollouts
      e = e + (si * int(h.rounds) + r) * int(h.num_envs)
      parts.append((p, pose, y, m, e, touch))
      c = counts.setdefault(source, dict(samples=0, effective=0, reposition=0, successes=0))
      c["samples"] += int(m.sum())
      c["effective"] += int(((y == A.EFFECTIVE) & m).sum())
      c["reposition"] += int(((y == A.REPOSITION) & m).sum())
      c["successes"] += int(np.asarray(out["success"]).sum())
    log(f"[affordance] harvest {source}: {counts[source]}")
  data = tuple(np.concatenate([p[i] for p in parts]) for i in range(6))
  return data, counts


def pretrain(aff: A.Affordance, params, data, cfg, key, log=print):
  """Fits f_psi (eq. 2) on the training episodes of ``data``; -> (params, held-out metrics)."""
  patch, pose, y, m, env_id, touching = data
  pc = cfg.pretrain
  rng = np.random.default_rng(int(jax.random.randint(key, (), 0, 2 ** 30)))
  envs = np.unique(env_id)
  held = rng.permutation(envs)[:max(1, int(round(len(envs) * float(pc.holdout))))]
  test = np.isin(env_id, held)
  train_idx = np.flatnonzero(~test & m)
  if train_idx.size == 0:
    raise ValueError("the harvest gave no labelled training sample (more steps or envs?)")
  opt = optax.adam(float(cfg.learning_rate))
  dev = jax.device_put((patch[train_idx], pose[train_idx], y[train_idx]))

  # the data is an argument, not a closure constant (which XLA would embed in the program)
  @jax.jit
  def fit(params, opt_state, key, dev):
    def step(carry, k):
      params, opt_state = carry
      i = jax.random.randint(k, (int(pc.batch_size),), 0, dev[2].shape[0])
      loss, g = jax.value_and_grad(lambda p: A.cross_entropy(
          aff.apply(p, dev[0][i], dev[1][i]), dev[2][i], jnp.ones_like(i)))(params)
      u, opt_state = opt.update(g, opt_state)
      return (optax.apply_updates(params, u), opt_state), loss
    (params, opt_state), losses = jax.lax.scan(step, (params, opt_state),
                                               jax.random.split(key, int(pc.steps)))
    return params, losses

  t0 = time.time()
  params, losses = fit(params, opt.init(params), key, dev)
  losses = np.asarray(losses)
  logits = np.concatenate([np.asarray(jax.jit(aff.apply)(params, patch[test][i:i + 65536],
                                                        pose[test][i:i + 65536]))
                           for i in range(0, int(test.sum()), 65536)] or [np.zeros((0, 2))])
  held_metrics = A.metrics(logits, y[test], m[test])
  # among pushes alone: not touching is Reposition by definition, so the metrics above also
  # count that f_psi sees the robot's gap; these say whether it tells good pushes from bad
  held_touching = A.metrics(logits, y[test], m[test] & touching[test])
  train_counts = A.metrics(np.zeros((train_idx.size, 2)), y[train_idx], np.ones(train_idx.size,
                                                                                 bool))
  rep = dict(held_out=held_metrics, held_out_touching=held_touching,
             **{k: held_metrics[k] for k in
                                       ("accuracy", "balanced_accuracy", "roc_auc")},
             train=dict(effective=train_counts["effective"],
                        reposition=train_counts["reposition"]),
             held_out_envs=int(len(held)), envs=int(len(envs)), steps=int(pc.steps),
             loss_first=float(losses[:50].mean()), loss_last=float(losses[-50:].mean()),
             fit_s=time.time() - t0)
  log(f"[affordance] pretrain: held-out accuracy {rep['accuracy']:.3f} balanced "
      f"{rep['balanced_accuracy']:.3f} ROC AUC {rep['roc_auc']:.3f} "
      f"(effective {held_metrics['effective']}, reposition {held_metrics['reposition']}); "
      f"touching only: balanced {held_touching['balanced_accuracy']:.3f} ROC AUC "
      f"{held_touching['roc_auc']:.3f} (effective {held_touching['effective']}, reposition "
      f"{held_touching['reposition']})")
  return params, rep


def save_net(path: str, params, meta: dict[str, Any]) -> None:
  ckpt.save_policy(path, {"aux_params": params}, meta)


def load_net(path: str, target_params):
  """A pre-trained f_psi saved by `save_net` (``affordance.init_from``)."""
  inner = os.path.join(path, "affordance")
  path = inner if os.path.isdir(inner) else path
  got, meta = ckpt.load_policy(path, {"aux_params": target_params})
  return jax.tree.map(jnp.asarray, got["aux_params"]), meta


def write_report(path: str, report: dict[str, Any]) -> None:
  with open(path, "w", encoding="utf-8") as f:
    json.dump(report, f, indent=2, default=float)
