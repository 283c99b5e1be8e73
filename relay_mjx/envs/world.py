"""One world per map: its layout, one MJX scene with every robot of the map, its distance fields.

Every env is a thin layer on a `World`: the room, corridor and standby envs, and the relay, which
runs all of them at once on one shared physics state. A world holds what depends on the map and
the scene's physical constants alone:

- ``scene``: the MJX model with ``spec.num_robots`` robots (robot i starts at the map's digit i,
  or at a parking spot of `parking_spots` if the map has none for it), and ``data0``, its zero
  state;
- distance fields by goal, built on first use and cached: ``fields(goals, clearance, slope)``
  for a skill's goals at the parcel's clearance (`goal_cells` names the goals: ``-1`` the
  target ``T``, ``k >= 0`` handover zone k), and ``zone_field(k)``, zone k at the robot's
  clearance (where a standby robot waits);
- ``make_data``: a physics state from the parcel's and the robots' poses.

The skills' geometry, observation, reward and success are functions of (world, physics data,
robot index, goal): `relay_mjx.envs.push.PushEnv.geometry` takes the robot's index, and the
standby view takes the waiting robot's and the pusher's. An env built on a world uses its scene
and fields; `World.of(layout, spec)` returns the one world of a map and scene (built once per
process), so the relay's legs and the envs a user builds on one map share one scene and one set
of fields.
"""

from __future__ import annotations

import collections
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from relay_mjx.envs.base import strong_types
from relay_mjx.maps import fields as F
from relay_mjx.maps.layout import Layout
from relay_mjx.sim.scene import SceneSpec, WarpState, build_scene
from mujoco import mjx

TARGET = -1  # the goal index of the map's target 'T'
ZONE_CLEARANCE_PAD = 0.01  # a zone's robot-clearance field keeps the robot this far off walls


def parking_spots(layout: Layout, spec: SceneSpec) -> np.ndarray:
  """(R, 2) where each robot starts when no env places it: its digit in the map, else a far
  corner of free space (apart from the others)."""
  spots = []
  for i in range(spec.num_robots):
    if i in layout.robot_starts:
      spots.append(layout.robot_starts[i])
    else:
      free = np.argwhere(layout.clearance() >= spec.robot_radius + 0.02)
      spots.append(layout.cell_center(free[(i * 7919) % len(free)]))
  return np.asarray(spots).reshape(spec.num_robots, 2)


def goal_cells(lay: Layout, goal: int) -> np.ndarray:
  """(n, 2) the cells of goal ``goal`` of map ``lay``: `TARGET` (-1) the target 'T', k >= 0
  handover zone k."""
  if goal == TARGET:
    if lay.target is None:
      raise ValueError(f"{lay.source}: no target 'T' (set goal=<zone> to push to a zone)")
    return lay.xy_to_cell(lay.target)[None]
  if not 0 <= goal < lay.num_zones:
    raise ValueError(f"{lay.source}: no handover zone {goal} (the map has {lay.num_zones})")
  return lay.zone_cells(goal)


def zone_field(lay: Layout, spec: SceneSpec, zone: int, slope: float) -> np.ndarray:
  """(H, W) distance to zone ``zone`` of map ``lay`` at the robot's clearance: where a robot can
  wait."""
  return F.distance_field(lay, goal_cells(lay, zone), spec.robot_radius + ZONE_CLEARANCE_PAD,
                          slope)


def _warp_state0(scene) -> WarpState:
  d = scene.warp_data
  return WarpState(qpos=jnp.asarray(d.qpos), qvel=jnp.zeros_like(d.qvel),
                   qacc_warmstart=jnp.zeros_like(d.qacc_warmstart), time=jnp.zeros_like(d.time))


class World:
  """A map and one MJX scene with every robot of it (see the module docstring)."""

  _cache: "collections.OrderedDict[tuple, World]" = collections.OrderedDict()
  CACHE_SIZE = 16  # worlds kept by `of` (a map generator's stream would grow it without bound)

  def __init__(self, layout: Layout, spec: SceneSpec, walls: np.ndarray | None = None):
    """``walls``: the scene's wall boxes (default: the layout's; a map batch passes a pool)."""
    self.layout, self.spec = layout, spec
    self.scene = build_scene(layout, spec, walls)
    # the state at rest: an mjx.Data (MJX-JAX), or the WarpState that MJX-Warp carries
    self.data0 = strong_types(mjx.make_data(self.scene.mjx_model) if spec.impl == "jax" else
                              _warp_state0(self.scene))
    self.park = jnp.asarray(parking_spots(layout, spec), jnp.float32)
    self._fields: dict[tuple, F.MapFields] = {}
    self._zone_fields: dict[tuple, jax.Array] = {}

  @classmethod
  def of(cls, layout: Layout, spec: SceneSpec) -> "World":
    """The world of this map (by content: the same text gives the same world) and scene."""
    key = (layout.chars.shape, layout.chars.tobytes(), float(layout.cell), spec)
    if key in cls._cache:
      cls._cache.move_to_end(key)
      return cls._cache[key]
    world = cls._cache[key] = cls(layout, spec)
    while len(cls._cache) > cls.CACHE_SIZE:
      cls._cache.popitem(last=False)
    return world

  @property
  def num_robots(self) -> int:
    return self.spec.num_robots

  def goal_cells(self, goal: int) -> np.ndarray:
    """(n, 2) the cells of goal ``goal``: `TARGET` (-1) the target 'T', k >= 0 zone k."""
    return goal_cells(self.layout, goal)

  def fields(self, goals: Sequence[np.ndarray], clearance: float, slope: float) -> F.MapFields:
    """The distance fields to each of ``goals`` (arrays of goal cells, e.g. from `goal_cells`)
    at ``clearance``, with the map's clearance and occupancy grids; cached by value."""
    goals = [np.asarray(g, np.int64).reshape(-1, 2) for g in goals]
    key = (tuple(g.tobytes() for g in goals), float(clearance), float(slope))
    if key not in self._fields:
      self._fields[key] = F.make_fields(self.layout, goals, clearance, slope)
    return self._fields[key]

  def zone_field(self, zone: int, slope: float) -> jax.Array:
    """(H, W) distance to zone ``zone`` at the robot's clearance (`zone_field`), cached."""
    key = (int(zone), float(slope))
    if key not in self._zone_fields:
      self._zone_fields[key] = jnp.asarray(zone_field(self.layout, self.spec, zone, slope))
    return self._zone_fields[key]

  def make_data(self, parcel_xy, parcel_yaw, robots_xy) -> mjx.Data:
    """A physics state: the parcel at (xy, yaw), robot i at ``robots_xy[i]``, at rest."""
    sc, d0 = self.scene, self.data0
    qpos = jnp.zeros(sc.nq, jnp.float32)
    qpos = qpos.at[sc.parcel_qpos].set(jnp.concatenate([parcel_xy, parcel_yaw[None]]))
    qpos = qpos.at[sc.robot_qpos.reshape(-1)].set(robots_xy.reshape(-1))
    if isinstance(d0, WarpState):
      return d0.replace(qpos=qpos)
    return d0.replace(qpos=qpos, qvel=jnp.zeros_like(d0.qvel), ctrl=jnp.zeros_like(d0.ctrl))
