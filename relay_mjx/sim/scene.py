"""MJCF generated from a `Layout`, the MJX model, and stepping with action repeat.

The scene is planar: no gravity and no floor. Robots are spheres on slide x/y joints driven by
velocity actuators (MJX cannot collide cylinders with boxes); the parcel is a box on slide x/y and
a hinge about z whose joint damping and frictionloss stand in for floor friction; walls are the
merged static boxes of `maps.boxes.wall_boxes`. Every body's frame sits at the world origin, so a
robot's qpos *is* its world xy and the parcel's qpos is (x, y, yaw).

Collision filtering (contype/conaffinity) keeps walls from testing each other: walls have
contype 1 / conaffinity 0, movers contype 2 / conaffinity 3, so a pair collides iff at least one
side moves.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from relay_mjx.maps.boxes import wall_boxes
from relay_mjx.maps.layout import Layout


@dataclasses.dataclass(frozen=True)
class SceneSpec:
  """Physical constants of the scene. Defaults are a 0.3 m parcel and 0.08 m robots."""

  num_robots: int = 1
  robot_radius: float = 0.08
  robot_mass: float = 3.0
  robot_kv: float = 60.0  # velocity-actuator gain (N per m/s): time constant mass/kv = 0.05 s
  max_speed: float = 0.5  # m/s, the actuator ctrlrange
  parcel_half: float = 0.15  # half side of the square parcel (m)
  parcel_mass: float = 2.0
  parcel_damping: float = 4.0  # viscous floor drag on x, y (N per m/s)
  parcel_frictionloss: float = 3.0  # Coulomb floor friction on x, y (N)
  parcel_yaw_damping: float = 0.2
  parcel_yaw_frictionloss: float = 0.3
  height: float = 0.1  # half height of every geom (the plane is z = height)
  timestep: float = 0.02
  solver_iterations: int = 4
  ls_iterations: int = 6
  # MJX keeps only the nearest N geom pairs of each collision type (-1: all), by bounding-sphere
  # distance. This is N per robot: the MJCF gets N * num_robots (every robot may touch a few
  # short wall boxes at once, and all robots share the sphere-box pairs).
  max_geom_pairs: int = -1
  # Wall boxes of at most this many cells a side (0: merge freely). Use with max_geom_pairs: its
  # broadphase ranks pairs by bounding-sphere distance, which a long wall box defeats.
  wall_max_cells: int = 0
  # The MJX implementation (`IMPLS`): "jax" or "warp" (see `check_impl`, `warp_sizes`).
  impl: str = "jax"
  warp_batch: int = 0  # Warp: the most envs stepped at once the contact buffer holds (0: 16,384)
  naconmax: int = 0  # Warp: contacts over all envs of a batch (0: per-env bound x warp_batch)
  njmax: int = 0  # Warp: constraint rows per env (0: derived from the per-env contact bound)

  @property
  def parcel_radius(self) -> float:
    """Circumscribed radius of the parcel footprint (m)."""
    return float(np.sqrt(2.0) * self.parcel_half)


IMPLS = ("jax", "warp")
WARP_BATCH = 16_384  # envs the Warp contact buffer is sized for when warp_batch is 0


def check_impl(spec: SceneSpec) -> None:
  """Raises a one-line ValueError for an unknown ``spec.impl``, or for "warp" on a machine
  without warp-lang (naming the fix), before anything is built."""
  if spec.impl not in IMPLS:
    raise ValueError(f"scene.impl={spec.impl!r}: choose one of {', '.join(map(repr, IMPLS))}")
  if spec.impl == "warp":
    import importlib.util
    if importlib.util.find_spec("warp") is None:
      raise ValueError("scene.impl='warp' needs warp-lang, which is not installed: pip install "
                       "-e '.[warp]' (or keep scene.impl='jax')")
  for k in ("warp_batch", "naconmax", "njmax"):
    if getattr(spec, k) < 0:
      raise ValueError(f"scene.{k}={getattr(spec, k)}: must be >= 0 (0: derived)")


def needs_warp_batch(scene_cfg) -> bool:
  """Whether an env config's scene (a mapping) is MJX-Warp with its batch still to be sized."""
  return scene_cfg.get("impl", "jax") == "warp" and not scene_cfg.get("warp_batch", 0)


def size_warp_batch(env_cfg, batch: int):
  """``env_cfg`` (an env ConfigDict) with its MJX-Warp contact buffer sized for ``batch`` envs
  stepped at once, unless that is set already or the scene is MJX-JAX (then ``env_cfg``
  itself; else a copy)."""
  if not needs_warp_batch(env_cfg.scene):
    return env_cfg
  env_cfg = env_cfg.copy_and_resolve_references()
  with env_cfg.unlocked():
    env_cfg.scene.warp_batch = int(batch)
  return env_cfg


def contacts_per_env(spec: SceneSpec) -> int:
  """An upper bound on one env's contacts: the parcel's box against at most two wall boxes (up
  to 8 points each, MuJoCo's box-box maximum), and each robot's sphere against two walls, the
  parcel and one other robot."""
  return 16 + 4 * spec.num_robots


def warp_sizes(spec: SceneSpec, nv: int) -> tuple[int, int]:
  """(naconmax, njmax) of the Warp data: contacts over the whole batch, constraint rows per env
  (pyramidal friction of condim 3: 4 rows a contact, plus one frictionloss row per dof)."""
  naconmax = spec.naconmax or contacts_per_env(spec) * (spec.warp_batch or WARP_BATCH)
  njmax = spec.njmax or 4 * contacts_per_env(spec) + nv
  return int(naconmax), int(njmax)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class WarpState:
  """The physics state an env keeps with MJX-Warp: what carries over between steps. Warp's
  `mjx.Data` cannot be a vmapped value (its contact buffer is one array over the batch, not one
  per env), so each step rebuilds the Data from the scene's unbatched template (`Scene.warp_data`)
  and keeps only these; an env reads ``qpos`` and ``qvel`` as it does from a Data."""

  qpos: jax.Array
  qvel: jax.Array
  qacc_warmstart: jax.Array  # the solver's warm start
  time: jax.Array

  def replace(self, **kw) -> "WarpState":
    return dataclasses.replace(self, **kw)


UNUSED_WALL_XY = 1.0e3  # where the unused boxes of a wall pool stand: far out of everyone's reach


def padded_walls(boxes: np.ndarray, slots: int) -> np.ndarray:
  """(slots, 4) wall boxes ``(cx, cy, half_x, half_y)``: ``boxes`` and then unused boxes, each
  a 1 cm box far away (kilometres apart, out of reach and out of every broadphase's top-k)."""
  boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
  if len(boxes) > slots:
    raise ValueError(f"{len(boxes)} wall boxes do not fit a pool of {slots}")
  k = np.arange(slots - len(boxes))
  unused = np.stack([UNUSED_WALL_XY * (2 + k), np.full(k.shape, UNUSED_WALL_XY),
                     np.full(k.shape, 0.01), np.full(k.shape, 0.01)], -1).reshape(-1, 4)
  return np.concatenate([boxes, unused])


def wall_geoms(boxes: np.ndarray, spec: SceneSpec) -> dict[str, np.ndarray]:
  """The MJX model fields of wall boxes ``(cx, cy, half_x, half_y)`` as the MJCF compiles them
  (geom_pos, geom_size, geom_rbound, geom_aabb): what a map batch sets into the model per env."""
  boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
  z = spec.height
  size = np.stack([boxes[:, 2], boxes[:, 3], np.full(len(boxes), 2 * z)], -1)
  # geom_aabb (centre, half extents) in the geom's frame: MJX-Warp's broadphase reads it, so a
  # wall box resized without it keeps the template map's box for its collision tests
  aabb = np.stack([np.zeros_like(size), size], 1)
  return dict(geom_pos=np.stack([boxes[:, 0], boxes[:, 1], np.full(len(boxes), z)], -1),
              geom_size=size, geom_rbound=np.linalg.norm(size, axis=-1), geom_aabb=aabb)


def build_mjcf(layout: Layout, spec: SceneSpec, walls: np.ndarray | None = None) -> str:
  """The MJCF text of the scene for ``layout`` (``walls``: its wall boxes, default
  `wall_boxes` of the layout; a map batch passes a padded pool, see `padded_walls`)."""
  z = spec.height
  if walls is None:
    walls = wall_boxes(layout, max_cells=spec.wall_max_cells)
  wall_xml = "\n".join(
      f'    <geom name="wall{i}" type="box" pos="{cx:.6g} {cy:.6g} {z:.6g}" '
      f'size="{hx:.6g} {hy:.6g} {2 * z:.6g}" contype="1" conaffinity="0" rgba=".35 .35 .4 1"/>'
      for i, (cx, cy, hx, hy) in enumerate(walls))
  robots = []
  actuators = []
  for i in range(spec.num_robots):
    robots.append(f"""    <body name="robot{i}">
      <joint name="robot{i}_x" type="slide" axis="1 0 0"/>
      <joint name="robot{i}_y" type="slide" axis="0 1 0"/>
      <geom name="robot{i}" type="sphere" size="{spec.robot_radius}" pos="0 0 {z}"
            mass="{spec.robot_mass}" contype="2" conaffinity="3" rgba=".2 .5 .9 1"/>
    </body>""")
    for ax in "xy":
      actuators.append(
          f'    <velocity name="robot{i}_v{ax}" joint="robot{i}_{ax}" kv="{spec.robot_kv}" '
          f'ctrlrange="{-spec.max_speed} {spec.max_speed}" forcerange="-60 60"/>')
  pairs = spec.max_geom_pairs * spec.num_robots
  numeric = (f'  <custom><numeric name="max_geom_pairs" data="{pairs}"/></custom>'
             if spec.max_geom_pairs >= 0 else "")
  h = spec.parcel_half
  return f"""<mujoco model="relay_{layout.shape[0]}x{layout.shape[1]}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{spec.timestep}" gravity="0 0 0" integrator="implicitfast"
          iterations="{spec.solver_iterations}" ls_iterations="{spec.ls_iterations}">
    <flag eulerdamp="disable"/>
  </option>
{numeric}
  <default>
    <geom friction="0.5 0.005 0.0001" solref="0.02 1" solimp="0.9 0.95 0.001"/>
  </default>
  <worldbody>
{wall_xml}
    <body name="parcel">
      <joint name="parcel_x" type="slide" axis="1 0 0" damping="{spec.parcel_damping}"
             frictionloss="{spec.parcel_frictionloss}"/>
      <joint name="parcel_y" type="slide" axis="0 1 0" damping="{spec.parcel_damping}"
             frictionloss="{spec.parcel_frictionloss}"/>
      <joint name="parcel_yaw" type="hinge" axis="0 0 1" damping="{spec.parcel_yaw_damping}"
             frictionloss="{spec.parcel_yaw_frictionloss}"/>
      <geom name="parcel" type="box" size="{h} {h} {z}" pos="0 0 {z}" mass="{spec.parcel_mass}"
            contype="2" conaffinity="3" rgba=".85 .6 .25 1"/>
    </body>
{chr(10).join(robots)}
  </worldbody>
  <actuator>
{chr(10).join(actuators)}
  </actuator>
</mujoco>
"""


@dataclasses.dataclass(frozen=True)
class Scene:
  """The compiled scene: C model, MJX model and the qpos/qvel addresses the envs need."""

  spec: SceneSpec
  mj_model: mujoco.MjModel
  mjx_model: mjx.Model
  parcel_qpos: np.ndarray  # (3,) qpos addresses of parcel x, y, yaw
  parcel_qvel: np.ndarray  # (3,)
  robot_qpos: np.ndarray  # (R, 2) qpos addresses of robot i's x, y
  robot_qvel: np.ndarray  # (R, 2)
  num_walls: int
  warp_data: mjx.Data | None = None  # impl "warp": the unbatched Data template of every step

  @property
  def impl(self) -> str:
    return self.spec.impl

  @property
  def nq(self) -> int:
    return self.mj_model.nq


def build_scene(layout: Layout, spec: SceneSpec, walls: np.ndarray | None = None) -> Scene:
  check_impl(spec)
  xml = build_mjcf(layout, spec, walls)
  mj_model = mujoco.MjModel.from_xml_string(xml)

  def adr(name):
    j = mj_model.joint(name)
    return int(j.qposadr[0]), int(j.dofadr[0])

  p = [adr(f"parcel_{a}") for a in ("x", "y", "yaw")]
  r = [[adr(f"robot{i}_{a}") for a in "xy"] for i in range(spec.num_robots)]
  warp_data = None
  # MJX-JAX exactly as before the switch (no impl argument: the default of every MJX version)
  model = mjx.put_model(mj_model) if spec.impl == "jax" else mjx.put_model(mj_model, impl="warp")
  if spec.impl == "warp":
    naconmax, njmax = warp_sizes(spec, mj_model.nv)
    warp_data = mjx.make_data(mj_model, impl="warp", naconmax=naconmax, njmax=njmax)
    model = _quiet_iteration_caps(model)
  return Scene(
      spec=spec, mj_model=mj_model, mjx_model=model,
      warp_data=warp_data,
      parcel_qpos=np.array([a for a, _ in p]), parcel_qvel=np.array([b for _, b in p]),
      robot_qpos=np.array([[a for a, _ in rr] for rr in r]).reshape(-1, 2),
      robot_qvel=np.array([[b for _, b in rr] for rr in r]).reshape(-1, 2),
      num_walls=int(sum(mj_model.geom(i).name.startswith("wall") for i in range(mj_model.ngeom))))


# MJX-Warp's overflow warnings (mujoco_warp OverflowType): ITERATIONS (512) and LS_ITERATIONS
# (1024) say the solver stopped at its iteration caps before its tolerance. The caps are this
# scene's design (solver_iterations=4, ls_iterations=6: MJX-JAX runs the same fixed counts, with
# no warning, and every published policy trained under them), so those two are dropped; every
# other overflow (contacts beyond naconmax, rows beyond njmax, broadphase, a bad qacc) still warns.
_ITERATION_CAPS = 512 | 1024


def _quiet_iteration_caps(model: mjx.Model) -> mjx.Model:
  o = getattr(model.opt, "_impl", None)
  if not hasattr(o, "warn_overflow"):  # an MJX whose Warp options have no such mask
    return model
  return model.replace(opt=model.opt.replace(
      _impl=o.replace(warn_overflow=int(o.warn_overflow) & ~_ITERATION_CAPS)))


def step_physics(model: mjx.Model, data: mjx.Data, ctrl: jax.Array, n_substeps: int,
                 warp_data: mjx.Data | None = None) -> mjx.Data:
  """Holds ``ctrl`` for ``n_substeps`` physics steps (action repeat as one `lax.scan`). With
  MJX-Warp ``data`` is a `WarpState` and ``warp_data`` the scene's Data template."""
  if isinstance(data, WarpState):
    if warp_data is None:
      raise ValueError("a WarpState steps with its scene's warp_data template")

    def warp_body(s, _):
      # geom_xpos from the model's geom_pos: MJX-Warp's kinematics does not move the world
      # body's (static) geoms, it keeps their xpos from the Data; a map batch's walls are set
      # into the model per env, so without this every env would collide with the template
      # map's walls. Every body frame sits at the origin here, so geom_pos is each static
      # geom's world position (and kinematics overwrites the moving geoms' xpos anyway).
      d = mjx.step(model, warp_data.replace(qpos=s.qpos, qvel=s.qvel, ctrl=ctrl, time=s.time,
                                            qacc_warmstart=s.qacc_warmstart,
                                            geom_xpos=model.geom_pos))
      return WarpState(qpos=d.qpos, qvel=d.qvel, qacc_warmstart=d.qacc_warmstart,
                       time=d.time), None

    return jax.lax.scan(warp_body, data, None, length=n_substeps)[0]
  return _step_physics_jax(model, data, ctrl, n_substeps)


@functools.partial(jax.jit, static_argnames="n_substeps")
def _step_physics_jax(model: mjx.Model, data: mjx.Data, ctrl: jax.Array,
                      n_substeps: int) -> mjx.Data:
  """MJX-JAX's part of `step_physics`, jitted on its own (model and data as arguments) so that
  JAX traces it once per process and shapes: every program that steps the physics (the replay
  fill, the train step, the evaluation, an env's reset-and-step, the relay) reuses its jaxpr
  instead of tracing MJX again, the most expensive part of building each (about 3 of a room
  step's 4 s of tracing on a CPU). Called inside another jit it is inlined: it changes what
  is traced, not what runs."""
  data = data.replace(ctrl=ctrl)

  def body(d, _):
    return mjx.step(model, d), None

  data, _ = jax.lax.scan(body, data, None, length=n_substeps)
  return data


def step_physics_guarded(model: mjx.Model, data: mjx.Data, ctrl: jax.Array,
                         n_substeps: int, warp_data: mjx.Data | None = None
                         ) -> tuple[mjx.Data, jax.Array]:
  """`step_physics`, keeping ``data`` where the result is non-finite -> (data, finite): nothing
  non-finite reaches an observation or a replay buffer; the env ends such an episode."""
  new = step_physics(model, data, ctrl, n_substeps, warp_data)
  finite = jnp.all(jnp.isfinite(new.qpos)) & jnp.all(jnp.isfinite(new.qvel))
  return jax.tree.map(lambda a, b: jnp.where(finite, a, b), new, data), finite
