"""Corridor Helper Pushing: push the parcel from one corridor mouth to the far handover zone.

- Lesson 1: the straight 3 m corridor of ``maps/corridor.txt`` (zone 0 -> zone 1).
- Lesson 2: the long corridor of ``maps/maze.txt`` that turns twice (zone 0 -> zone 3).

The parcel starts at the start zone's centre (jittered); the robot starts behind it on the push
line, ``start.backoff_min``-``start.backoff_max`` metres off the parcel. Success is the parcel
centre inside the goal zone (its distance field below ``success_radius``).

Training starts can be spread along the corridor (``start.spread`` > 0): the parcel then starts at
a uniformly drawn point of the first ``spread`` fraction of the start-to-goal path (the descent of
the goal's distance field from the start zone), so that every batch of episodes meets the bends
of a long corridor, not only its first metres; with probability ``start.robot_anywhere`` the
robot stands off one of the candidate push points instead of behind the parcel (it must then
reposition). `for_evaluation` gives the env of the task itself: starts at the start zone.

The observation adds, to the room observation, ``num_candidates`` candidate push positions around
the parcel (relative to the robot and to the parcel, and their wall clearance): the inputs of the
affordance map, which the affordance-guided learner evaluates on them (see ``obs_layout``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

from relay_mjx.envs import geometry as geo
from relay_mjx.envs.push import PushEnv, base_config
from relay_mjx.maps import fields as F
from relay_mjx.maps.layout import ROOM, load_map

LESSONS = {1: dict(map="corridor", start_zone=0, goal_zone=1, episode_length=300),
           2: dict(map="maze", start_zone=0, goal_zone=3, episode_length=800)}


def default_config(lesson: int = 1) -> ml_collections.ConfigDict:
  if lesson not in LESSONS:
    raise ValueError(f"corridor lessons are {sorted(LESSONS)}, not {lesson}")
  c = base_config()
  c.lesson = lesson
  c.update(LESSONS[lesson])
  c.success_radius = 0.05
  # In a 6-cell corridor the default 0.2 m leaves two free cell columns whose Dijkstra lengths
  # differ round a bend, and the field's push direction flips sideways between them; with
  # 0.15 m the heuristic pusher gets through the maze corridor (lesson 2). The parcel still
  # collides with the real walls; the field only guides.
  c.field_clearance = 0.15
  # > 0: the goal is the band of room cells this far past the goal zone, not the zone (the
  # relay's handover into the room; see relay_mjx/envs/relay.py)
  c.goal_beyond = 0.0
  # True: every map gives one task per corridor leg of its relay route, zones ignored (maps of
  # a batch, issue 14)
  c.relay_legs = False
  c.num_candidates = 8  # candidate push positions evaluated by the affordance map
  # the affordance net's occupancy patch: a polar grid around the parcel, world frame
  c.aff_angles = 16  # angles (a multiple of num_candidates keeps candidates on grid rows)
  c.aff_radii = (0.25, 0.35, 0.45, 0.6)  # metres from the parcel centre
  # The geom-pair cap on short wall boxes (the scene default, see push.py) matters most here:
  # the corridor maps are long runs of wall, and the constraint solve over every potential wall
  # contact dominated the physics step (results/env_throughput_gpu_profile.json, merged walls).
  c.start = ml_collections.ConfigDict(dict(
      jitter=0.05,  # parcel start: uniform +- this about the start zone's centre (m)
      max_yaw=0.2,
      backoff_min=0.01,  # robot behind the parcel on the push line, this far off it (m)
      backoff_max=0.3,
      spread=0.0,  # training starts along this fraction of the start->goal path (0: the zone)
      robot_anywhere=0.0,  # with spread: probability the robot starts off a random candidate
  ))
  return c


class CorridorEnv(PushEnv):
  kind = "corridor"

  def _tasks(self, layout):
    """One task per map, (start_zone, goal_zone) of the config; with ``relay_legs``, one per
    corridor leg of the map's relay route (`relay_mjx.relay.route.derive_route`)."""
    if not self.config.get("relay_legs", False):
      _check_zones(self.config, layout)
      return [(int(self.config.start_zone), int(self.config.goal_zone))]
    from relay_mjx.relay.route import CORRIDOR as CORRIDOR_LEG, derive_route
    legs = [(leg.start, leg.goal) for leg in derive_route(layout).legs
            if leg.skill == CORRIDOR_LEG]
    if not legs:
      raise ValueError(f"{layout.source}: the relay route has no corridor leg")
    return legs

  def _goal_cells(self, layout, task):
    zone = layout.zone_cells(task[1])
    beyond = float(self.config.get("goal_beyond", 0.0))  # absent in older policies' configs
    if beyond <= 0.0:
      return [zone]
    return [beyond_zone(layout, zone, beyond)]

  def __init__(self, config, layout=None, layouts=None, **batch):
    st = config.start
    if not 0.0 <= st.spread <= 1.0 or not 0.0 <= st.robot_anywhere <= 1.0:
      raise ValueError(f"corridor env start.spread={st.spread} and start.robot_anywhere="
                       f"{st.robot_anywhere} must lie in [0, 1]")
    super().__init__(config, layout, layouts, **batch)  # batch: sizes, headroom
    self._start_xy = self._pool["start"][0, 0]  # map 0's (the single-map env's)
    ang = 2 * np.pi * np.arange(config.aff_angles) / config.aff_angles
    rad = np.asarray(config.aff_radii, np.float64)
    polar = np.stack([np.cos(ang)[:, None] * rad, np.sin(ang)[:, None] * rad], -1)
    self._polar = jnp.asarray(polar.reshape(-1, 2), jnp.float32)  # (A * R, 2), angle-major
    self._path = self.pool_points("path")  # (n, 2) start -> goal

  def _map_starts(self, layout, task, fields):
    start_xy = np.asarray(layout.zone_center(task[0]), np.float32)
    return dict(start=start_xy[None], path=self._start_path(layout, task, fields, start_xy))

  def _start_path(self, layout, task, fields, start_xy) -> np.ndarray:
    dist = np.asarray(fields.dist[0])
    path = F.descent_path(dist, layout, start_xy)
    d = np.asarray([dist[tuple(q)] for q in layout.xy_to_cell(path)])
    keep = path[d > self.config.success_radius + 0.3]
    if d[0] >= 0.5 * F.UNREACHABLE or not len(keep):
      raise ValueError(f"{layout.source}: no path from zone {task[0]} to zone {task[1]} at the "
                       "parcel's clearance")
    return keep

  def start_path(self, m: int = 0) -> np.ndarray:
    """(n, 2) cell centres of the descent of the goal's field from the start zone's centre
    (of map ``m``), the goal zone's cells (and the last ``success_radius`` + 0.3 m before them)
    left out: where spread training starts are drawn."""
    return np.asarray(self.pool_points("path", m), np.float64)

  def for_evaluation(self):
    """The env of the task itself: the parcel starts at the start zone (no spread)."""
    if self.config.start.spread == 0.0:
      return self
    cfg = self.config.copy_and_resolve_references()
    cfg.start.spread = 0.0
    if self.num_maps == 1:
      return type(self)(cfg, self.layout)
    return type(self)(cfg, layouts=self.layouts, sizes=self.sizes)  # the same array sizes

  def _sample_start(self, key, m=0):
    st = self.config.start
    kp, ky, kb, ks, ka, kc = jax.random.split(key, 6)
    centre = self._pool["start"][m, 0]
    if st.spread > 0.0:
      paths, n = self.pool("path", m)
      hi = (max(1, int(round(st.spread * n))) if isinstance(n, int)
            else jnp.maximum(1, jnp.round(st.spread * n).astype(jnp.int32)))
      i = jax.random.randint(ks, (), 0, hi)
      centre = paths[m, i]
    parcel = centre + jax.random.uniform(kp, (2,), minval=-st.jitter, maxval=st.jitter)
    yaw = jax.random.uniform(ky, (), minval=-st.max_yaw, maxval=st.max_yaw)
    half, rad = self.spec.parcel_half, self.spec.robot_radius
    u = self.field_dir(0, parcel, m)
    back = jax.random.uniform(kb, (8,), minval=st.backoff_min, maxval=st.backoff_max)
    behind = jax.vmap(lambda b: geo.push_point(parcel, yaw, half, u, rad, b))(back)  # (8, 2)
    if st.spread == 0.0:
      return parcel, yaw, behind[0]
    # spread starts: the first spot clear of walls among those behind the parcel and those off
    # random candidate push points (the latter first with probability robot_anywhere), else the
    # clearest of them (off the field's graph the push direction can point at a wall)
    ang = jax.random.uniform(kc, (8,), minval=0.0, maxval=2 * jnp.pi)
    off = jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)
    around = jax.vmap(lambda o, b: geo.push_point(parcel, yaw, half, o, rad, b))(-off, back)
    anywhere = jax.random.uniform(ka, ()) < st.robot_anywhere
    cand = jnp.where(anywhere, jnp.concatenate([around, behind]),
                     jnp.concatenate([behind, around]))
    clear = self.clearance_at(cand, m)
    ok = clear >= rad + 0.02
    robot = cand[jnp.where(jnp.any(ok), jnp.argmax(ok), jnp.argmax(clear))]
    return parcel, yaw, robot

  def push_ready_view(self, parcel_xy, parcel_yaw):
    """The robot at the push point behind the parcel (along the goal's field), the others
    parked: -> (flat observation, robot xy (2,), candidate push points (C, 2) in world xy, in
    the order of the observation's candidates and so of the affordance map). Pure jnp: jit and
    vmap it over parcel poses."""
    spec = self.spec
    u = self.field_dir(0, parcel_xy)
    robot = geo.push_point(parcel_xy, parcel_yaw, spec.parcel_half, u, spec.robot_radius,
                           self.config.push_gap)
    data = self.make_data(parcel_xy, parcel_yaw, self._park.at[self.active].set(robot))
    obs = self.flatten(self.observe(self.geometry(data, jnp.int32(0)), jnp.zeros(2)))
    cand = geo.candidate_push_points(parcel_xy, parcel_yaw, spec.parcel_half, spec.robot_radius,
                                     self.config.num_candidates, self.config.push_gap)
    return obs, robot, cand

  def _extra_obs(self, g, frame):
    cand = geo.candidate_push_points(g["parcel"], g["yaw"], self.spec.parcel_half,
                                     self.spec.robot_radius, self.config.num_candidates,
                                     self.config.push_gap)
    m = g["map"]
    clear = self.clearance_at(cand, m)
    # the polar patch: angle 0 along the frame's x-axis
    occ = self.occupancy_at(g["parcel"] + geo.from_frame(frame, self._polar), m)
    robot_clear = self.clearance_at(g["robot"], m)
    to = lambda v: geo.to_frame(frame, v)
    return dict(candidates=jnp.concatenate(
        [to(cand - g["robot"]), to(cand - g["parcel"]), clear[:, None]], -1),
        aff_patch=occ, robot_clear=robot_clear[None])


def beyond_zone(layout, zone: np.ndarray, depth: float) -> np.ndarray:
  """(n, 2) the room cells about ``depth`` metres beyond the zone (a band one cell wide): the
  goal of a corridor leg that hands the parcel over in the room, not in the corridor's mouth."""
  from scipy import ndimage
  mask = np.zeros(layout.walls.shape, bool)
  mask[tuple(zone.T)] = True
  d = ndimage.distance_transform_edt(~mask) * layout.cell  # metres to the nearest zone cell
  room = (layout.region == ROOM) & ~layout.walls & (layout.handover_zone < 0)
  band = room & (d >= depth) & (d < depth + layout.cell)
  if not band.any():
    raise ValueError(f"{layout.source}: no room cells {depth} m beyond the zone")
  return np.argwhere(band)


def _check_zones(config, layout):
  """Start and goal zones must be two different zones of the map (an error names them)."""
  lay = layout
  n = lay.num_zones
  bad = [f"{k}={config[k]}" for k in ("start_zone", "goal_zone") if not 0 <= config[k] < n]
  if bad:
    raise ValueError(f"{lay.source}: corridor env {', '.join(bad)}: the map has {n} handover "
                     f"zone(s){f' (0-{n - 1})' if n else ''}")
  if config.start_zone == config.goal_zone:
    raise ValueError(f"{lay.source}: corridor env start_zone == goal_zone == "
                     f"{config.start_zone}; the corridor skill pushes from one zone to another")
