"""The relay coordinator's rules: pure jnp functions of (current leg, the legs' robots).

Every step and per robot: the robot of the current leg is ACTIVE (it pushes with the leg's skill);
a robot with a leg still ahead is on STANDBY at that leg's start zone; any other robot HOLDs
still, or backs off the parcel while within ``clear_radius`` of it (`retreat`: a robot that has
just handed the parcel over stands where the next pusher needs to be). A robot that serves two legs in a row stays ACTIVE across them. The parcel changes legs when
it reaches the current leg's goal and the next leg's robot is in place (`RelayEnv.step`). Some
robot is always ACTIVE while the parcel is undelivered, so the robots are never all idle.

A parcel at a zone waits for its next robot at most ``patience`` steps (`handover`): a standby
robot that cannot get in place (blocked, or its waiting spot unreachable) would otherwise hold
the parcel there to the end of the episode while every other robot stands still. Past the
patience the next robot takes the parcel over from wherever it is; its pushing skill brings it
behind the parcel.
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


def handover(at_goal, last_leg, in_place, waited, patience: int):
  """The parcel at the current leg's goal: -> (hand, waiting, forced), () bools.

  ``hand``: the next leg starts now: its robot is ``in_place`` (or the same robot), or the
  parcel has waited ``patience`` steps for it (``forced``; ``patience`` 0: it waits for ever).
  ``waiting``: the parcel waits at the zone this step (its pusher holds still). ``waited``:
  steps the parcel has waited at this zone so far. Never both at the last leg's goal (the
  parcel is delivered there)."""
  due = at_goal & ~last_leg
  forced = due & ~in_place & (patience > 0) & (waited >= patience)
  hand = due & (in_place | forced)
  return hand, due & ~hand, forced
