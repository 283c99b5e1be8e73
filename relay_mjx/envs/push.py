"""The shared machinery of the pushing envs: geometry, reward terms, observation.

`PushEnv` is the base of the room, corridor and standby envs, each a thin layer on the map's
`World` (relay_mjx.envs.world: the scene with ``num_robots`` robots, the distance fields). Robot
``active`` is driven by the action; the others hold still (velocity actuators at zero).
Subclasses choose the goal cells, the start sampler (`_sample_start`), success, and extra
observation blocks. `geometry(data, goal, robot)` is the pushing geometry of any robot of the
scene, so the relay (relay_mjx.envs.relay) reads every robot's observation from one shared state.
"""

from __future__ import annotations

import contextlib
from typing import Sequence

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from scipy import ndimage

from relay_mjx.envs import geometry as geo
from relay_mjx.envs.base import Env, State
from relay_mjx.envs.world import World, parking_spots
from relay_mjx.maps.boxes import wall_boxes
from relay_mjx.maps import fields as F
from relay_mjx.maps.layout import ROOM, Layout, load_map
from relay_mjx.sim.scene import SceneSpec, padded_walls, step_physics_guarded, wall_geoms
from mujoco import mjx


def grow(n: int, step: int = 16, spare: float = 0.1) -> int:
  """``n`` with ``spare`` room on top, rounded up to a multiple of ``step``: the size a stream
  of map batches pads an array to, so that later batches of similar maps fit it too."""
  return int(-(-int(np.ceil(n * (1.0 + spare))) // step) * step)


def base_config() -> ml_collections.ConfigDict:
  """Defaults shared by every pushing env; each field's comment says what it is."""
  return ml_collections.ConfigDict(dict(
      map="room",  # shipped map name or path of a map file
      # a batch of maps instead of `map` (relay_mjx.maps.sets.load_maps): "gen:FIRST-LAST"
      # (generated seeds), a folder of maps, or "a,b,..."; each reset draws one of them
      maps="",
      lesson=1,
      ctrl_dt=0.1,  # seconds per env step (action repeat = ctrl_dt / scene.timestep)
      episode_length=250,  # env steps before truncation (applied by the training wrapper)
      field_clearance=0.2,  # walls are inflated by this much for the parcel's distance field (m)
      field_slope=2.0,  # ramp of the field off the free graph (see maps.fields)
      success_radius=0.15,  # parcel centre within this of the goal (m)
      contact_tol=0.01,  # robot-parcel gap under which they are in contact (m)
      push_gap=0.01,  # the push point's disc sits this far off the parcel (m)
      effective_cos=0.5,  # contact counts as a push when its normal is within 60 deg of -u
      patch_size=9,  # local occupancy patch around the robot: patch_size x patch_size samples
      patch_spacing=0.1,  # metres between patch samples
      # the frame of the observation and the action: "world", or "field" (x along the distance
      # field's direction at the parcel, as observed at the last step): with "field" every push
      # down a corridor looks alike whichever way the corridor runs
      obs_frame="world",
      # residual policy learning: "heuristic" drives the robot with the heuristic pusher's
      # action (relay_mjx.agents.heuristic, from the same observation) plus residual_scale
      # times the policy's action, clipped to [-1, 1]: a policy at zero is the heuristic,
      # whatever the map; "heuristic_walls": the same on the pusher that slides along walls
      # (any name of heuristic.PUSHERS without noise); "" (default): the policy's action alone
      residual="",
      residual_scale=0.5,
      scene=ml_collections.ConfigDict(dict(
          num_robots=1, robot_radius=0.08, robot_mass=3.0, robot_kv=60.0, max_speed=0.5,
          parcel_half=0.15, parcel_mass=2.0, parcel_damping=4.0, parcel_frictionloss=3.0,
          parcel_yaw_damping=0.2, parcel_yaw_frictionloss=0.3, height=0.1, timestep=0.02,
          solver_iterations=4, ls_iterations=6,
          # MJX keeps only the nearest N geom pairs per collision type (-1: all; N is per
          # robot), ranked by bounding-sphere distance. A long merged wall box has a huge
          # bounding sphere (with N=4 on merged walls the room's obstacles stopped colliding:
          # heuristic success fell from 0.9 to 0.67), so the cap goes with walls split into
          # boxes of at most 6 cells. Together they cut the constraint solve's contact slots
          # (room: 31 -> 20 contacts, 127 -> 83 rows, results/env_throughput_cpu_profile_room
          # *.json) and drop no wall contact
          # (tests/test_envs.py::test_geom_pair_cap_keeps_every_wall_contact). The published
          # room policies succeed exactly as often on merged uncapped walls as in this scene,
          # whichever of the two they were trained in (results/scene_transfer.json).
          max_geom_pairs=4, wall_max_cells=6,
          # the MJX implementation: "jax" (MJX-JAX) or "warp" (MJX-Warp, NVIDIA GPUs and CPU;
          # needs warp-lang: pip install -e '.[warp]'). Warp sizes its contact buffer for a
          # whole batch: naconmax contacts over all envs (0: contacts_per_env(spec) x
          # warp_batch, warp_batch 0: 16,384 envs) and njmax constraint rows per env (0:
          # derived from the scene); relay_mjx.sim.scene says how
          impl="jax", warp_batch=0, naconmax=0, njmax=0)),
      reward=ml_collections.ConfigDict(dict(
          scales=ml_collections.ConfigDict(dict(
              progress=10.0,  # per metre the parcel moves down the distance field
              reach=1.0,  # per metre the robot closes in on the push point
              contact=0.1,  # per step in effective contact (pushing side)
              collision=-0.5,  # per step the robot touches a wall or another robot
              smooth=-0.05,  # times |a_t - a_{t-1}|^2
              success=10.0,  # once, when the parcel reaches the goal
          )),
          progress_clip=0.2,  # |progress| per step is clipped (m): guards against field ramps
          # None: the contact bonus is paid on every step in effective contact. A number (m):
          # only on steps whose progress exceeds it, so that holding the parcel still (against
          # a wall, say) earns nothing. At discount 0.99 an ungated bonus of 0.1 a step is
          # worth 10 to a policy that never finishes, as much as the success bonus, and some
          # seeds of room_l1 settle there (results/reward_terms_room_l1_cpu_profile_seeds.json)
          contact_min_progress=None,
      )),
  ))


class PushEnv(Env):
  """One parcel, ``scene.num_robots`` robots, robot ``active`` driven by a 2-D velocity action."""

  kind = "push"
  active = 0

  # the arrays of a batch of maps (see `params`): what jitted functions take as an argument
  MAP_ARRAYS = ("bank", "_goal_xy_all", "_park_all", "_pool", "_pool_n", "_walls")

  def __init__(self, config: ml_collections.ConfigDict, layout: Layout | None = None,
               layouts: Sequence[Layout] | None = None, sizes: dict | None = None,
               headroom: bool = False):
    """One map (``layout``, default ``config.map``) or a batch of maps (``layouts``, see
    `relay_mjx.maps.sets`): every array that depends on the map has a leading map axis, walls
    are a pool of boxes set into the physics model per env, and the env state holds each env's
    map index (``info['map']``), drawn at every reset. A batch of one map is the single-map env.

    A batch of maps pads its arrays to the largest map of the batch, or to at least ``sizes``
    (`sizes` of another batch: maps that fit it take its compiled steps, see `load`); with
    ``headroom`` a size beyond that is rounded up with room to spare (`grow`), so that the next
    batches of a stream of maps fit it too."""
    self.config = config
    self._min_sizes, self._headroom = dict(sizes or {}), bool(headroom)
    self.sizes: dict[str, int] = {}  # the padded sizes of a batch's arrays (see `fit`)
    if layouts is None:
      layouts = [layout if layout is not None else load_map(config.map)]
    elif layout is not None:
      raise ValueError("give one map (layout) or a batch of maps (layouts), not both")
    layouts = list(layouts)
    if not layouts:
      raise ValueError("a batch of maps needs at least one map")
    cells = sorted({float(l.cell) for l in layouts})
    if len(cells) > 1:
      raise ValueError(f"the maps of one batch must share their cell size, got {cells} m")
    spec = SceneSpec(**config.scene.to_dict())
    self._substeps = int(round(config.ctrl_dt / spec.timestep))
    if self._substeps < 1 or abs(self._substeps * spec.timestep - config.ctrl_dt) > 1e-9:
      raise ValueError(f"ctrl_dt={config.ctrl_dt} is not a multiple of the physics timestep "
                       f"{spec.timestep}")
    if len(layouts) == 1:  # one map: its own grid
      h, w = layouts[0].shape
    else:
      h, w = (self.fit(k, max(l.shape[i] for l in layouts)) for i, k in enumerate("hw"))
    layouts = [l.padded(h, w) for l in layouts]  # one grid; world coordinates unchanged
    # the batch's entries: (map, task), a map giving one entry per task of `_tasks` (one by
    # default; a room map gives one per room leg of its relay with ``relay_legs``)
    entries = [(i, t) for i, l in enumerate(layouts) for t in self._tasks(l)]
    self.layouts = layouts
    self.map_layouts = [layouts[i] for i, _ in entries]
    self.map_tasks = [t for _, t in entries]
    self.map_index = np.asarray([i for i, _ in entries])  # entry -> its map in ``layouts``
    self.num_maps = len(entries)
    self.layout = self.map_layouts[0]
    # one distinct map (however many entries): its walls are the scene's static geoms and its
    # fields the world's cached ones; several maps: a wall pool and fields of their own
    self.one_map = len(layouts) == 1
    if self.one_map:
      # the map's world: its one scene (every robot of the scene config) and its fields,
      # shared with every other env on the same map and scene (relay_mjx.envs.world); several
      # tasks of one map (relay legs, standby tasks) share its static walls
      self.world = World.of(self.layout, spec)
    else:
      boxes = [wall_boxes(l, max_cells=spec.wall_max_cells) for l in layouts]
      slots = self.fit("wall_slots", max(len(b) for b in boxes))
      # the scene's template: every wall slot unused (each env sets its map's boxes into it,
      # `physics_model`), so the model is the same for every batch of maps of these sizes
      self.world = World(self.layout, spec, walls=padded_walls(np.zeros((0, 4)), slots))
      pools = [wall_geoms(padded_walls(boxes[i], slots), spec) for i, _ in entries]
      self._walls = {k: jnp.asarray(np.stack([p[k] for p in pools]), jnp.float32)
                     for k in pools[0]}  # (M, slots, ...): the wall geoms come first
      self._wall_slots = slots
    self.spec, self.scene = self.world.spec, self.world.scene
    goals = [self._goal_cells(l, t) for l, t in zip(self.map_layouts, self.map_tasks)]
    if len({len(g) for g in goals}) > 1:
      raise ValueError("every map of a batch needs the same number of goals")
    self.goal_cells = goals[0]  # list of (n, 2) int arrays, one per field (map 0's)
    if self.one_map:
      fields = [self.world.fields(g, config.field_clearance, config.field_slope) for g in goals]
    else:
      fields = [F.make_fields(l, g, config.field_clearance, config.field_slope)
                for l, g in zip(self.map_layouts, goals)]
    self.fields = fields[0]  # map 0's fields (a single-map env's fields)
    # every map's fields stacked: dist (M, G, H, W), clearance and occupancy (M, H, W); the
    # lookups index (map, goal) in the same gather as the grid corners (`F.lookup`'s idx)
    self.bank = F.MapFields(dist=jnp.stack([f.dist for f in fields]),
                            clearance=jnp.stack([f.clearance for f in fields]),
                            occupancy=jnp.stack([f.occupancy for f in fields]),
                            cell=fields[0].cell)
    self._goal_xy_all = jnp.asarray(np.stack([np.stack([l.cell_center(c).mean(0) for c in g])
                                              for l, g in zip(self.map_layouts, goals)]),
                                    jnp.float32)  # (M, G, 2)
    self._goal_xy = self._goal_xy_all[0]
    self._data0 = self.world.data0
    s = config.patch_spacing * (np.arange(config.patch_size) - (config.patch_size - 1) / 2)
    self._patch = jnp.asarray(np.stack(np.meshgrid(s, s[::-1]), -1).reshape(-1, 2), jnp.float32)
    self._park_all = (self.world.park[None] if self.num_maps == 1 else jnp.asarray(
        np.stack([parking_spots(l, spec) for l in self.map_layouts]), jnp.float32))
    self._park = self._park_all[0]  # (R, 2) idle robots' starts (map 0's)
    # each map's start pools (`_map_starts`), cycled to one length, with their true lengths
    starts = [self._map_starts(l, t, f) for l, t, f in zip(self.map_layouts, self.map_tasks,
                                                          fields)]
    self._pool, self._pool_n, self._pool_len = {}, {}, {}
    for name in starts[0]:
      arrs = [np.asarray(st[name], np.float32) for st in starts]
      n = max(len(a) for a in arrs) if self.one_map else self.fit(f"pool_{name}",
                                                                   max(len(a) for a in arrs))
      self._pool[name] = jnp.asarray(np.stack([np.resize(a, (n,) + a.shape[1:]) for a in arrs]))
      self._pool_len[name] = np.asarray([len(a) for a in arrs])  # numpy: static lengths
      self._pool_n[name] = jnp.asarray(self._pool_len[name], jnp.int32)

  # ---- a batch of maps as data ----
  def fit(self, key: str, need: int) -> int:
    """The padded size ``key`` of a batch's arrays that ``need`` entries fill: at least
    ``sizes[key]``; beyond it, ``need`` (with ``headroom``, `grow`'s rounding of it)."""
    least = int(self._min_sizes.get(key, 0))
    n = least if need <= least else (grow(need) if self._headroom else int(need))
    self.sizes[key] = n
    return n

  @property
  def params(self) -> dict | None:
    """A batch of maps' arrays (`MAP_ARRAYS`), or None for one map (its arrays are the
    compiled step's constants). A jitted function that takes them as an argument and runs the
    env inside `bind` serves every batch of maps of the same `sizes` with one compile."""
    if self.one_map:
      return None
    return {k: getattr(self, k) for k in self.MAP_ARRAYS}

  @contextlib.contextmanager
  def bind(self, params: dict | None):
    """Within the block the env reads its map arrays from ``params`` (`params`' structure,
    traced values inside a jitted function); None: its own."""
    if params is None:
      yield self
      return
    saved = self.params
    if saved is None or set(params) != set(saved):
      raise ValueError(f"{type(self).__name__}.bind: expected the arrays {self.MAP_ARRAYS} of "
                       "a batch of maps")
    try:
      self.__dict__.update(params)
      yield self
    finally:
      self.__dict__.update(saved)

  def load(self, other: "PushEnv") -> bool:
    """Becomes ``other`` (an env of the same kind and config on other maps) if its arrays have
    this env's shapes: afterwards this object holds ``other``'s maps, arrays and scene, so that
    jitted functions cached on this object (taking `params` as an argument) run the new maps
    with no new compile. -> False (and nothing changed) if the shapes differ."""
    if type(other) is not type(self) or self.one_map or other.one_map:
      return False
    same = lambda a, b: jax.tree.structure(a) == jax.tree.structure(b) and all(
        x.shape == y.shape and x.dtype == y.dtype
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))
    task = lambda c: {k: v for k, v in c.to_dict().items() if k != "maps"}  # maps may differ
    if task(other.config) != task(self.config) or not same(self.params, other.params):
      return False
    self.__dict__.update(other.__dict__)
    return True

  # ---- things subclasses define ----
  def _tasks(self, layout: Layout) -> list:
    """The tasks of one map of a batch (each an entry of the batch, with its own goal and
    starts); the default: one task, the config's."""
    return [None]

  def _goal_cells(self, layout: Layout, task) -> list[np.ndarray]:
    raise NotImplementedError

  def _map_starts(self, layout: Layout, task, fields: F.MapFields) -> dict[str, np.ndarray]:
    """Named pools of start points (n, 2) of one map and task (n may differ between maps)."""
    return {}

  def _sample_start(self, key, m) -> tuple[jax.Array, jax.Array, jax.Array]:
    """-> parcel xy (2,), parcel yaw (), active robot xy (2,) in map ``m``."""
    raise NotImplementedError

  def _success(self, g: dict[str, jax.Array]) -> jax.Array:
    return g["dist"] <= self.config.success_radius

  def _extra_obs(self, g: dict[str, jax.Array], frame: jax.Array) -> dict[str, jax.Array]:
    """Extra observation blocks, vectors in ``frame`` (see `observe`)."""
    return {}

  # ---- per-map lookups (``m``: the map index, 0 in a single-map env) ----
  def field_at(self, goal, xy, m=0):
    """Distance down field ``goal`` of map ``m`` at points ``xy`` (..., 2)."""
    return F.lookup(self.bank.dist, self.bank.cell, xy, (m, goal))

  def field_dir(self, goal, xy, m=0):
    """Unit descent direction of field ``goal`` of map ``m`` at points ``xy`` (..., 2)."""
    return F.direction(self.bank.dist, self.bank.cell, xy, idx=(m, goal))

  def clearance_at(self, xy, m=0):
    return F.lookup(self.bank.clearance, self.bank.cell, xy, (m,))

  def occupancy_at(self, xy, m=0):
    return F.lookup(self.bank.occupancy, self.bank.cell, xy, (m,))

  def pool(self, name: str, m=0) -> tuple[jax.Array, jax.Array | int]:
    """Start pool ``name`` of map ``m`` -> (the batch's pools (M, N, ...), map m's length: a
    Python int in a single-map env)."""
    n = self._pool_n[name][m] if self.num_maps > 1 else int(self._pool_len[name][0])
    return self._pool[name], n

  def pool_points(self, name: str, m: int = 0) -> jax.Array:
    """(n, ...) start pool ``name`` of map ``m`` alone (without the cycled padding)."""
    return self._pool[name][m, :int(self._pool_len[name][m])]

  def physics_model(self, m=0) -> mjx.Model:
    """The MJX model of map ``m``: the scene's, with map m's wall boxes in the wall pool."""
    model = self.scene.mjx_model
    if self.one_map:  # its walls are the scene's static geoms
      return model
    s = self._wall_slots
    fields = {k: getattr(model, k) for k in self._walls}
    # (geom_aabb is (ngeom, 6) in MJX-JAX's model and (ngeom, 2, 3) in MJX-Warp's: same numbers)
    return model.replace(**{k: f.at[:s].set(self._walls[k][m].reshape((s,) + f.shape[1:]))
                            for k, f in fields.items()})

  # ---- helpers for start sampling ----
  @staticmethod
  def room_component(layout: Layout, xy) -> np.ndarray:
    """(H, W) bool: the room cells 4-connected to the cell holding ``xy``."""
    lab, _ = ndimage.label((layout.region == ROOM) & ~layout.walls)
    r, c = layout.xy_to_cell(xy)
    if lab[r, c] == 0:
      raise ValueError(f"{layout.source}: point {xy} is not in a room")
    return lab == lab[r, c]

  def cells_xy(self, layout: Layout, mask: np.ndarray, clearance: float) -> np.ndarray:
    """(n, 2) centres of cells of ``mask`` with at least ``clearance`` to walls."""
    ok = mask & (layout.clearance() >= clearance - 1e-9)
    if not ok.any():
      raise ValueError(f"{layout.source}: no cell has {clearance} m clearance here")
    return layout.cell_center(np.argwhere(ok)).astype(np.float32)

  def pick(self, key, name: str, valid_fn, m=0, num: int = 64, jitter: float = 0.25,
           cells=None):
    """A random point of start pool ``name`` of map ``m`` (+ uniform jitter of ``jitter``
    cells) satisfying ``valid_fn``; ``cells`` instead: a (n, 2) array of points.

    Draws ``num`` candidates at once and takes the first valid one (the first candidate if none
    is), so it is a fixed-shape, jit-friendly rejection sampler.
    """
    k1, k2 = jax.random.split(key)
    if cells is None:
      pools, n = self.pool(name, m)
      idx = jax.random.randint(k1, (num,), 0, n)
      base = pools[m, idx]
    else:
      base = cells[jax.random.randint(k1, (num,), 0, cells.shape[0])]
    j = jax.random.uniform(k2, (num, 2), minval=-jitter, maxval=jitter) * self.layout.cell
    cand = base + j
    ok = valid_fn(cand)
    return cand[jnp.argmax(ok)]

  # ---- geometry of a physics state ----
  def geometry(self, data: mjx.Data, goal: jax.Array, robot: int | None = None,
               m=0) -> dict[str, jax.Array]:
    """The pushing geometry of robot ``robot`` (default: the driven one, ``active``) towards the
    cells of field ``goal`` of map ``m``: the parcel, the push point, contact, collision."""
    sc, cfg = self.scene, self.config
    me = self.active if robot is None else int(robot)
    q = data.qpos
    p = q[sc.parcel_qpos[:2]]
    yaw = q[sc.parcel_qpos[2]]
    robots = q[sc.robot_qpos]  # (R, 2)
    r = robots[me]
    dist = self.field_at(goal, p, m)
    u = self.field_dir(goal, p, m)
    half, rad = self.spec.parcel_half, self.spec.robot_radius
    push = geo.push_point(p, yaw, half, u, rad, cfg.push_gap)
    touching, gap, normal = geo.robot_parcel_contact(r, rad, p, yaw, half, cfg.contact_tol)
    effective = touching & (jnp.dot(normal, -u) >= cfg.effective_cos)
    wall_clear = self.clearance_at(robots, m)  # (R,)
    hits_wall = wall_clear[me] <= rad + cfg.contact_tol
    others = jnp.arange(robots.shape[0]) != me
    rr = geo.safe_norm(robots - r)
    hits_robot = jnp.any(others & (rr <= 2 * rad + cfg.contact_tol))
    return dict(parcel=p, yaw=yaw, robot=r, robots=robots, dist=dist, u=u, push=push,
                touching=touching, gap=gap, normal=normal, effective=effective,
                collision=hits_wall | hits_robot,
                reach=geo.safe_norm(push - r),
                parcel_vel=data.qvel[sc.parcel_qvel[:2]], parcel_angvel=data.qvel[sc.parcel_qvel[2]],
                robot_vel=data.qvel[sc.robot_qvel[me]],
                goal_xy=self._goal_xy_all[m, goal], map=jnp.asarray(m, jnp.int32))

  def frame(self, g: dict[str, jax.Array]) -> jax.Array:
    """(2,) unit x-axis of the observation frame in world coordinates (see ``obs_frame``)."""
    if self.config.get("obs_frame", "world") == "world":
      return jnp.asarray([1.0, 0.0], jnp.float32)
    u = g["u"]
    return jnp.where(jnp.sum(u * u) > 0.25, u, jnp.asarray([1.0, 0.0], jnp.float32))

  def observe(self, g: dict[str, jax.Array], prev_action: jax.Array) -> dict[str, jax.Array]:
    """Observation blocks (ordered); `obs_layout` names their slices in the flat vector.

    Vectors are in the frame of `frame` (world axes by default); ``prev_action`` is the action
    as given (actions are in the same frame)."""
    vmax = self.spec.max_speed
    f = self.frame(g)
    to = lambda v: geo.to_frame(f, v)  # world vectors (..., 2) -> frame
    occ = self.occupancy_at(g["robot"] + geo.from_frame(f, self._patch), g["map"])
    rel_yaw = g["yaw"] - jnp.arctan2(f[1], f[0])
    blocks = dict(
        robot_vel=to(g["robot_vel"]) / vmax,
        prev_action=prev_action,
        parcel_rel=to(g["parcel"] - g["robot"]),
        parcel_vel=jnp.concatenate([to(g["parcel_vel"]) / vmax, g["parcel_angvel"][None]]),
        parcel_yaw=jnp.stack([jnp.cos(4 * rel_yaw), jnp.sin(4 * rel_yaw)]),
        target_rel=to(g["goal_xy"] - g["parcel"]),
        field_dir=to(g["u"]),
        field_dist=jnp.minimum(g["dist"], 10.0)[None],
        push_rel=to(g["push"] - g["robot"]),
        contact=jnp.concatenate([g["touching"][None].astype(jnp.float32), to(g["normal"]),
                                 jnp.clip(g["gap"], -0.1, 1.0)[None]]),
        occupancy=occ,
    )
    blocks.update(self._extra_obs(g, f))
    return blocks

  @property
  def obs_layout(self) -> dict[str, slice]:
    """Name -> slice of each observation block in the flat observation."""
    return self.layout_of(lambda: self.observe(self.geometry(self._data0, jnp.int32(0)),
                                               jnp.zeros(2)))

  @staticmethod
  def layout_of(blocks_fn) -> dict[str, slice]:
    """Name -> slice of each block that ``blocks_fn()`` returns, in the flat observation."""
    names = []  # insertion order (a pytree round trip would sort the dict's keys)

    def blocks(k):
      b = blocks_fn()
      names.extend(b)
      return b

    shapes = jax.eval_shape(blocks, jax.random.PRNGKey(0))
    out, i = {}, 0
    for name in names:
      n = int(np.prod(shapes[name].shape))
      out[name] = slice(i, i + n)
      i += n
    return out

  @staticmethod
  def flatten(blocks: dict[str, jax.Array]) -> jax.Array:
    return jnp.concatenate([jnp.ravel(b).astype(jnp.float32) for b in blocks.values()])

  # ---- the API ----
  @property
  def action_size(self) -> int:
    return 2

  def make_data(self, parcel_xy, parcel_yaw, robots_xy) -> mjx.Data:
    return self.world.make_data(parcel_xy, parcel_yaw, robots_xy)

  def reset(self, key: jax.Array, m=None) -> State:
    """A fresh episode; in a batch of maps on map ``m`` (default: drawn from ``key``)."""
    if self.num_maps > 1:  # each reset draws its map
      key, km = jax.random.split(key)
      if m is None:
        m = jax.random.randint(km, (), 0, self.num_maps)
      m = jnp.asarray(m, jnp.int32)
    else:
      m = 0
    parcel_xy, parcel_yaw, robot_xy = self._sample_start(key, m)
    robots = self._park_all[m].at[self.active].set(robot_xy)
    data = self.make_data(parcel_xy, parcel_yaw, robots)
    goal = jnp.int32(0)
    g = self.geometry(data, goal, m=m)
    prev_action = jnp.zeros(2, jnp.float32)
    obs = self.flatten(self.observe(g, prev_action))
    zero = jnp.float32(0.0)
    metrics = {f"reward/{k}": zero for k in self.config.reward.scales}
    metrics.update(success=zero, nonfinite=zero, dist_to_goal=g["dist"])
    info = dict(goal=goal, prev_action=prev_action, prev_dist=g["dist"], prev_reach=g["reach"],
                start_dist=g["dist"], frame=self.frame(g))
    if self.num_maps > 1:
      info["map"] = m
    return State(data=data, obs=obs, reward=zero, done=zero, metrics=metrics, info=info)

  def residual_action(self, obs: jax.Array, action: jax.Array) -> jax.Array:
    """The action that drives the robot, given the observation and the policy's action: with
    ``residual`` set, the heuristic's action at ``obs`` plus ``residual_scale`` times
    ``action``; both clipped to [-1, 1]. The relay applies the same to a residual skill."""
    a = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
    if not self.config.get("residual", ""):
      return a
    if getattr(self, "_base", None) is None:
      from relay_mjx.agents.heuristic import make_pusher
      self._base = make_pusher(self.config.residual, self)
    return jnp.clip(self._base(obs) + self.config.residual_scale * a, -1.0, 1.0)

  def step(self, state: State, action: jax.Array) -> State:
    cfg = self.config
    m = state.info.get("map", 0)
    a = self.residual_action(state.obs, action)
    ctrl = jnp.zeros(self.scene.mj_model.nu, jnp.float32)
    # the action is in the frame the last observation was in
    a_world = geo.from_frame(state.info["frame"], a)
    ctrl = ctrl.at[2 * self.active:2 * self.active + 2].set(a_world * self.spec.max_speed)
    # A non-finite physics state ends the episode with zero reward; the geometry is computed on
    # the last finite state so nothing non-finite reaches the observation or the replay buffer.
    data, finite = step_physics_guarded(self.physics_model(m), state.data, ctrl, self._substeps,
                                        self.scene.warp_data)
    goal = state.info["goal"]
    g = self.geometry(data, goal, m=m)
    success = self._success(g)
    clip = cfg.reward.progress_clip
    progress = jnp.clip(state.info["prev_dist"] - g["dist"], -clip, clip)
    paid_contact = g["effective"]
    gate = cfg.reward.get("contact_min_progress")
    if gate is not None:
      paid_contact = paid_contact & (progress > gate)
    terms = dict(
        progress=progress,
        reach=jnp.clip(state.info["prev_reach"] - g["reach"], -clip, clip),
        contact=paid_contact.astype(jnp.float32),
        collision=g["collision"].astype(jnp.float32),
        smooth=jnp.sum(jnp.square(a - state.info["prev_action"])),
        success=success.astype(jnp.float32),
    )
    scales = cfg.reward.scales
    reward = sum(terms[k] * scales[k] for k in scales)
    reward = jnp.where(finite, reward, 0.0)
    done = (success | ~finite).astype(jnp.float32)
    obs = self.flatten(self.observe(g, a))
    metrics = {f"reward/{k}": v for k, v in terms.items()}
    metrics.update(success=success.astype(jnp.float32), nonfinite=(~finite).astype(jnp.float32),
                   dist_to_goal=g["dist"])
    info = dict(state.info, prev_action=a, prev_dist=g["dist"], prev_reach=g["reach"],
                frame=self.frame(g))
    return state.replace(data=data, obs=obs, reward=reward, done=done, metrics=metrics, info=info)
