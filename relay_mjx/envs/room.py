"""Room Pushing: push the parcel to the target inside one room, in three lessons.

- Lesson 1 (pushing-ready): the parcel starts near ``P``; the robot stands at the push point behind
  it (along the distance-field direction), off the parcel by at most ``start.ready_gap``.
- Lesson 2 (approach): as lesson 1, but the robot starts ``start.far_min``-``start.far_max`` metres
  from the parcel centre, anywhere free in the room.
- Lesson 3 (random): parcel and robot both uniformly random in the room (parcel at least
  ``start.min_goal_dist`` from the goal, robot clear of the parcel).

The room is the room-region component holding ``P``; the goal is ``T`` or, with ``goal=k``, the
cells of handover zone k (the room leg of a relay).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

from relay_mjx.envs import geometry as geo
from relay_mjx.envs.push import PushEnv, base_config
from relay_mjx.maps import fields as F
from relay_mjx.maps import layout as L


LESSONS = {1: {}, 2: {}, 3: {}}  # the lessons differ only in their start sampler (above)


def default_config() -> ml_collections.ConfigDict:
  c = base_config()
  c.map = "room"
  c.episode_length = 250
  c.goal = -1  # -1: the target 'T'; k >= 0: handover zone k
  c.start = ml_collections.ConfigDict(dict(
      parcel_radius=0.4,  # lessons 1-2: parcel within this of 'P' (m)
      ready_gap=0.05,  # lesson 1: robot this far off the parcel at most (m)
      ready_lateral=0.04,  # lesson 1: lateral jitter of the robot about the push line (m)
      far_min=0.6,  # lesson 2: robot-parcel centre distance range (m)
      far_max=1.5,
      min_goal_dist=0.6,  # lesson 3: parcel at least this far from the goal (m)
      clear_margin=0.05,  # robot at least parcel_radius + robot_radius + this from the parcel
      max_yaw=0.785,  # parcel yaw uniform in [-max_yaw, max_yaw]
  ))
  return c


class RoomEnv(PushEnv):
  kind = "room"

  def _goal_cells(self):
    lay, cfg = self.layout, self.config
    if lay.parcel_start is None:
      raise ValueError(f"{lay.source}: the room env needs a parcel start 'P'")
    return [self.world.goal_cells(-1 if cfg.goal < 0 else int(cfg.goal))]

  def __init__(self, config, layout=None):
    super().__init__(config, layout)
    if config.lesson not in (1, 2, 3):
      raise ValueError(f"room lessons are 1, 2 and 3, not {config.lesson}")
    lay = self.layout
    room = self.room_component(lay.parcel_start)
    self.room_mask = room
    self._p0 = jnp.asarray(lay.parcel_start, jnp.float32)
    # parcel cells: clear of walls and reachable down the field
    reach = np.asarray(self.fields.dist[0]) < 0.5 * F.UNREACHABLE
    pc = L.PARCEL_CLEARANCE
    self._parcel_cells = self.cells_xy(room & reach, pc)
    near = np.linalg.norm(np.asarray(self._parcel_cells) - lay.parcel_start, axis=-1)
    self._parcel_near = self._parcel_cells[near <= config.start.parcel_radius]
    self._robot_cells = self.cells_xy(room, self.spec.robot_radius + 0.02)

  def _sample_start(self, key):
    cfg, st = self.config, self.config.start
    kp, ky, kr = jax.random.split(key, 3)
    half, rad = self.spec.parcel_half, self.spec.robot_radius
    yaw = jax.random.uniform(ky, (), minval=-st.max_yaw, maxval=st.max_yaw)
    goal_xy = self._goal_xy[0]
    clear = self.spec.parcel_radius + rad + st.clear_margin
    if cfg.lesson == 1:
      k1, k2 = jax.random.split(kr)
      gap = jax.random.uniform(k1, (), minval=0.0, maxval=st.ready_gap)
      lat = jax.random.uniform(k2, (), minval=-st.ready_lateral, maxval=st.ready_lateral)

      def ready(c):  # (n, 2) parcel candidates -> (n, 2) robot spots behind them
        u = F.direction(self.fields.dist[0], self.fields.cell, c)
        return geo.push_point(c, yaw, half, u, rad, cfg.push_gap + gap, lateral=lat)

      # Fix: the parcel used to be drawn without looking at where the robot then stands; with
      # the parcel near a wall and the field pointing away from it, the robot landed inside the
      # wall (16% of starts on the shipped room map). Now only parcel candidates whose push spot
      # is clear of walls (by the margin of `_robot_cells`) are valid.
      parcel = self.pick(kp, self._parcel_near, lambda c: F.lookup(
          self.fields.clearance, self.fields.cell, ready(c)) >= rad + 0.02)
      robot = ready(parcel[None])[0]
    elif cfg.lesson == 2:
      parcel = self.pick(kp, self._parcel_near, lambda c: jnp.ones(c.shape[0], bool))
      robot = self.pick(kr, self._robot_cells, lambda c: (
          (geo.safe_norm(c - parcel) >= jnp.maximum(st.far_min, clear))
          & (geo.safe_norm(c - parcel) <= st.far_max)), num=128)
    else:
      parcel = self.pick(kp, self._parcel_cells,
                         lambda c: geo.safe_norm(c - goal_xy) >= st.min_goal_dist)
      robot = self.pick(kr, self._robot_cells, lambda c: geo.safe_norm(c - parcel) >= clear,
                        num=64)
    return parcel, yaw, robot
