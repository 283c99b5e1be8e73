"""The Affordance Net f_psi: is a push from here Effective Contact or must the robot Reposition?

f_psi (paper, sec. II-B) maps the local spatial perception of one push, the robot at some point
of the parcel's boundary pushing towards its centre, to two logits (classes `EFFECTIVE`,
`REPOSITION`). Its input, built from the corridor env's observation alone (`push_inputs`):

- ``patch`` (A, R): the map's occupancy on a polar grid around the parcel (A angles, R radii),
  turned into the push frame (angle 0 = the push direction), so a wall ahead of the push looks
  the same whichever way the push points. The env observes it in the world frame (block
  ``aff_patch``); turning it is a circular interpolation along the angle axis.
- ``pose`` (6,): the distance-field direction in the push frame (cos, sin), the parcel's yaw
  relative to the push (cos 4x, sin 4x: which face or corner is pushed), the robot's gap to the
  parcel and its wall clearance.

Training samples come from rollouts (`harvest`, and the replay during joint training) and are
labelled from their next K steps (`label_windows`): Effective Contact when the robot touches the
parcel at t and the parcel's distance-field value falls by at least ``margin`` within K steps of
the same episode; Reposition when the window shows no such fall; masked (no label) when the
episode was truncated, or the data ends, before the window could tell. The loss is the
cross-entropy of eq. (2), over the labelled samples.

The affordance map A_t (`affordance_map`) is f_psi at the env's M candidate push points around
the parcel, each evaluated as if the robot stood there (gap ``push_gap``, the candidate's wall
clearance); the learner's networks see {obs, A_t, p_push} with p_push the best-scoring candidate
relative to the robot (`Affordance.features`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
import optax

EFFECTIVE, REPOSITION = 0, 1  # class indices of f_psi's two logits
POSE_FEATURES = 6


def default_config() -> ml_collections.ConfigDict:
  """The ``affordance`` group of a training config (see configs/corridor_l2.py)."""
  return ml_collections.ConfigDict(dict(
      enabled=False,  # guide the corridor skill with f_psi (A_t and p_push in the obs)
      horizon=20,  # K: env steps of future a label looks at
      # metres the parcel's field value must fall within K steps. At 0.1 m nearly every push
      # counted as effective (the label was close to "touching"); at 0.3 m about half of the
      # held-out pushes are Reposition (held_out_touching in results/affordance.json)
      margin=0.3,
      joint=True,  # train f_psi inside the SAC step on the replay's K-step windows; False freezes
      init_from="",  # a dir with a pre-trained net (affordance/ of a run): skip harvest + pretrain
      loss_weight=1.0,  # weight of the cross-entropy in the joint loss
      batch_size=256,  # windows per joint SGD step
      learning_rate=1e-3,
      channels=(16, 16),  # conv encoder over the polar patch
      hidden_sizes=(64, 64),
      harvest=ml_collections.ConfigDict(dict(
          lesson=0,  # the lesson whose training env is harvested (0: the curriculum's last)
          num_envs=256,  # parallel rollouts per source
          steps=400,  # env steps per rollout
          rounds=2,  # rollouts of num_envs x steps per source
          sources=("heuristic", "results/policies/room_l3"),  # "heuristic" or a policy dir
          noise=0.3,  # std of Gaussian action noise (clipped actions)
          random_prob=0.1,  # per step: a uniform random action instead
      )),
      pretrain=ml_collections.ConfigDict(dict(
          steps=2000,  # SGD steps on the harvest before SAC starts
          batch_size=512,
          holdout=0.2,  # fraction of harvest episodes held out for the reported metrics
      )),
  ))


# ---- the inputs of one push, from the observation ------------------------------------------

def rotate_patch(patch: jax.Array, angle: jax.Array) -> jax.Array:
  """(..., A, R) world-frame polar patch -> the same patch with angle 0 at world ``angle``.

  Row j of the output is the patch at world angle ``angle + 2 pi j / A``, linearly interpolated
  between the two nearest rows (the angle axis is circular).
  """
  a = patch.shape[-2]
  pos = jnp.mod(angle, 2 * jnp.pi) / (2 * jnp.pi) * a  # fractional row of the push direction
  i0 = jnp.floor(pos).astype(jnp.int32)
  f = (pos - i0)[..., None, None]
  rows = (i0[..., None] + jnp.arange(a)) % a  # (..., A)
  take = lambda r: jnp.take_along_axis(patch, r[..., None], axis=-2)
  return (1 - f) * take(rows) + f * take((rows + 1) % a)


def push_inputs(patch, field_dir, yaw4, push_dir, gap, clearance):
  """f_psi's input for pushes along world unit vectors ``push_dir`` (..., 2).

  ``patch`` (..., A, R) world-frame occupancy, ``field_dir`` (..., 2) the field's unit move
  direction at the parcel, ``yaw4`` (..., 2) = (cos 4 yaw, sin 4 yaw), ``gap`` and
  ``clearance`` (...,) the robot's gap to the parcel and its wall clearance (metres).
  -> (rotated patch (..., A, R), pose (..., POSE_FEATURES)).
  """
  psi = jnp.arctan2(push_dir[..., 1], push_dir[..., 0])
  c, s = jnp.cos(psi), jnp.sin(psi)
  u_along = field_dir[..., 0] * c + field_dir[..., 1] * s
  u_left = -field_dir[..., 0] * s + field_dir[..., 1] * c
  c4, s4 = jnp.cos(4 * psi), jnp.sin(4 * psi)
  rel_c = yaw4[..., 0] * c4 + yaw4[..., 1] * s4  # cos 4 (yaw - psi)
  rel_s = yaw4[..., 1] * c4 - yaw4[..., 0] * s4
  pose = jnp.stack([u_along, u_left, rel_c, rel_s, jnp.clip(gap, -0.05, 0.5) / 0.1,
                    jnp.clip(clearance, -0.1, 0.5) / 0.1], -1)
  return rotate_patch(patch, psi), pose


@dataclasses.dataclass(frozen=True)
class ObsSlices:
  """Where the affordance inputs sit in the corridor env's flat observation."""

  layout: dict[str, tuple[int, int]]  # block name -> (start, stop)
  num_candidates: int
  patch_shape: tuple[int, int]  # (A, R)
  push_gap: float

  @classmethod
  def from_env(cls, env) -> "ObsSlices":
    env = env.unwrapped
    lay = {k: (s.start, s.stop) for k, s in env.obs_layout.items()}
    for need in ("aff_patch", "candidates", "robot_clear"):
      if need not in lay:
        raise ValueError(f"the {env.kind} env's observation has no {need!r} block: the "
                         "affordance net needs the corridor env")
    cfg = env.config
    return cls(lay, int(cfg.num_candidates), (int(cfg.aff_angles), len(cfg.aff_radii)),
               float(cfg.push_gap))

  def get(self, obs, name):
    a, b = self.layout[name]
    return obs[..., a:b]


def own_push(sl: ObsSlices, obs):
  """f_psi's input for the robot's own push (towards the parcel centre from where it stands)."""
  patch = sl.get(obs, "aff_patch").reshape(obs.shape[:-1] + sl.patch_shape)
  robot_to_parcel = sl.get(obs, "parcel_rel")
  n = jnp.sqrt(jnp.sum(robot_to_parcel ** 2, -1, keepdims=True) + 1e-12)
  contact = sl.get(obs, "contact")  # touching, normal (2), gap
  return push_inputs(patch, sl.get(obs, "field_dir"), sl.get(obs, "parcel_yaw"),
                     robot_to_parcel / n, contact[..., 3], sl.get(obs, "robot_clear")[..., 0])


def candidate_pushes(sl: ObsSlices, obs):
  """f_psi's inputs at the M candidates (robot there, ``push_gap`` off): (..., M, A, R), (..., M, 6);
  and the candidates relative to the robot (..., M, 2)."""
  m = sl.num_candidates
  cand = sl.get(obs, "candidates").reshape(obs.shape[:-1] + (m, 5))
  to_robot, to_parcel, clear = cand[..., :2], cand[..., 2:4], cand[..., 4]
  n = jnp.sqrt(jnp.sum(to_parcel ** 2, -1, keepdims=True) + 1e-12)
  patch = sl.get(obs, "aff_patch").reshape(obs.shape[:-1] + (1,) + sl.patch_shape)
  bcast = lambda x: jnp.broadcast_to(x[..., None, :], x.shape[:-1] + (m, x.shape[-1]))
  patch_in, pose = push_inputs(jnp.broadcast_to(patch, patch.shape[:-3] + (m,) + sl.patch_shape),
                               bcast(sl.get(obs, "field_dir")), bcast(sl.get(obs, "parcel_yaw")),
                               -to_parcel / n, jnp.full(clear.shape, sl.push_gap), clear)
  return patch_in, pose, to_robot


# ---- the network --------------------------------------------------------------------------

class AffordanceNet(nn.Module):
  """Conv encoder over the push-frame polar patch (circular in angle) + MLP over the pose."""

  channels: tuple[int, ...] = (16, 16)
  hidden_sizes: tuple[int, ...] = (64, 64)

  @nn.compact
  def __call__(self, patch, pose):
    lead = patch.shape[:-2]
    x = patch.reshape((-1,) + patch.shape[-2:] + (1,))  # (N, A, R, 1)
    for ch in self.channels:
      x = jnp.concatenate([x[:, -1:], x, x[:, :1]], axis=1)  # wrap the angle axis
      x = nn.relu(nn.Conv(ch, (3, 3), padding=((0, 0), (1, 1)))(x))
    x = x.reshape((x.shape[0], -1))
    x = jnp.concatenate([x, pose.reshape((-1, pose.shape[-1]))], -1)
    for h in self.hidden_sizes:
      x = nn.relu(nn.Dense(h)(x))
    return nn.Dense(2)(x).reshape(lead + (2,))


def cross_entropy(logits, labels, mask):
  """Eq. (2): mean over labelled samples of -log f_psi(o)_y (``mask`` 1 where labelled)."""
  nll = optax.softmax_cross_entropy_with_integer_labels(logits, labels)
  m = mask.astype(jnp.float32)
  return jnp.sum(nll * m) / jnp.maximum(jnp.sum(m), 1.0)


# ---- labels from K-step windows -----------------------------------------------------------

def label_windows(touching0, dist0, dists, ends, terms, margin, valid=None):
  """Labels of samples from their next K steps (one episode's steps only).

  ``touching0`` (...,) the robot touches the parcel at t; ``dist0`` (...,) the parcel's field
  value at t; ``dists`` (..., K) its value after steps t .. t+K-1; ``ends`` (..., K) 1 where
  that step ended the episode (termination or truncation); ``terms`` (..., K) 1 where it ended
  it by termination (the outcome is then known); ``valid`` (..., K) 0 on steps past the data
  (default: all there).
  -> (label (...,) int32, mask (...,) bool): EFFECTIVE if touching and the value fell by
  ``margin`` within the episode's part of the window, or the episode terminated in it (the
  parcel reached the goal); REPOSITION if not touching, or if the
  whole window lies in the episode (or the episode terminated in it) and the value did not
  fall; masked (unknown) when a truncation or the end of the data cut the window first.
  """
  # step j is in the episode if no earlier step of the window ended it
  before = jnp.concatenate([jnp.zeros_like(ends[..., :1]), ends[..., :-1]], -1)
  inside = jnp.cumsum(before, -1) == 0
  if valid is not None:
    inside &= valid > 0
  # a termination is the parcel reaching the goal (the envs also end a non-finite state, rarely)
  terminated = jnp.any(inside & (terms > 0), -1)
  cut = jnp.any(ends[..., :-1] > 0, -1)  # an end before the last step cuts the window short
  if valid is not None:
    cut |= jnp.any(valid <= 0, -1)  # and so does the end of the data
  fell = jnp.any(inside & (dist0[..., None] - dists >= margin), -1) | terminated
  known = ~cut | terminated
  effective = touching0 & fell
  label = jnp.where(effective, EFFECTIVE, REPOSITION).astype(jnp.int32)
  # known: not pushing now (Reposition whatever follows), a fall seen before any cut, or a
  # window that the episode fills (or ends by termination in)
  mask = ~touching0 | effective | known
  return label, mask


def metrics(logits, labels, mask) -> dict[str, Any]:
  """Accuracy, balanced accuracy, ROC AUC and class counts over the labelled samples (numpy)."""
  logits, labels, mask = (np.asarray(x) for x in (logits, labels, mask))
  y, lg = labels[mask], logits[mask]
  score = lg[:, EFFECTIVE] - lg[:, REPOSITION]
  pred = np.where(score > 0, EFFECTIVE, REPOSITION)
  pos, neg = y == EFFECTIVE, y == REPOSITION
  tpr = float(np.mean(pred[pos] == EFFECTIVE)) if pos.any() else math.nan
  tnr = float(np.mean(pred[neg] == REPOSITION)) if neg.any() else math.nan
  return dict(accuracy=float(np.mean(pred == y)) if y.size else math.nan,
              balanced_accuracy=0.5 * (tpr + tnr), roc_auc=roc_auc(score, pos),
              effective=int(pos.sum()), reposition=int(neg.sum()), unlabelled=int((~mask).sum()))


def roc_auc(score, positive) -> float:
  """Area under the ROC curve (the Mann-Whitney statistic, ties counted half)."""
  score, positive = np.asarray(score, np.float64), np.asarray(positive, bool)
  n_pos, n_neg = int(positive.sum()), int((~positive).sum())
  if n_pos == 0 or n_neg == 0:
    return math.nan
  from scipy.stats import rankdata
  ranks = rankdata(score)
  return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


# ---- the learner's auxiliary module -------------------------------------------------------

class Affordance:
  """f_psi as an auxiliary module of `relay_mjx.agents.sac.SAC` (see its ``aux`` argument).

  It contributes: its params and optimizer; ``features`` (A_t and p_push, appended to every
  network input); a joint loss on the replay's K-step windows (``window`` = K); and the replay
  extra it needs (``episode_end`` of each transition).
  """

  name = "affordance"

  def __init__(self, slices: ObsSlices, config: ml_collections.ConfigDict):
    self.slices, self.config = slices, config
    self.net = AffordanceNet(tuple(config.channels), tuple(config.hidden_sizes))
    self.optimizer = optax.adam(config.learning_rate)
    self.window = int(config.horizon) if config.joint else 0
    self.trainable = bool(config.joint)
    self.batch_size = int(config.batch_size)
    self.extra_size = slices.num_candidates + 2

  def init(self, key):
    a, r = self.slices.patch_shape
    return self.net.init(key, jnp.zeros((1, a, r)), jnp.zeros((1, POSE_FEATURES)))

  def apply(self, params, patch, pose):
    return self.net.apply(params, patch, pose)

  def affordance_map(self, params, obs):
    """A_t (..., M): P(Effective Contact) at each candidate; and the candidates rel. robot."""
    patch, pose, to_robot = candidate_pushes(self.slices, obs)
    return jax.nn.softmax(self.apply(params, patch, pose), -1)[..., EFFECTIVE], to_robot

  def features(self, params, obs):
    """(..., M + 2): A_t and p_push (the best candidate relative to the robot)."""
    a_map, to_robot = self.affordance_map(params, obs)
    best = jnp.argmax(a_map, -1)
    p_push = jnp.take_along_axis(to_robot, best[..., None, None], -2)[..., 0, :]
    return jnp.concatenate([a_map, p_push], -1)

  def replay_extras(self, done, truncation):
    del truncation
    return {"episode_end": done}

  def labels(self, window):
    """Labels of a batch of K-step windows (a `Transition` with a (B, K) leading shape)."""
    sl, c = self.slices, self.config
    obs0 = window.observation[:, 0]
    contact = sl.get(obs0, "contact")
    dist0 = sl.get(obs0, "field_dist")[..., 0]
    dists = sl.get(window.next_observation, "field_dist")[..., 0]
    ends = window.extras["aux"]["episode_end"]
    terms = ends * (window.discount == 0)
    return label_windows(contact[..., 0] > 0.5, dist0, dists, ends, terms, c.margin)

  def loss(self, params, window):
    """The joint cross-entropy term on replay windows -> (loss, metrics)."""
    label, mask = self.labels(window)
    patch, pose = own_push(self.slices, window.observation[:, 0])
    logits = self.apply(params, patch, pose)
    ce = cross_entropy(logits, label, mask)
    acc = jnp.sum((jnp.argmax(logits, -1) == label) * mask) / jnp.maximum(jnp.sum(mask), 1)
    return self.config.loss_weight * ce, dict(affordance_loss=ce, affordance_accuracy=acc,
                                              affordance_effective=jnp.mean(
                                                  (label == EFFECTIVE) & mask))
