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
from scipy import ndimage

from relay_mjx.envs import geometry as geo
from relay_mjx.envs.push import PushEnv, base_config
from relay_mjx.envs.world import goal_cells
from relay_mjx.maps import fields as F
from relay_mjx.maps import layout as L


START = -1  # a task's start: the parcel start 'P' (else the zone it starts at)
LESSONS = {1: {}, 2: {}, 3: {}}  # the lessons differ only in their start sampler (above)


def default_config() -> ml_collections.ConfigDict:
  c = base_config()
  c.map = "room"
  c.episode_length = 250
  c.goal = -1  # -1: the target 'T'; k >= 0: handover zone k
  # True: every map gives one task per room leg of its relay route (P -> first zone, last zone
  # -> T, ...), goal ignored: the room skill of the relay on any map (maps of a batch, issue 14)
  c.relay_legs = False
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

  def __init__(self, config, layout=None, layouts=None, **batch):
    if config.lesson not in (1, 2, 3):
      raise ValueError(f"room lessons are 1, 2 and 3, not {config.lesson}")
    super().__init__(config, layout, layouts, **batch)  # batch: sizes, headroom
    self.room_mask = self._room(self.layout, self.map_tasks[0])
    self._p0 = jnp.asarray(self.layout.parcel_start, jnp.float32)
    # map 0's pools (the single-map env's)
    self._parcel_cells = self.pool_points("parcel")
    self._parcel_near = self.pool_points("near")
    self._robot_cells = self.pool_points("robot")

  def _tasks(self, layout):
    """One task per map, (start, goal) = ('P', config.goal); with ``relay_legs``, one per room
    leg of the map's relay route (`relay_mjx.relay.route.derive_route`): the room from ``P`` to
    the first corridor's zone, the room from the last corridor's exit zone to ``T``, ..."""
    if not self.config.get("relay_legs", False):
      if layout.parcel_start is None:
        raise ValueError(f"{layout.source}: the room env needs a parcel start 'P'")
      return [(START, -1 if self.config.goal < 0 else int(self.config.goal))]
    from relay_mjx.relay.route import ROOM as ROOM_LEG, derive_route
    return [(leg.start, leg.goal) for leg in derive_route(layout).legs if leg.skill == ROOM_LEG]

  def _goal_cells(self, layout, task):
    return [goal_cells(layout, task[1])]

  @staticmethod
  def _anchor(layout, task) -> np.ndarray:
    """Where a task's parcel starts in lessons 1-2: 'P', or the centre of its start zone."""
    start, _ = task
    return layout.parcel_start if start == START else layout.zone_center(start)

  def _room(self, layout, task) -> np.ndarray:
    """(H, W) bool: the room of a task: the room holding 'P' (a leg from 'P'), else the room
    holding 'T' (a leg to 'T'), else the room cells next to the task's start zone."""
    start, goal = task
    if start == START:
      return self.room_component(layout, layout.parcel_start)
    if goal == -1:
      return self.room_component(layout, layout.target)
    return room_next_to(layout, layout.zone_cells(start))

  def _map_starts(self, layout, task, fields):
    st = self.config.start
    room = self._room(layout, task)
    # parcel cells: clear of walls and reachable down the field
    reach = np.asarray(fields.dist[0]) < 0.5 * F.UNREACHABLE
    parcel = self.cells_xy(layout, room & reach, L.PARCEL_CLEARANCE)
    near_d = np.linalg.norm(parcel - self._anchor(layout, task), axis=-1)
    near = parcel[near_d <= st.parcel_radius]
    if not len(near):  # a start zone in a corridor's mouth: the room cells nearest to it
      near = parcel[np.argsort(near_d)[:16]]
    return dict(parcel=parcel, near=near,
                robot=self.cells_xy(layout, room, self.spec.robot_radius + 0.02))

  def _sample_start(self, key, m):
    cfg, st = self.config, self.config.start
    kp, ky, kr = jax.random.split(key, 3)
    half, rad = self.spec.parcel_half, self.spec.robot_radius
    yaw = jax.random.uniform(ky, (), minval=-st.max_yaw, maxval=st.max_yaw)
    goal_xy = self._goal_xy_all[m, 0]
    clear = self.spec.parcel_radius + rad + st.clear_margin
    if cfg.lesson == 1:
      k1, k2 = jax.random.split(kr)
      gap = jax.random.uniform(k1, (), minval=0.0, maxval=st.ready_gap)
      lat = jax.random.uniform(k2, (), minval=-st.ready_lateral, maxval=st.ready_lateral)

      def ready(c):  # (n, 2) parcel candidates -> (n, 2) robot spots behind them
        u = self.field_dir(0, c, m)
        return geo.push_point(c, yaw, half, u, rad, cfg.push_gap + gap, lateral=lat)

      # Fix: the parcel used to be drawn without looking at where the robot then stands; with
      # the parcel near a wall and the field pointing away from it, the robot landed inside the
      # wall (16% of starts on the shipped room map). Now only parcel candidates whose push spot
      # is clear of walls (by the margin of the robot pool) are valid.
      parcel = self.pick(kp, "near", lambda c: self.clearance_at(ready(c), m) >= rad + 0.02, m)
      robot = ready(parcel[None])[0]
    elif cfg.lesson == 2:
      parcel = self.pick(kp, "near", lambda c: jnp.ones(c.shape[0], bool), m)
      robot = self.pick(kr, "robot", lambda c: (
          (geo.safe_norm(c - parcel) >= jnp.maximum(st.far_min, clear))
          & (geo.safe_norm(c - parcel) <= st.far_max)), m, num=128)
    else:
      parcel = self.pick(kp, "parcel", lambda c: geo.safe_norm(c - goal_xy) >= st.min_goal_dist,
                         m)
      robot = self.pick(kr, "robot", lambda c: geo.safe_norm(c - parcel) >= clear, m, num=64)
    return parcel, yaw, robot


def room_next_to(layout, cells: np.ndarray) -> np.ndarray:
  """(H, W) bool: the room (4-connected room floor) with most cells within two cells of
  ``cells`` (a handover zone at a corridor's mouth opens into it)."""
  lab, _ = ndimage.label((layout.region == L.ROOM) & ~layout.walls & (layout.handover_zone < 0))
  near = np.zeros(layout.walls.shape, bool)
  near[tuple(np.asarray(cells).T)] = True
  near = ndimage.binary_dilation(near, iterations=2)
  ids, counts = np.unique(lab[near & (lab > 0)], return_counts=True)
  if not len(ids):
    raise ValueError(f"{layout.source}: no room next to the cells {np.asarray(cells)[0]}...")
  return lab == ids[np.argmax(counts)]
