"""The shared machinery of the pushing envs: geometry, reward terms, observation.

`PushEnv` is the base of the room, corridor and standby envs, each a thin layer on the map's
`World` (relay_mjx.envs.world: the scene with ``num_robots`` robots, the distance fields). Robot
``active`` is driven by the action; the others hold still (velocity actuators at zero).
Subclasses choose the goal cells, the start sampler (`_sample_start`), success, and extra
observation blocks. `geometry(data, goal, robot)` is the pushing geometry of any robot of the
scene, so the relay (relay_mjx.envs.relay) reads every robot's observation from one shared state.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from scipy import ndimage

from relay_mjx.envs import geometry as geo
from relay_mjx.envs.base import Env, State
from relay_mjx.envs.world import World
from relay_mjx.maps import fields as F
from relay_mjx.maps.layout import ROOM, Layout, load_map
from relay_mjx.sim.scene import SceneSpec, step_physics_guarded
from mujoco import mjx


def base_config() -> ml_collections.ConfigDict:
  """Defaults shared by every pushing env; each field's comment says what it is."""
  return ml_collections.ConfigDict(dict(
      map="room",  # shipped map name or path of a map file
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
          max_geom_pairs=4, wall_max_cells=6)),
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
      )),
  ))


class PushEnv(Env):
  """One parcel, ``scene.num_robots`` robots, robot ``active`` driven by a 2-D velocity action."""

  kind = "push"
  active = 0

  def __init__(self, config: ml_collections.ConfigDict, layout: Layout | None = None):
    self.config = config
    self.layout = layout if layout is not None else load_map(config.map)
    # the map's world: its one scene (every robot of the scene config) and its fields, shared
    # with every other env on the same map and scene (relay_mjx.envs.world)
    self.world = World.of(self.layout, SceneSpec(**config.scene.to_dict()))
    self.spec, self.scene = self.world.spec, self.world.scene
    self._substeps = int(round(config.ctrl_dt / self.spec.timestep))
    if self._substeps < 1 or abs(self._substeps * self.spec.timestep - config.ctrl_dt) > 1e-9:
      raise ValueError(f"ctrl_dt={config.ctrl_dt} is not a multiple of the physics timestep "
                       f"{self.spec.timestep}")
    self.goal_cells = self._goal_cells()  # list of (n, 2) int arrays, one per field
    self.fields = self.world.fields(self.goal_cells, config.field_clearance, config.field_slope)
    self._goal_xy = jnp.asarray(np.stack([self.layout.cell_center(g).mean(0)
                                          for g in self.goal_cells]), jnp.float32)
    self._data0 = self.world.data0
    s = config.patch_spacing * (np.arange(config.patch_size) - (config.patch_size - 1) / 2)
    self._patch = jnp.asarray(np.stack(np.meshgrid(s, s[::-1]), -1).reshape(-1, 2), jnp.float32)
    self._park = self.world.park  # (R, 2) idle robots' starts

  # ---- things subclasses define ----
  def _goal_cells(self) -> list[np.ndarray]:
    raise NotImplementedError

  def _sample_start(self, key) -> tuple[jax.Array, jax.Array, jax.Array]:
    """-> parcel xy (2,), parcel yaw (), active robot xy (2,)."""
    raise NotImplementedError

  def _success(self, g: dict[str, jax.Array]) -> jax.Array:
    return g["dist"] <= self.config.success_radius

  def _extra_obs(self, g: dict[str, jax.Array], frame: jax.Array) -> dict[str, jax.Array]:
    """Extra observation blocks, vectors in ``frame`` (see `observe`)."""
    return {}

  # ---- helpers for start sampling ----
  def room_component(self, xy) -> np.ndarray:
    """(H, W) bool: the room cells 4-connected to the cell holding ``xy``."""
    lab, _ = ndimage.label((self.layout.region == ROOM) & ~self.layout.walls)
    r, c = self.layout.xy_to_cell(xy)
    if lab[r, c] == 0:
      raise ValueError(f"{self.layout.source}: point {xy} is not in a room")
    return lab == lab[r, c]

  def cells_xy(self, mask: np.ndarray, clearance: float) -> jax.Array:
    """(n, 2) centres of cells of ``mask`` with at least ``clearance`` to walls."""
    ok = mask & (self.layout.clearance() >= clearance - 1e-9)
    if not ok.any():
      raise ValueError(f"{self.layout.source}: no cell has {clearance} m clearance here")
    return jnp.asarray(self.layout.cell_center(np.argwhere(ok)), jnp.float32)

  def pick(self, key, cells: jax.Array, valid_fn, num: int = 64, jitter: float = 0.25):
    """A random cell centre (+ uniform jitter of ``jitter`` cells) satisfying ``valid_fn``.

    Draws ``num`` candidates at once and takes the first valid one (the first candidate if none
    is), so it is a fixed-shape, jit-friendly rejection sampler.
    """
    k1, k2 = jax.random.split(key)
    idx = jax.random.randint(k1, (num,), 0, cells.shape[0])
    j = jax.random.uniform(k2, (num, 2), minval=-jitter, maxval=jitter) * self.layout.cell
    cand = cells[idx] + j
    ok = valid_fn(cand)
    return cand[jnp.argmax(ok)]

  # ---- geometry of a physics state ----
  def geometry(self, data: mjx.Data, goal: jax.Array,
               robot: int | None = None) -> dict[str, jax.Array]:
    """The pushing geometry of robot ``robot`` (default: the driven one, ``active``) towards the
    cells of field ``goal``: the parcel, the push point, contact, collision."""
    sc, cfg = self.scene, self.config
    me = self.active if robot is None else int(robot)
    q = data.qpos
    p = q[sc.parcel_qpos[:2]]
    yaw = q[sc.parcel_qpos[2]]
    robots = q[sc.robot_qpos]  # (R, 2)
    r = robots[me]
    field = self.fields.dist[goal]
    dist = F.lookup(field, self.fields.cell, p)
    u = F.direction(field, self.fields.cell, p)
    half, rad = self.spec.parcel_half, self.spec.robot_radius
    push = geo.push_point(p, yaw, half, u, rad, cfg.push_gap)
    touching, gap, normal = geo.robot_parcel_contact(r, rad, p, yaw, half, cfg.contact_tol)
    effective = touching & (jnp.dot(normal, -u) >= cfg.effective_cos)
    wall_clear = F.lookup(self.fields.clearance, self.fields.cell, robots)  # (R,)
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
                goal_xy=self._goal_xy[goal])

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
    occ = F.lookup(self.fields.occupancy, self.fields.cell, g["robot"] + geo.from_frame(
        f, self._patch))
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

  def reset(self, key: jax.Array) -> State:
    parcel_xy, parcel_yaw, robot_xy = self._sample_start(key)
    robots = self._park.at[self.active].set(robot_xy)
    data = self.make_data(parcel_xy, parcel_yaw, robots)
    goal = jnp.int32(0)
    g = self.geometry(data, goal)
    prev_action = jnp.zeros(2, jnp.float32)
    obs = self.flatten(self.observe(g, prev_action))
    zero = jnp.float32(0.0)
    metrics = {f"reward/{k}": zero for k in self.config.reward.scales}
    metrics.update(success=zero, nonfinite=zero, dist_to_goal=g["dist"])
    info = dict(goal=goal, prev_action=prev_action, prev_dist=g["dist"], prev_reach=g["reach"],
                start_dist=g["dist"], frame=self.frame(g))
    return State(data=data, obs=obs, reward=zero, done=zero, metrics=metrics, info=info)

  def step(self, state: State, action: jax.Array) -> State:
    cfg = self.config
    a = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
    ctrl = jnp.zeros(self.scene.mj_model.nu, jnp.float32)
    # the action is in the frame the last observation was in
    a_world = geo.from_frame(state.info["frame"], a)
    ctrl = ctrl.at[2 * self.active:2 * self.active + 2].set(a_world * self.spec.max_speed)
    # A non-finite physics state ends the episode with zero reward; the geometry is computed on
    # the last finite state so nothing non-finite reaches the observation or the replay buffer.
    data, finite = step_physics_guarded(self.scene.mjx_model, state.data, ctrl, self._substeps)
    goal = state.info["goal"]
    g = self.geometry(data, goal)
    success = self._success(g)
    clip = cfg.reward.progress_clip
    terms = dict(
        progress=jnp.clip(state.info["prev_dist"] - g["dist"], -clip, clip),
        reach=jnp.clip(state.info["prev_reach"] - g["reach"], -clip, clip),
        contact=g["effective"].astype(jnp.float32),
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
