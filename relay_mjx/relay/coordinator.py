"""The relay coordinator's rules: pure jnp functions of (current leg, the legs' robots).

Every step and per robot: the robot of the current leg is ACTIVE (it pushes with the leg's skill);
a robot with a leg still ahead is on STANDBY at that leg's start zone; any other robot HOLDs
still, or backs off the parcel while within ``clear_radius`` of it (`retreat`: a robot that has
just handed the parcel over stands where the next pusher needs to be). A robot that serves two legs in a row stays ACTIVE across them. The parcel changes legs when
it reaches the current leg's goal and the next leg's robot is in place (`RelayEnv.step`). Some
robot is always ACTIVE while the parcel is undelivered, so the robots are never all idle.
"""

from __future__ import annotations

import jax.numpy as jnp

HOLD, ACTIVE, STANDBY = 0, 1, 2
ROLES = {HOLD: "hold", ACTIVE: "active", STANDBY: "standby"}


def upcoming_leg(leg, leg_robot, num_robots: int):
  """(R,) int32: for each robot, the first leg after ``leg`` that it serves, or -1."""
  n = leg_robot.shape[0]
  j = jnp.arange(n)
  serves = (leg_robot[None, :] == jnp.arange(num_robots)[:, None]) & (j[None, :] > leg)
  first = jnp.argmax(serves, axis=1)
  return jnp.where(jnp.any(serves, axis=1), first, -1).astype(jnp.int32)


def roles(leg, leg_robot, upcoming, num_robots: int):
  """(R,) int32 role of each robot at leg ``leg`` (HOLD, ACTIVE or STANDBY)."""
  r = jnp.arange(num_robots)
  active = r == leg_robot[leg]
  return jnp.where(active, ACTIVE, jnp.where(upcoming >= 0, STANDBY, HOLD)).astype(jnp.int32)


def retreat(robots_xy, parcel_xy, clear_radius: float):
  """(R, 2) world actions of holding robots: straight away from the parcel while nearer to it
  than ``clear_radius``, else zero."""
  away = robots_xy - parcel_xy
  d = jnp.sqrt(jnp.sum(away * away, -1, keepdims=True) + 1e-12)
  return jnp.where(d < clear_radius, away / d, 0.0)
