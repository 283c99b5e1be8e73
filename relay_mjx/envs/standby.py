"""Standby: wait near a handover zone, out of the way, while another robot brings the parcel.

Two robots and the parcel in one scene. Robot 0, the pusher, runs the heuristic pusher (part of
the env's dynamics). Robot 1, the standby robot, is driven by the action. Each episode is one of
the config's ``tasks``, drawn uniformly; a task ``(start, wait, next)`` is

- ``start``: where the pusher starts the parcel: a zone index, or -1 for ``P``;
- ``wait``: the zone it pushes the parcel to, where the standby robot takes over;
- ``next``: the goal of the standby robot's own leg after the handover (-1 ``T``, else a zone).

The standby robot starts anywhere in the room it will wait in: the room beyond ``wait`` when the
parcel comes through a corridor (a zone ``start``), the room of ``P`` when the parcel crosses
that room to a corridor's entry (``start`` -1). It must reach, and hold, a spot that is

- near the zone: its distance to the zone along free space (the zone's distance field at the
  robot's clearance) at most ``radius``;
- off the parcel's coming path: farther than ``path_margin`` from every point of the route still
  ahead of the parcel (the rest of its push to the zone, then the next leg, from the zone down
  the field of ``next``, which the standby robot will push after the handover);
- clear of the pusher (``active_margin``) and of walls.

The relay uses the skill in both places: at a corridor's exit (the room beyond it) and at its
entry (beside the mouth, while the parcel crosses the room). The config ``standby`` trains on
both; `default_config` holds only the first. With ``relay_legs`` the tasks are those of the
map's relay route instead (`relay_tasks`: every boundary between two legs), and with ``maps`` the env
runs on a batch of maps like the room and corridor envs: each (map, task) is one entry, drawn at
every reset (config ``standby_gen``).

The episode ends when the parcel reaches the wait zone (the handover); it is a success if the
standby robot is in such a spot at that moment. The reward pays for closing in on the zone and
for being ready, and charges for distance beyond ``radius``, for standing on the path, near the
pusher, for collisions and for jerky motion (``reward.scales``).
"""

from __future__ import annotations

import types

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

from relay_mjx.agents.heuristic import make_heuristic
from relay_mjx.envs import geometry as geo
from relay_mjx.envs.base import State
from relay_mjx.envs.push import PushEnv, base_config
from relay_mjx.envs.world import goal_cells
from relay_mjx.envs.world import zone_field as world_zone_field
from relay_mjx.maps import fields as F
from relay_mjx.maps.layout import ROOM, Layout
from relay_mjx.sim.scene import step_physics_guarded

LESSONS = {1: {}}


def default_config() -> ml_collections.ConfigDict:
  c = base_config()
  c.map = "corridor"
  c.episode_length = 400
  c.success_radius = 0.05  # the parcel inside the wait zone: the handover
  c.field_clearance = 0.15  # the corridor pusher's (see corridor.py)
  c.scene.num_robots = 2
  # (start, wait, next): the pusher brings the parcel from zone `start` (-1: 'P') to zone
  # `wait`, where the standby robot takes over for its leg to `next` (-1: 'T', else a zone)
  c.tasks = ((0, 1, -1),)
  # instead of `tasks`: every boundary between two legs of each map's relay route
  # (`relay_tasks`), for training across maps (`maps`)
  c.relay_legs = False
  c.radius = 0.8  # metres (along free space) from the zone within which the robot is near it
  c.path_margin = 0.45  # metres from the route ahead of the parcel that count as in the way
  c.active_margin = 0.15  # gap to the pusher (beyond touching) that counts as in its way
  c.start = ml_collections.ConfigDict(dict(
      jitter=0.05, max_yaw=0.2, backoff_min=0.01, backoff_max=0.3))
  c.reward = ml_collections.ConfigDict(dict(
      scales=ml_collections.ConfigDict(dict(
          approach=2.0,  # per metre the robot closes in on the zone (its field)
          proximity=-1.0,  # per step, times metres beyond `radius`
          interference=-1.0,  # per step within `path_margin` of the route ahead
          near_active=-1.0,  # per step within `active_margin` of the pusher
          collision=-0.5,  # per step touching a wall, the pusher or the parcel
          smooth=-0.05,  # times |a_t - a_{t-1}|^2
          ready=0.1,  # per step in a good spot
          success=10.0,  # once, at the handover, if in a good spot
      )),
      progress_clip=0.2,
  ))
  return c


def check_tasks(layout: Layout, tasks) -> list[tuple[int, int, int]]:
  """``tasks`` as (start, wait, next) int triples, each checked against ``layout``'s zones."""
  tasks = [tuple(int(v) for v in t) for t in tasks]
  if not tasks:
    raise ValueError("standby env tasks=(): needs at least one (start, wait, next) task")
  n = layout.num_zones
  for t in tasks:
    if len(t) != 3:
      raise ValueError(f"standby env task {t}: needs (start, wait, next)")
    start, wait, nxt = t
    bad = [f"{k}={v}" for k, v in (("start", start), ("wait", wait), ("next", nxt))
           if not (-1 if k != "wait" else 0) <= v < n]
    if bad or start == wait or nxt == wait:
      raise ValueError(f"{layout.source}: standby task {t}: {', '.join(bad) or 'start, wait and next'}"
                       f" must be different handover zones of the map's {n} (start, next: "
                       f"-1 for P, T)")
    if (start < 0 and layout.parcel_start is None) or (nxt < 0 and layout.target is None):
      raise ValueError(f"{layout.source}: standby task {t} needs the map's 'P' and 'T'")
  return tasks


def relay_tasks(layout: Layout) -> list[tuple[int, int, int]]:
  """The standby tasks of a map's relay route (`relay_mjx.relay.route.derive_route`): at every
  boundary between two legs, (the first leg's start, the second leg's start zone, its goal): the
  parcel comes down the first leg while the second leg's robot waits at the zone. Every
  boundary, not only those where this map's robots change hands: which ones do depends on where
  the robots stand (on the generated maps the room robot pushes on through its corridor, on the
  shipped maps another robot waits at the corridor's entry), and the skill must serve both."""
  from relay_mjx.relay.route import derive_route
  legs = derive_route(layout).legs
  return [(int(a.start), int(b.start), int(b.goal)) for a, b in zip(legs, legs[1:])]


class StandbyEnv(PushEnv):
  kind = "standby"
  active = 1  # the standby robot; robot 0 pushes
  MAP_ARRAYS = PushEnv.MAP_ARRAYS + ("_zone_xy", "_zone_field", "_start_xy", "_route",
                                     "_robot_cells")

  def _tasks(self, layout):
    """One entry per standby task of the map: the config's ``tasks``, or with ``relay_legs``
    its relay's (`relay_tasks`)."""
    if self.config.get("relay_legs", False):
      return relay_tasks(layout)
    return check_tasks(layout, self.config.tasks)

  def _goal_cells(self, layout, task):
    _, wait, nxt = task  # the wait zone (the pusher's goal), then the next leg's goal
    return [goal_cells(layout, wait), goal_cells(layout, nxt)]

  def _wait_room(self, layout, task, leg1, leg2) -> np.ndarray:
    """(H, W) bool: the room the standby robot waits (and starts) in. The parcel comes from
    'P' across its room, or from a zone: through a corridor (start and wait are its mouths:
    the robot waits in the room beyond, where the next leg goes) or across a room between two
    corridors (the robot waits in that room, beside the next corridor's mouth)."""
    from relay_mjx.relay.route import zone_corridors
    start, wait, _ = task
    if start < 0:
      return self.room_component(layout, layout.parcel_start)
    piece_of = zone_corridors(layout)
    path = leg2 if piece_of.get(start, -1) == piece_of.get(wait, -2) else leg1[::-1]
    for xy in path:  # the first room cell along it, from the zone on
      r, c = layout.xy_to_cell(xy)
      if layout.region[r, c] == ROOM and not layout.walls[r, c]:
        return self.room_component(layout, xy)
    raise ValueError(f"{layout.source}: standby task {task}: no room beside zone {wait}")

  def __init__(self, config, layout=None, layouts=None, **batch):
    if config.get("residual", ""):
      raise ValueError("the standby env has no residual: env.residual is for the pushing "
                       "skills (room, corridor)")
    super().__init__(config, layout, layouts, **batch)  # batch: sizes, headroom
    if self.spec.num_robots < 2:
      raise ValueError("standby env needs scene.num_robots >= 2 (a pusher and a waiting robot)")
    for k in ("radius", "path_margin", "active_margin"):
      if not config[k] > 0:
        raise ValueError(f"standby env {k}={config[k]} must be > 0")
    rad = self.spec.robot_radius
    zone_xy, zone_field, start_xy, routes, cells = [], [], [], [], []
    for t, (lay, task) in enumerate(zip(self.map_layouts, self.map_tasks)):
      start, wait, _ = task
      dist = np.asarray(self.bank.dist[t])  # (2, H, W): to the wait zone, to the next goal
      zone_xy.append(lay.cell_center(lay.zone_cells(wait)).mean(0))
      zone_field.append(self.world.zone_field(wait, config.field_slope) if self.one_map else
                        world_zone_field(lay, self.spec, wait, config.field_slope))
      p0 = lay.parcel_start if start < 0 else lay.zone_center(start)
      start_xy.append(p0)
      leg1 = F.descent_path(dist[0], lay, np.asarray(p0, np.float32))
      leg2 = F.descent_path(dist[1], lay, np.asarray(zone_xy[-1], np.float32))
      routes.append(np.concatenate([leg1, leg2]))
      # where the standby robot starts: the room it waits in (see the module docstring)
      cells.append(self.cells_xy(lay, self._wait_room(lay, task, leg1, leg2), rad + 0.02))
    n_max = lambda xs, key: (max(map(len, xs)) if self.one_map else
                             self.fit(key, max(map(len, xs))))
    # routes repeat their last point; cell lists repeat themselves (uniform draws stay uniform
    # up to one cell)
    n_route, n_cells = n_max(routes, "route"), n_max(cells, "wait_cells")
    pad = lambda xs: np.stack([np.concatenate([x, np.repeat(x[-1:], n_route - len(x), 0)])
                               for x in xs])
    cycle = lambda xs: np.stack([np.resize(x, (n_cells, 2)) for x in xs])
    self._zone_xy = jnp.asarray(np.stack(zone_xy), jnp.float32)  # (K, 2)
    self._zone_field = jnp.asarray(np.stack(zone_field))  # (K, H, W)
    self._start_xy = jnp.asarray(np.stack(start_xy), jnp.float32)  # (K, 2)
    self._route = jnp.asarray(pad(routes), jnp.float32)  # (K, n, 2): repeats its last point
    self._robot_cells = jnp.asarray(cycle(cells), jnp.float32)  # (K, m, 2)
    self._pusher = make_heuristic(types.SimpleNamespace(
        unwrapped=types.SimpleNamespace(obs_layout=PushEnv.obs_layout.fget(self),
                                        spec=self.spec)))

  # ---- the standby robot's view of the state ----
  def standby_geometry(self, data, task=0) -> dict[str, jax.Array]:
    """The standby robot's geometry in entry ``task`` (its map and task)."""
    return standby_view(self, data, self.active, 0, self._zone_field[task], self._route[task],
                        goal=0, m=task)

  def observe_standby(self, g, prev_action, task=0) -> dict[str, jax.Array]:
    return standby_blocks(self, g, self._zone_xy[task], prev_action)

  @property
  def obs_layout(self) -> dict[str, slice]:
    """The standby robot's observation blocks (the pusher's are `PushEnv.obs_layout`)."""
    return self.layout_of(lambda: self.observe_standby(self.standby_geometry(self._data0),
                                                       jnp.zeros(2)))

  # ---- the API ----
  def _sample_start(self, key, task=None):
    st = self.config.start
    kt, kp, ky, kb, kr = jax.random.split(key, 5)
    if task is None:
      task = jax.random.randint(kt, (), 0, self.num_maps)  # an entry: (map, task)
    task = jnp.asarray(task, jnp.int32)
    parcel = self._start_xy[task] + jax.random.uniform(kp, (2,), minval=-st.jitter,
                                                       maxval=st.jitter)
    yaw = jax.random.uniform(ky, (), minval=-st.max_yaw, maxval=st.max_yaw)
    u = self.field_dir(0, parcel, task)
    back = jax.random.uniform(kb, (), minval=st.backoff_min, maxval=st.backoff_max)
    pusher = geo.push_point(parcel, yaw, self.spec.parcel_half, u, self.spec.robot_radius, back)
    # the waiting robot: clear of the parcel and the pusher where it starts
    clear = self.spec.parcel_half * 1.5 + 3 * self.spec.robot_radius
    waiter = self.pick(kr, None, lambda c: (geo.safe_norm(c - parcel) > clear)
                       & (geo.safe_norm(c - pusher) > clear), cells=self._robot_cells[task])
    return task, parcel, yaw, pusher, waiter

  def reset(self, key: jax.Array, m=None) -> State:
    """A fresh episode of a task drawn from ``key`` (or of entry ``m``: its map and task)."""
    task, parcel, yaw, pusher, waiter = self._sample_start(key, m)
    robots = self._park_all[task].at[0].set(pusher).at[self.active].set(waiter)
    data = self.make_data(parcel, yaw, robots)
    g = self.standby_geometry(data, task)
    zero2 = jnp.zeros(2, jnp.float32)
    obs = self.flatten(self.observe_standby(g, zero2, task))
    zero = jnp.float32(0.0)
    metrics = {f"reward/{k}": zero for k in self.config.reward.scales}
    metrics.update(success=zero, nonfinite=zero, ready=zero, in_way=zero,
                   dist_to_goal=g["zone_dist"])
    info = dict(prev_action=zero2, pusher_prev=zero2, prev_zone_dist=g["zone_dist"],
                task=task.astype(jnp.int32))
    if self.num_maps > 1:
      info["map"] = task  # the entry, as the other envs report it (per-map evaluation)
    return State(data=data, obs=obs, reward=zero, done=zero, metrics=metrics, info=info)

  def step(self, state: State, action: jax.Array) -> State:
    cfg = self.config
    a = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
    task = state.info["task"]
    g0 = self.geometry(state.data, 0, robot=0, m=task)
    a0 = self._pusher(self.flatten(PushEnv.observe(self, g0, state.info["pusher_prev"])))
    a0 = jnp.clip(a0, -1.0, 1.0)
    vmax = self.spec.max_speed
    ctrl = jnp.zeros(self.scene.mj_model.nu, jnp.float32)
    ctrl = ctrl.at[0:2].set(a0 * vmax).at[2 * self.active:2 * self.active + 2].set(a * vmax)
    data, finite = step_physics_guarded(self.physics_model(task), state.data, ctrl,
                                        self._substeps, self.scene.warp_data)
    g = self.standby_geometry(data, task)
    handover = g["dist"] <= cfg.success_radius
    success = handover & g["ready"]
    clip = cfg.reward.progress_clip
    terms = dict(
        approach=jnp.clip(state.info["prev_zone_dist"] - g["zone_dist"], -clip, clip),
        proximity=jnp.maximum(g["zone_dist"] - cfg.radius, 0.0),
        interference=g["in_way"].astype(jnp.float32),
        near_active=g["near_active"].astype(jnp.float32),
        collision=g["collision"].astype(jnp.float32),
        smooth=jnp.sum(jnp.square(a - state.info["prev_action"])),
        ready=g["ready"].astype(jnp.float32),
        success=success.astype(jnp.float32),
    )
    scales = cfg.reward.scales
    reward = jnp.where(finite, sum(terms[k] * scales[k] for k in scales), 0.0)
    done = (handover | ~finite).astype(jnp.float32)
    obs = self.flatten(self.observe_standby(g, a, task))
    metrics = {f"reward/{k}": v for k, v in terms.items()}
    metrics.update(success=success.astype(jnp.float32), nonfinite=(~finite).astype(jnp.float32),
                   ready=terms["ready"], in_way=terms["interference"],
                   dist_to_goal=g["zone_dist"])
    info = dict(state.info, prev_action=a, pusher_prev=a0, prev_zone_dist=g["zone_dist"])
    return state.replace(data=data, obs=obs, reward=reward, done=done, metrics=metrics, info=info)


def standby_view(env: PushEnv, data, robot, pusher, zone_field: jax.Array,
                 route: jax.Array, limits=None, goal=0, m=0) -> dict[str, jax.Array]:
  """Robot ``robot``'s standby geometry in ``env``'s scene (``env.config`` holds ``radius``,
  ``path_margin``, ``active_margin``, unless ``limits`` gives them): its distance to the zone along free space (``zone_field``,
  at the robot's clearance), the nearest point of ``route`` (n, 2) still ahead of the parcel,
  the pusher ``pusher`` (an index, traced or not), and readiness. The parcel's field is
  ``env``'s field ``goal`` of map entry ``m`` (the pusher's goal: the zone). The relay calls
  this too."""
  g = env.geometry(data, jnp.asarray(goal, jnp.int32), robot=robot, m=m)
  cfg = limits if limits is not None else env.config
  rad, tol = env.spec.robot_radius, env.config.contact_tol
  r = g["robot"]
  dz = F.lookup(zone_field, env.bank.cell, r)
  zdir = F.direction(zone_field, env.bank.cell, r)
  # the route still ahead of the parcel: from the route point nearest to it on
  i_p = jnp.argmin(geo.safe_norm(route - g["parcel"]))
  ahead = jnp.arange(route.shape[0]) >= i_p
  d_route = jnp.where(ahead, geo.safe_norm(route - r), jnp.inf)
  j = jnp.argmin(d_route)
  nxt = route[jnp.minimum(j + 1, route.shape[0] - 1)]
  pusher_xy = g["robots"][pusher]
  d_active = geo.safe_norm(pusher_xy - r)
  # touching the parcel counts as a collision too (the standby robot must not push it)
  collision = g["collision"] | (g["gap"] <= tol)
  in_way = d_route[j] < cfg.path_margin
  near_active = d_active < 2 * rad + cfg.active_margin
  g.update(zone_dist=dz, zone_dir=zdir, route_point=route[j], route_dist=d_route[j],
           route_dir=geo.safe_unit(nxt - route[j]), pusher=pusher_xy, pusher_dist=d_active,
           collision=collision, in_way=in_way, near_active=near_active,
           ready=(dz <= cfg.radius) & ~in_way & ~near_active & ~collision)
  return g


def standby_blocks(env: PushEnv, g, zone_xy, prev_action) -> dict[str, jax.Array]:
  """The standby skill's observation blocks from `standby_view`'s geometry."""
  vmax = env.spec.max_speed
  occ = env.occupancy_at(g["robot"] + env._patch, g["map"])
  return dict(
      robot_vel=g["robot_vel"] / vmax,
      prev_action=prev_action,
      zone_dir=g["zone_dir"],
      zone_dist=jnp.minimum(g["zone_dist"], 10.0)[None],
      zone_rel=zone_xy - g["robot"],
      parcel_rel=g["parcel"] - g["robot"],
      parcel_vel=g["parcel_vel"] / vmax,
      parcel_to_zone=jnp.minimum(g["dist"], 10.0)[None],
      pusher_rel=g["pusher"] - g["robot"],
      route_rel=g["route_point"] - g["robot"],
      route_dir=g["route_dir"],
      occupancy=occ,
  )
