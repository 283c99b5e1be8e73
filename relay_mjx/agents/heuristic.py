"""The heuristic pusher: go to the push point behind the parcel, then push down the field.

It reads only the observation (the blocks named by ``env.obs_layout``), so it is a policy like
any learned one: the baseline, and later a source of affordance training data.

- Approach: head for the push point (behind the parcel on the field direction ``u``). When the
  straight path would cross the parcel, head first for a waypoint beside it, on the robot's side,
  ``clear`` metres from the parcel centre, and then behind it.
- Push: once on the push line behind the parcel, drive along ``u`` plus a correction that pulls
  the robot back onto the line through the parcel centre (which keeps the push torque-free).
- Walls (``walls=True``, the pusher ``heuristic_walls``): the approach above is a straight line
  and ignores walls, so a wall or an obstacle between the robot and its target holds it there for
  the rest of the episode (most of the room failures on training maps). With ``walls`` the robot,
  while it is not touching the parcel, slides along a wall it is about to drive into instead,
  reading the wall from the observation's occupancy patch.

`PUSHERS` names the variants; ``env.residual`` and ``--run NAME:KIND`` take these names.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from relay_mjx.envs import geometry as geo


def make_heuristic(env, push_gain: float = 4.0, approach_gain: float = 6.0,
                   line_tol: float = 0.04, margin: float = 0.06,
                   direct_angle: float = 0.6, orbit_step: float = 1.0,
                   standoff: float = -0.03, walls: bool = False, wall_near: float = 0.15,
                   wall_reach: float = 0.3, wall_keep: float = 0.3):
  """-> ``policy(obs (..., obs_size)) -> action (..., 2)`` for ``env`` (a PushEnv).

  ``walls``: see the module's docstring; ``wall_near`` (m) is how close a wall sample of the
  occupancy patch must be for the robot to slide, ``wall_reach`` (m) how far out samples count
  towards the wall's normal, ``wall_keep`` how far along the wall the previous action must
  have gone for the robot to keep its direction. With ``walls``, room lesson 3 on the training
  maps gen:0-15 (every room leg, 256 episodes) went from 0.754 to 0.840 success
  (results/reward_terms_room_walls_cpu.json)."""
  pusher = _make_pusher(env, push_gain, approach_gain, line_tol, margin, direct_angle,
                        orbit_step, standoff)
  if not walls:
    return pusher
  return _slide_along_walls(env, pusher, wall_near, wall_reach, wall_keep)


# the heuristic pushers by name: `make_pusher(name, env)`. ``noise``: the standard deviation of
# the Gaussian noise its sampled action adds to its action (`Pusher.sample`). Most of
# heuristic_walls' failures on the training maps gen:0-15 are a parcel pressed against a wall
# with its push point in the wall; noise shakes it loose. 0.4 was chosen on those maps (a sweep
# of 0.2-0.8 by hand: 0.35-0.5 did best, 0.8 worse than none); its figure there is in
# results/reward_terms_room_noisy_cpu.json (`benchmarks/reward_terms.py --sample`)
PUSHERS = {"heuristic": {}, "heuristic_walls": dict(walls=True),
           "heuristic_walls_noisy": dict(walls=True, noise=0.4)}


class Pusher:
  """A heuristic pusher as a policy: ``pusher(obs)`` is its action, ``pusher.sample(obs, key)``
  that action plus ``noise`` times standard Gaussian noise, clipped to [-1, 1] (itself when
  ``noise`` is 0), as a trained policy has a mean and a sampled action."""

  def __init__(self, act, noise: float = 0.0):
    self.act, self.noise = act, float(noise)

  def __call__(self, obs):
    return self.act(obs)

  def sample(self, obs, key):
    a = self.act(obs)
    if not self.noise:
      return a
    return jnp.clip(a + self.noise * jax.random.normal(key, a.shape, a.dtype), -1.0, 1.0)


def is_noisy(name: str) -> bool:
  """Whether pusher ``name``'s sampled action differs from its action."""
  return bool(PUSHERS.get(name, {}).get("noise", 0.0))


def make_pusher(name: str, env) -> Pusher:
  """The heuristic pusher ``name`` (a key of `PUSHERS`) for ``env``."""
  if name not in PUSHERS:
    raise ValueError(f"unknown heuristic pusher {name!r}; one of {', '.join(PUSHERS)}")
  spec = dict(PUSHERS[name])
  noise = spec.pop("noise", 0.0)
  return Pusher(make_heuristic(env, **spec), noise)


def _slide_along_walls(env, pusher, near: float, reach: float, keep: float):
  """``pusher`` with its action turned along a wall the robot is about to drive into.

  The wall's normal (pointing away from it) is the sum of the directions from the occupied
  samples of the occupancy patch to the robot, weighted by how far inside ``reach`` each is. When
  a sample is nearer than ``near``, the action heads into the wall and the robot is not touching
  the parcel, the robot goes along the wall at the action's speed (pressed against it: adding
  a step off the wall took it out of ``near`` and lost the direction below), in the direction
  along the wall its previous action went (the observation's ``prev_action``), when that went
  along it by more than ``keep``, else in the one the action leans to. Without the first rule
  a robot whose target lies straight behind a wall's face dithered there: each slide turned the
  action's lean back towards the middle of the face."""
  lay = env.unwrapped.obs_layout
  # (K, 2) sample offsets from the robot, in the observation frame; numpy, since the pusher may
  # first be built inside a jitted step (a residual env's) and must not keep its tracers
  patch = np.asarray(env.unwrapped._patch, np.float32)
  pd = np.linalg.norm(patch, axis=-1)
  towards_robot = -patch / np.maximum(pd, 1e-3)[:, None]  # unit, from each sample to the robot

  def policy(obs):
    v = pusher(obs)
    occ = obs[..., lay["occupancy"]]
    w = occ * jnp.clip(reach - pd, 0.0, None)
    n = geo.safe_unit(jnp.sum(w[..., None] * towards_robot, -2))
    nearest = jnp.min(jnp.where(occ > 0.5, pd, jnp.inf), -1, keepdims=True)
    into = jnp.sum(v * n, -1, keepdims=True)
    t = jnp.stack([-n[..., 1], n[..., 0]], -1)
    speed = geo.safe_norm(v, keepdims=True)
    vt = jnp.sum(v * t, -1, keepdims=True)
    prev_t = jnp.sum(obs[..., lay["prev_action"]] * t, -1, keepdims=True)
    lean = jnp.where(vt >= 0, 1.0, -1.0)
    side = jnp.where(jnp.abs(prev_t) > keep, jnp.sign(prev_t), lean)
    touching = obs[..., lay["contact"]][..., :1] > 0.5
    slide = (nearest < near) & (into < 0) & ~touching
    out = jnp.where(slide, side * speed * t, v)
    return out / jnp.maximum(geo.safe_norm(out, keepdims=True), 1.0)

  return policy


def _make_pusher(env, push_gain, approach_gain, line_tol, margin, direct_angle, orbit_step,
                 standoff):
  lay = env.unwrapped.obs_layout
  spec = env.unwrapped.spec
  clear = spec.parcel_radius + spec.robot_radius + margin

  def policy(obs):
    parcel_rel = obs[..., lay["parcel_rel"]]  # parcel - robot
    u = obs[..., lay["field_dir"]]
    # Aim `standoff` behind the env's push point; negative aims into contact. The env's point
    # keeps the disc `push_gap` off the boundary along the push ray, and on a yawed parcel that
    # is farther out than contact: aiming there, the push often started at a glancing angle
    # (room lesson 1: 0.60 success at standoff 0, 0.97 at -0.02, 0.98 at -0.04; 128 episodes).
    push_rel = obs[..., lay["push_rel"]] - standoff * u  # push point - robot
    rp = -parcel_rel  # robot relative to parcel
    along = jnp.sum(rp * u, -1, keepdims=True)  # > 0: robot in front of the parcel
    perp = jnp.stack([-u[..., 1], u[..., 0]], -1)
    # Orbit: unless the robot is already within `direct_angle` of the back of the parcel, head
    # for a waypoint on the keep-out circle, rotated from the robot's bearing towards the back.
    rp_u = geo.safe_unit(rp)
    cos_phi = jnp.sum(rp_u * -u, -1, keepdims=True)
    phi = jnp.arccos(jnp.clip(cos_phi, -1.0, 1.0))
    cross = rp_u[..., :1] * -u[..., 1:] - rp_u[..., 1:] * -u[..., :1]
    turn = jnp.where(cross >= 0, 1.0, -1.0) * jnp.minimum(phi, orbit_step)
    c, s_ = jnp.cos(turn), jnp.sin(turn)
    w = jnp.concatenate([c * rp_u[..., :1] - s_ * rp_u[..., 1:],
                         s_ * rp_u[..., :1] + c * rp_u[..., 1:]], -1)
    waypoint_rel = parcel_rel + clear * w
    direct = cos_phi >= jnp.cos(direct_angle)
    target_rel = jnp.where(direct, push_rel, waypoint_rel)
    approach = approach_gain * target_rel
    # push mode: on the push line, behind the parcel, close to it
    lateral = jnp.abs(jnp.sum(push_rel * perp, -1, keepdims=True))
    behind = (along < 0) & (lateral < line_tol) & (geo.safe_norm(push_rel, keepdims=True) < 0.08)
    line_fix = push_rel - jnp.sum(push_rel * u, -1, keepdims=True) * u
    push = u + push_gain * line_fix
    v = jnp.where(behind, push, approach)
    n = geo.safe_norm(v, keepdims=True)
    return v / jnp.maximum(n, 1.0)

  return policy


def make_standby_heuristic(env, hold: float = 0.5, clear_gain: float = 3.0,
                           extra_margin: float = 0.1, cross_clear: float = 1.0,
                           slide: bool = True):
  """-> ``policy(obs) -> action`` for the standby env: head down the wait zone's field until
  within ``hold`` of ``radius``, and step sideways off the parcel's route whenever closer to it
  than ``path_margin`` + ``extra_margin`` (the baseline of the Standby skill).

  The route is kept clear of only where it matters: within ``radius`` of the zone (where the
  robot waits), or with the parcel nearer than ``cross_clear``. A robot on its way from farther
  off follows the zone's field across the route, far ahead of the parcel. Near the route, the
  part of the field's direction that points into it is turned along it, towards the zone
  (``zone_rel``'s side). Without these two rules, a zone beyond the route (its field pointing
  straight across it, against the step off it) held the robot still outside ``radius``, and the
  relay waited for it for the rest of the episode (held-out maps 9101 and 9104: docs/relay.md).
  ``cross_clear=inf, slide=False`` is the heuristic before these rules (a baseline of
  `benchmarks/relay_sweep.py`).
  """
  lay = env.unwrapped.obs_layout
  cfg = env.unwrapped.config
  margin = cfg.path_margin + extra_margin

  def policy(obs):
    zdir = obs[..., lay["zone_dir"]]
    dz = obs[..., lay["zone_dist"]]
    zone_rel = obs[..., lay["zone_rel"]]  # zone centre - robot
    route_rel = obs[..., lay["route_rel"]]  # nearest route point ahead - robot
    route_dir = obs[..., lay["route_dir"]]
    go = jnp.where(dz > hold * cfg.radius, zdir, 0.0)
    # away from the route, perpendicular to it (the side the robot is already on)
    perp = jnp.stack([-route_dir[..., 1], route_dir[..., 0]], -1)
    side = jnp.where(jnp.sum(-route_rel * perp, -1, keepdims=True) >= 0, 1.0, -1.0)
    out = side * perp
    d = geo.safe_norm(route_rel, keepdims=True)
    keep_off = (dz <= cfg.radius) | (
        geo.safe_norm(obs[..., lay["parcel_rel"]], keepdims=True) < cross_clear)
    d = jnp.where(keep_off, d, jnp.inf)
    away = jnp.where(d < margin, clear_gain * (margin - d) / margin * out, 0.0)
    # near the route: go's part into it, turned along the route towards the zone
    into = jnp.maximum(-jnp.sum(go * out, -1, keepdims=True), 0.0)
    toward = jnp.where(jnp.sum(zone_rel * route_dir, -1, keepdims=True) >= 0, 1.0, -1.0)
    turned = go + into * out + into * toward * route_dir if slide else go
    v = jnp.where(d < margin, away + 0.3 * turned, go)
    n = geo.safe_norm(v, keepdims=True)
    return v / jnp.maximum(n, 1.0)

  return policy
