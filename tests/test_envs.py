"""Contract, reference and behaviour tests of the pushing envs (relay_mjx.envs, relay_mjx.sim).

Every env case (room lessons 1-3, corridor lessons 1-2) comes from the session-wide kits of
``conftest.py``: built and jitted once, with trace counters. References are independent of the
code under test: C MuJoCo for physics and contacts, plain numpy for the geometry.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from conftest import BATCH, EPISODE_STEPS, RUN_FAST, EnvKit
import relay_mjx
from relay_mjx.agents.heuristic import make_heuristic
from relay_mjx.envs import geometry as geo
from relay_mjx.envs.wrappers import TrainingEnv
from relay_mjx.maps import fields as F
from relay_mjx.training.rollout import evaluate_policy

# MJX (float32) against C MuJoCo (float64) over 20 physics steps
QPOS_TOL = 1e-4
QVEL_TOL = 5e-4
VMAP_TOL = 1e-5  # vmapped step against single steps
GEOM_TOL = 1e-5  # float32 geometry against float64 brute force
START_KEYS = 256


# ---------------------------------------------------------------------------------------------
# helpers


# Eager jnp calls compile one small XLA program per op and shape (about 0.1-0.5 s each on this
# CPU), so tests index and build states on the host in numpy, and call library functions through
# these jitted wrappers (one compile per signature).
_direction = jax.jit(F.direction)
_lookup = jax.jit(F.lookup)
_push_point = jax.jit(geo.push_point)
_box_signed_distance = jax.jit(geo.box_signed_distance)
_robot_parcel_contact = jax.jit(geo.robot_parcel_contact)
_next_reset_key = jax.jit(jax.vmap(lambda k: jax.random.split(k)[0]))  # as `TrainingEnv.step`


def host_index(tree, i):
  """Element ``i`` of every leaf of a batched pytree, as numpy."""
  return jax.tree.map(lambda x: np.asarray(x)[i], tree)


def f32(x):
  return np.asarray(x, np.float32)


def field_dir(env, xy):
  return np.asarray(_direction(env.fields.dist[0], env.fields.cell, f32(xy)), np.float64)


def float_leaves(tree):
  """(path, array) of every floating-point leaf."""
  out = []
  for path, x in jax.tree_util.tree_leaves_with_path(tree):
    x = np.asarray(x)
    if np.issubdtype(x.dtype, np.floating):
      out.append((jax.tree_util.keystr(path), x))
  return out


def assert_tree_finite(tree, what=""):
  bad = [p for p, x in float_leaves(tree) if not np.isfinite(x).all()]
  assert not bad, f"{what}: non-finite leaves {bad}"


def assert_trees_equal(a, b):
  la, lb = jax.tree_util.tree_leaves_with_path(a), jax.tree.leaves(b)
  assert len(la) == len(lb)
  for (path, x), y in zip(la, lb):
    np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=jax.tree_util.keystr(path))


def poses(env, data):
  """Numpy parcel xy (..., 2), parcel yaw (...,), active robot xy (..., 2) of (batched) data."""
  sc = env.scene
  q = np.asarray(data.qpos, np.float64)
  return q[..., sc.parcel_qpos[:2]], q[..., sc.parcel_qpos[2]], q[..., sc.robot_qpos[env.active]]


def brute_box(p, yaw, h, q):
  """Float64 reference of `geo.box_signed_distance` from the four edges as line segments.

  Returns ``(signed distance, outward normal, closest boundary point, margin)`` where margin is
  how much farther the second-nearest edge is (small margin: the normal is ambiguous).
  """
  p, yaw, q = np.asarray(p, np.float64), np.asarray(yaw, np.float64), np.asarray(q, np.float64)
  c, s = np.cos(yaw)[..., None], np.sin(yaw)[..., None]
  ex, ey = np.concatenate([c, s], -1), np.concatenate([-s, c], -1)  # parcel axes in the world
  local = np.array([[h, h], [-h, h], [-h, -h], [h, -h]])  # counter-clockwise
  corners = p[..., None, :] + local[:, :1] * ex[..., None, :] + local[:, 1:] * ey[..., None, :]
  a, b = corners, np.roll(corners, -1, axis=-2)  # edges a -> b
  ab = b - a
  t = np.clip(np.sum((q[..., None, :] - a) * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
  closest = a + t[..., None] * ab
  dist = np.linalg.norm(q[..., None, :] - closest, axis=-1)  # (..., 4)
  cross = ab[..., 0] * (q[..., None, 1] - a[..., 1]) - ab[..., 1] * (q[..., None, 0] - a[..., 0])
  inside = np.all(cross >= 0, -1)
  k = np.argmin(dist, -1)
  d = np.take_along_axis(dist, k[..., None], -1)[..., 0]
  cl = np.take_along_axis(closest, k[..., None, None], -2)[..., 0, :]
  edge_n = np.stack([ab[..., 1], -ab[..., 0]], -1) / np.linalg.norm(ab, axis=-1)[..., None]
  n_in = np.take_along_axis(edge_n, k[..., None, None], -2)[..., 0, :]
  with np.errstate(invalid="ignore", divide="ignore"):
    n_out = (q - cl) / d[..., None]
  normal = np.where(inside[..., None], n_in, n_out)
  margin = np.sort(dist, -1)[..., 1] - d
  return np.where(inside, -d, d), normal, cl, margin


def c_contacts(m, d):
  """Set of frozenset({geom name, geom name}) of the active contacts of C MjData ``d``."""
  return {frozenset((m.geom(c.geom1).name, m.geom(c.geom2).name)) for c in d.contact[:d.ncon]}


# ---------------------------------------------------------------------------------------------
# contract: random episode, determinism, vmap, retrace


def test_random_episode_contract(kit: EnvKit):
  env, ep = kit.env, kit.episode()
  assert env.action_size == 2
  scales = env.config.reward.scales
  obs_size = env.observation_size  # (a property that traces reset: read it once)
  for t, s in enumerate(ep.states):
    assert s.obs.shape == (BATCH, obs_size) and s.obs.dtype == jnp.float32
    assert s.reward.shape == (BATCH,) and s.done.shape == (BATCH,)
    assert_tree_finite(s, f"{kit.name} step {t}")
    # the reward is the scaled sum of the logged unscaled terms
    total = sum(scales[k] * np.asarray(s.metrics[f"reward/{k}"]) for k in scales)
    np.testing.assert_allclose(np.asarray(s.reward), total, rtol=1e-5, atol=1e-6)
  # the physics really ran: every robot travelled under its random actions (about 0.6 m of
  # path at the actions' mean speed), and the state moves on at every step
  robots = np.stack([poses(env, s.data)[2] for s in ep.states])  # (T + 1, B, 2)
  assert np.all(np.linalg.norm(np.diff(robots, axis=0), axis=-1).sum(0) > 0.2)
  assert np.all(np.linalg.norm(np.diff(robots, axis=0), axis=-1) > 0)
  assert np.all(np.abs(np.asarray(ep.states[-1].data.qvel)).max(-1) > 1e-3)
  # the observation follows the state: the robot-to-parcel block is the pose difference
  p, _, r = poses(env, ep.states[-1].data)
  rel = np.asarray(ep.states[-1].obs)[:, env.obs_layout["parcel_rel"]]
  np.testing.assert_allclose(rel, p - r, atol=1e-5)


def test_reset_is_a_function_of_the_key(kit: EnvKit):
  ep = kit.episode()
  again = kit.reset(ep.keys)
  assert_trees_equal(again, ep.states[0])
  assert_trees_equal(kit.step(again, ep.actions[0]), ep.states[1])
  other = kit.reset(jax.random.split(jax.random.PRNGKey(12345), BATCH))
  for s in (ep.states[0], other):  # the starts within a batch all differ
    p, _, r = poses(kit.env, s.data)
    assert np.all(np.linalg.norm(p[:, None] - p[None], axis=-1)[~np.eye(BATCH, dtype=bool)] > 1e-4)
    assert np.all(np.linalg.norm(r[:, None] - r[None], axis=-1)[~np.eye(BATCH, dtype=bool)] > 1e-4)
  p0, _, r0 = poses(kit.env, ep.states[0].data)
  p1, _, r1 = poses(kit.env, other.data)
  assert np.all(np.linalg.norm(p0 - p1, axis=-1) > 1e-4)
  assert np.all(np.linalg.norm(r0 - r1, axis=-1) > 1e-4)


def test_vmapped_step_equals_single_steps(kit: EnvKit):
  ep = kit.episode()
  t = EPISODE_STEPS // 2  # mid-episode: velocities and (often) contacts are non-trivial
  state, action = ep.states[t], ep.actions[t]
  batched = ep.states[t + 1]
  traced = kit.traces["step_one"]
  for i in range(BATCH):
    single = kit.step_one(host_index(state, i), np.asarray(action)[i])
    la = jax.tree_util.tree_leaves_with_path(single)
    lb = jax.tree.leaves(host_index(batched, i))
    for (path, x), y in zip(la, lb):
      key = jax.tree_util.keystr(path)
      # The state that carries the episode on (qpos, qvel, obs, reward, ...) must agree to
      # float32 noise. The solver's derived forces and accelerations are looser: a 4-iteration
      # Newton solve amplifies summation-order noise (batched vs single), to ~1e-3 N with the
      # corridor's geom-pair cap (its state still agrees to ~3e-6).
      derived = key.startswith(".data") and not any(
          f".data.{k}" == key for k in ("qpos", "qvel", "time", "ctrl", "act"))
      tol = dict(rtol=1e-3, atol=1e-2) if derived else dict(rtol=VMAP_TOL, atol=VMAP_TOL)
      np.testing.assert_allclose(np.asarray(x), np.asarray(y), **tol,
                                 err_msg=f"env {i} {key}")
  assert kit.traces["step_one"] <= max(traced, 1), "the single step retraced"


def test_no_retrace_after_two_calls(kit: EnvKit):
  ep = kit.episode()
  # 2 resets and 20 steps traced no more than the first two calls did; in fact once each, as
  # `base.strong_types` keeps weak types out of the states (a weak leaf retraces call two)
  assert kit.traces["reset"] == ep.traces_after_two["reset"] == 1
  assert kit.traces["step"] == ep.traces_after_two["step"] == 1
  # ... and neither do new keys, new actions, or stepping a state from a later step
  s = kit.reset(jax.random.split(jax.random.PRNGKey(7), BATCH))
  s = kit.step(s, -ep.actions[0])
  kit.step(ep.states[-1], ep.actions[-1])
  assert kit.traces["reset"] == ep.traces_after_two["reset"]
  assert kit.traces["step"] == ep.traces_after_two["step"]


# ---------------------------------------------------------------------------------------------
# MJX against C MuJoCo


def _spot(env):
  """A free point inside the start room or corridor, away from the map's edge."""
  lay = env.layout
  if env.kind == "room":
    return np.asarray(lay.parcel_start, np.float64)
  z = lay.zone_center(env.config.start_zone)
  u = field_dir(env, z)
  axis = np.where(np.arange(2) == np.argmax(np.abs(u)), np.sign(u), 0.0)
  return z + 0.4 * axis  # along the corridor (u itself may lean towards a wall), into it


def _nearest_wall(env, xy):
  """(unit axis direction (2,), distance from ``xy`` to that wall face) of the nearest wall."""
  lay = env.layout
  h = lay.shape[0]
  best = None
  for dvec in ((1, 0), (-1, 0), (0, 1), (0, -1)):
    for k in range(1, 200):
      q = xy + np.asarray(dvec) * k * 0.5 * lay.cell
      r, c = lay.xy_to_cell(q)
      if not (0 <= r < h and 0 <= c < lay.shape[1]) or lay.walls[r, c]:
        face = {(1, 0): c * lay.cell, (-1, 0): (c + 1) * lay.cell,
                (0, 1): (h - r - 1) * lay.cell, (0, -1): (h - r) * lay.cell}[dvec]
        dist = abs(face - xy[0 if dvec[1] == 0 else 1])
        if best is None or dist < best[1]:
          best = (np.asarray(dvec, np.float64), dist)
        break
  return best


def _scenario(env, case):
  """Parcel xy, yaw, robot xy and action of a named MJX-vs-C case."""
  h, rad = env.spec.parcel_half, env.spec.robot_radius
  spot = _spot(env)
  if case == "push":  # robot 3 mm behind a yawed parcel, off its centre line, driving into it
    yaw = 0.3
    u = field_dir(env, spot)
    robot = np.asarray(_push_point(f32(spot), f32(yaw), h, f32(u), rad, 0.003, 0.02), np.float64)
    action = u + 0.2 * np.array([-u[1], u[0]])
    return spot, yaw, robot, action
  # "wall": parcel 2 mm off the nearest wall (flush), robot 3 mm behind it pushing it there
  dvec, dist = _nearest_wall(env, spot)
  parcel = spot + dvec * (dist - h - 0.002)
  robot = parcel - dvec * (h + rad + 0.003)
  return parcel, 0.0, robot, dvec


@pytest.mark.parametrize("case", ["push", "wall"])
@pytest.mark.parametrize("name", ["room-L1", "corridor-L1", "corridor-L2"])  # the three maps
def test_mjx_matches_c_mujoco(kits, name, case):
  kit = kits[name]
  env = kit.env
  parcel, yaw, robot, action = _scenario(env, case)
  # a reset state (what `make_data` builds: zero velocities and controls) with the case's poses
  state = host_index(kit.episode().states[0], 0)
  sc = env.scene
  qpos = state.data.qpos.copy()
  qpos[sc.parcel_qpos] = [parcel[0], parcel[1], yaw]
  qpos[sc.robot_qpos[env.active]] = robot
  state = state.replace(data=state.data.replace(qpos=qpos))
  a = f32(action)

  m = env.scene.mj_model  # the generated scene, solver settings included
  d = mujoco.MjData(m)
  d.qpos[:] = qpos
  mujoco.mj_forward(m, d)
  assert not c_contacts(m, d), "the case must start out of contact"
  ctrl = np.zeros(m.nu)
  a32 = np.clip(np.asarray(a), -1, 1).astype(np.float32)
  ctrl[2 * env.active:2 * env.active + 2] = a32 * np.float32(env.spec.max_speed)
  d.ctrl[:] = ctrl

  seen = set()
  substeps = env._substeps
  assert 20 % substeps == 0
  traced = kit.traces["step_one"]
  flags, contact_block = [], env.obs_layout["contact"]
  for _ in range(20 // substeps):  # 20 physics steps in env steps of `substeps` each
    state = kit.step_one(state, a)
    for _ in range(substeps):
      mujoco.mj_step(m, d)
      seen |= c_contacts(m, d)
    np.testing.assert_allclose(np.asarray(state.data.qpos), d.qpos, atol=QPOS_TOL, rtol=0)
    np.testing.assert_allclose(np.asarray(state.data.qvel), d.qvel, atol=QVEL_TOL, rtol=0)
    flags.append(float(np.asarray(state.obs)[contact_block][0]))
  assert kit.traces["step_one"] <= max(traced, 1), "the hand-made state retraced the step"
  # the case is what it says: the robot pushed the parcel, against a wall in the wall case only
  assert frozenset({"robot0", "parcel"}) in seen, seen
  parcel_wall = any("parcel" in pair and any(g.startswith("wall") for g in pair) for pair in seen)
  assert parcel_wall == (case == "wall"), seen
  # the parcel was really pushed, and the env's geometric contact flag saw the push
  assert np.linalg.norm(d.qpos[env.scene.parcel_qpos[:2]] - parcel) > (0.01 if case == "push"
                                                                        else 1e-3)
  assert flags[-1] == 1.0 and sum(flags) >= len(flags) - 1


# ---------------------------------------------------------------------------------------------
# lessons: start distributions


def test_starts_satisfy_lesson(kit: EnvKit):
  env = kit.env
  cfg, st, spec, lay = env.config, env.config.start, env.spec, env.layout
  h, rad = spec.parcel_half, spec.robot_radius
  keys = jax.random.split(jax.random.PRNGKey(99), START_KEYS).reshape(-1, BATCH, 2)
  # in batches of BATCH: the compiled reset serves, no new compile for a wider batch
  s = jax.tree.map(lambda *x: np.concatenate(x), *[jax.device_get(kit.reset(k)) for k in keys])
  p, yaw, r = poses(env, s.data)
  assert np.all(np.abs(yaw) <= st.max_yaw + 1e-6)
  assert np.all(np.asarray(s.data.qvel) == 0)
  gap = brute_box(p, yaw, h, r)[0] - rad  # robot disc to parcel boundary
  u = field_dir(env, p)
  along = np.sum((r - p) * u, -1)
  lateral = np.abs((r - p)[:, 0] * u[:, 1] - (r - p)[:, 1] * u[:, 0])
  jitter = 0.25 * lay.cell * np.sqrt(2.0)  # `PushEnv.pick` jitters cell centres by a quarter cell

  # nothing overlaps anything: C MuJoCo's collision finds no contact at any start, and the
  # robot's wall clearance (the env's own lookup) leaves room for its radius
  m = env.scene.mj_model
  d = mujoco.MjData(m)
  for i in range(START_KEYS):
    d.qpos[:] = np.asarray(s.data.qpos[i])
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    assert d.ncon == 0, f"start {i} overlaps: {c_contacts(m, d)}"
  clear = np.asarray(_lookup(env.fields.clearance, env.fields.cell, f32(r)))
  assert np.all(clear >= rad), clear.min()
  assert np.all(gap > 0)

  if env.kind == "room":
    for xy in (p, r):  # both in the room (region component) holding P
      rc = lay.xy_to_cell(xy)
      assert np.all(env.room_mask[rc[:, 0], rc[:, 1]])
    if cfg.lesson in (1, 2):
      assert np.all(np.linalg.norm(p - lay.parcel_start, axis=-1) <= st.parcel_radius + jitter)
    if cfg.lesson == 1:  # pushing-ready: just behind the parcel, on the push line
      assert np.all(gap >= cfg.push_gap - 1e-4)
      assert np.all(gap <= cfg.push_gap + st.ready_gap + 1e-4), gap.max()
      assert np.all(along < -h)
      assert np.all(lateral <= st.ready_lateral + 1e-4)
    elif cfg.lesson == 2:
      dist = np.linalg.norm(r - p, axis=-1)
      assert np.all((dist >= st.far_min - 1e-5) & (dist <= st.far_max + 1e-5)), (dist.min(),
                                                                                  dist.max())
    else:
      goal = lay.target
      assert np.all(np.linalg.norm(p - goal, axis=-1) >= st.min_goal_dist - 1e-5)
      assert np.all(np.linalg.norm(r - p, axis=-1) >= spec.parcel_radius + rad + st.clear_margin
                    - 1e-5)
      # lesson 3 covers the room: starts reach far from P and from one another
      assert np.linalg.norm(p - lay.parcel_start, axis=-1).max() > 1.5
  else:
    centre = lay.zone_center(cfg.start_zone)
    assert np.all(np.abs(p - centre) <= st.jitter + 1e-5)
    assert np.all(along < -h)  # behind the parcel w.r.t. the field direction ...
    assert np.all(lateral <= 1e-4)  # ... on the push line through its centre
    assert np.all((gap >= st.backoff_min - 1e-4) & (gap <= st.backoff_max + 1e-4))
    assert gap.max() - gap.min() > 0.5 * (st.backoff_max - st.backoff_min)  # spread out


# ---------------------------------------------------------------------------------------------
# geometry (relay_mjx/envs/geometry.py)


def test_box_signed_distance_matches_brute_force():
  rng = np.random.default_rng(0)
  n, h = 4000, 0.15
  p = rng.uniform(-1, 1, (n, 2))
  yaw = rng.uniform(-np.pi, np.pi, n)
  q = p + rng.uniform(-0.4, 0.4, (n, 2))  # inside, near and far from the square
  d, normal, closest = (np.asarray(x) for x in _box_signed_distance(f32(p), f32(yaw), h, f32(q)))
  rd, rn, rc, margin = brute_box(p, yaw, h, q)
  assert (rd < 0).sum() > 100 and (rd > 0).sum() > 100
  np.testing.assert_allclose(d, rd, atol=GEOM_TOL)
  np.testing.assert_allclose(closest, rc, atol=GEOM_TOL)
  # the normal is ambiguous on the boundary and, inside, on the diagonals (two nearest faces)
  ok = (np.abs(rd) > 1e-3) & ((rd > 0) | (margin > 1e-3))
  assert ok.mean() > 0.9
  np.testing.assert_allclose(normal[ok], rn[ok], atol=1e-4)
  # the contact helper is the same distance less the radius
  touching, gap, _ = _robot_parcel_contact(f32(q), 0.08, f32(p), f32(yaw), h, 0.01)
  np.testing.assert_allclose(np.asarray(gap), rd - 0.08, atol=GEOM_TOL)
  far = np.abs(rd - 0.08 - 0.01) > 1e-4
  np.testing.assert_array_equal(np.asarray(touching)[far], (rd - 0.08 <= 0.01)[far])


@pytest.mark.parametrize("lateral", [0.0, 0.05])
def test_push_point_is_behind_on_the_push_line(lateral):
  rng = np.random.default_rng(1)
  n, h, rad = 2000, 0.15, 0.08
  p = rng.uniform(-2, 2, (n, 2))
  yaw = rng.uniform(-np.pi, np.pi, n)
  ang = rng.uniform(-np.pi, np.pi, n)
  u = np.stack([np.cos(ang), np.sin(ang)], -1)
  gap = rng.uniform(0.0, 0.3, n)
  x = np.asarray(_push_point(f32(p), f32(yaw), h, f32(u), rad, f32(gap), lateral), np.float64)
  rel = x - p
  along = np.sum(rel * u, -1)
  side = u[:, 0] * rel[:, 1] - u[:, 1] * rel[:, 0]  # left of u is positive
  np.testing.assert_allclose(side, lateral, atol=GEOM_TOL)  # on the (shifted) line through p
  assert np.all(along < -h)  # behind the parcel
  # the disc is exactly `gap` off the boundary, whatever the yaw (float64 brute force)
  np.testing.assert_allclose(brute_box(p, yaw, h, x)[0] - rad, gap, atol=GEOM_TOL)


def test_contact_flag_matches_c_mujoco(room1):
  """The geometric contact flag of `PushEnv.geometry` against C MuJoCo's contact list."""
  env = room1.env
  h, rad, tol = env.spec.parcel_half, env.spec.robot_radius, env.config.contact_tol
  rng = np.random.default_rng(2)
  n = 96
  p = np.tile(np.asarray(env.layout.parcel_start), (n, 1)) + rng.uniform(-0.1, 0.1, (n, 2))
  yaw = rng.uniform(-np.pi, np.pi, n)
  # a boundary point (face, position along it) and its outward normal; the disc centre sits
  # `rad + gap` out along the normal, so `gap` is its exact distance to the boundary
  face = rng.integers(0, 4, n)
  t = rng.uniform(-h, h, n)
  nl = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], np.float64)[face]
  bl = nl * h + np.stack([-nl[:, 1], nl[:, 0]], -1) * t[:, None]
  gap = np.where(np.arange(n) % 2 == 0, rng.uniform(-0.02, -0.002, n),  # overlapping
                 rng.uniform(tol + 0.005, 0.1, n))  # clear (also of the flag's tolerance)
  c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
  rotate = lambda v: np.concatenate([c * v[:, :1] - s * v[:, 1:], s * v[:, :1] + c * v[:, 1:]], -1)
  robot = p + rotate(bl) + rotate(nl) * (rad + gap)[:, None]

  flag_of = jax.jit(jax.vmap(lambda pp, yy, rr: env.geometry(env.make_data(pp, yy, rr[None]),
                                                              jnp.int32(0))))
  g = flag_of(f32(p), f32(yaw), f32(robot))
  flag = np.asarray(g["touching"])
  np.testing.assert_allclose(np.asarray(g["gap"]), gap, atol=GEOM_TOL)

  m = env.scene.mj_model
  d = mujoco.MjData(m)
  c_touch = np.zeros(n, bool)
  for i in range(n):
    d.qpos[:] = 0.0
    d.qpos[env.scene.parcel_qpos] = [p[i, 0], p[i, 1], yaw[i]]
    d.qpos[env.scene.robot_qpos[env.active]] = robot[i]
    mujoco.mj_kinematics(m, d)
    mujoco.mj_collision(m, d)
    c_touch[i] = frozenset({"robot0", "parcel"}) in c_contacts(m, d)
  assert c_touch.sum() == n // 2
  np.testing.assert_array_equal(flag, c_touch)
  np.testing.assert_array_equal(flag, gap <= tol)


# ---------------------------------------------------------------------------------------------
# the training wrapper


class _Wrapped:
  """`TrainingEnv` around the room lesson-3 env, jitted once per session."""

  length = 5

  def __init__(self, kit: EnvKit):
    self.kit = kit
    self.env = TrainingEnv(kit.env, episode_length=self.length)
    self.reset = jax.jit(self.env.reset)
    self.step = jax.jit(self.env.step)


@pytest.fixture(scope="session")
def wrapped(kits):
  return _Wrapped(kits["room-L3"])


def _inner(state, kit):
  """The state the wrapped env sees (without the wrapper's bookkeeping)."""
  keys = kit.episode().states[0].info.keys()
  return state.replace(info={k: v for k, v in state.info.items() if k in keys})


def test_training_env_truncates_and_resets_fresh(wrapped):
  w, kit = wrapped, wrapped.kit
  s0 = w.reset(jax.random.split(jax.random.PRNGKey(5), BATCH))
  actions = jax.random.uniform(jax.random.PRNGKey(6), (3 * w.length, BATCH, 2), minval=-1,
                               maxval=1)
  states = [s0]
  for a in actions:
    states.append(w.step(states[-1], a))
  starts = [poses(kit.env, s0.data)]
  traced = kit.traces["step"]
  for t in range(1, len(states)):
    s, prev = states[t], states[t - 1]
    assert_tree_finite(s, f"wrapped step {t}")
    assert np.all(np.asarray(s.metrics["success"]) == 0)  # 5 random steps never deliver
    ends = t % w.length == 0
    np.testing.assert_array_equal(np.asarray(s.done), float(ends))
    np.testing.assert_array_equal(np.asarray(s.info["truncation"]), float(ends))
    np.testing.assert_array_equal(np.asarray(s.info["steps"]), 0.0 if ends else t % w.length)
    # terminal_obs is what the inner env's step produced, before any reset replaced it
    inner = kit.step(_inner(prev, kit), actions[t - 1])
    np.testing.assert_allclose(np.asarray(s.info["terminal_obs"]), np.asarray(inner.obs),
                               atol=1e-5)
    np.testing.assert_allclose(np.asarray(s.reward), np.asarray(inner.reward), atol=1e-5)
    if not ends:
      np.testing.assert_array_equal(np.asarray(s.obs), np.asarray(s.info["terminal_obs"]))
      continue
    np.testing.assert_array_equal(np.asarray(s.info["episode_length"]), float(w.length))
    ret = sum(np.asarray(states[k].reward) for k in range(t - w.length + 1, t + 1))
    np.testing.assert_allclose(np.asarray(s.info["episode_return"]), ret, atol=1e-5)
    # a fresh start: the inner env's reset from the next key of the episode's rng ...
    k_reset = _next_reset_key(prev.info["rng"])
    fresh = kit.reset(k_reset)
    np.testing.assert_array_equal(np.asarray(s.data.qpos), np.asarray(fresh.data.qpos))
    # the poses bit for bit; the observation computed from them inside the step's program and
    # in the reset's own may round differently (XLA fuses the two programs differently: with
    # its CPU fusion emitters off, as the suite compiles, 29 of 824 entries differ by ~1e-6)
    np.testing.assert_allclose(np.asarray(s.obs), np.asarray(fresh.obs), rtol=0, atol=1e-5)
    assert np.all(np.asarray(s.data.qvel) == 0)
    assert not np.allclose(np.asarray(s.obs), np.asarray(s.info["terminal_obs"]))
    # ... unlike every start before it (no cached first state)
    new = poses(kit.env, s.data)
    for old in starts:
      assert np.all(np.linalg.norm(new[0] - old[0], axis=-1) > 1e-3)
      assert np.all(np.linalg.norm(new[2] - old[2], axis=-1) > 1e-3)
    starts.append(new)
  assert len(starts) == 4
  assert kit.traces["step"] <= max(traced, 1), "the unwrapped states retraced the env step"


@pytest.mark.parametrize("bad", ["nan", "blow-up"])
def test_training_env_resets_nonfinite_physics(wrapped, bad):
  w = wrapped
  s = w.reset(jax.random.split(jax.random.PRNGKey(8), BATCH))
  a = jnp.full((BATCH, 2), 0.5, jnp.float32)  # (a weakly typed action would retrace the step)
  s = w.step(s, a)
  # "nan": the state itself is broken; "blow-up": finite, but the next physics step overflows
  qvel = np.array(s.data.qvel)
  qvel[0] = np.nan if bad == "nan" else 1e30
  planted = s.replace(data=s.data.replace(qvel=qvel))
  n = w.step(planted, a)
  nonfinite = np.asarray(n.metrics["nonfinite"])
  np.testing.assert_array_equal(nonfinite, [1.0] + [0.0] * (BATCH - 1))
  np.testing.assert_array_equal(np.asarray(n.done), nonfinite)
  assert np.asarray(n.reward)[0] == 0.0
  assert np.asarray(n.info["truncation"])[0] == 0.0 and np.asarray(n.info["steps"])[0] == 0.0
  assert np.all(np.asarray(n.info["steps"])[1:] == 2.0)  # the others go on
  assert_tree_finite(n.data, "next physics state")
  assert_tree_finite(n.obs, "next observation")
  if bad == "blow-up":  # the observation of the ending step comes from the last finite state
    assert np.isfinite(np.asarray(n.info["terminal_obs"])).all()
  n2 = w.step(n, a)  # and the episode goes on from its fresh start
  assert_tree_finite(n2.data, "the step after")
  assert np.all(np.asarray(n2.metrics["nonfinite"]) == 0)


# ---------------------------------------------------------------------------------------------
# the heuristic pusher


def test_heuristic_solves_room_lesson_1(room1):
  env = room1.env
  # runtime-bound rollouts (to the last success, at most 250 steps): XLA's default level, not
  # the suite's 0 (tests/conftest.py), at which this test ran slower on a 2-core CPU
  res = evaluate_policy(env, make_heuristic(env), jax.random.PRNGKey(0), episodes=32,
                        compiler_options=RUN_FAST)
  assert res["success"].shape == (32,)
  assert np.all(res["nonfinite"] == 0)
  assert res["success"].mean() >= 0.8, res["success"].mean()
  # a success ends the episode early
  assert np.all(res["length"][res["success"] > 0] < env.config.episode_length)


def test_contact_bonus_gated_on_progress_pays_only_moving_pushes(room1):
  """``reward.contact_min_progress``: the contact term is paid only on steps of effective
  contact whose progress exceeds the gate; unset, on every step of effective contact. The gate
  changes the reward alone, never the dynamics or the observation."""
  gate = 0.02  # m per step: near the heuristic's pushing speed, so that some pushes fall short
  gated = relay_mjx.make_env("room", lesson=1, reward={"contact_min_progress": gate})
  base = room1.env
  policy = make_heuristic(gated)
  step_g = jax.jit(jax.vmap(gated.step))
  keys = jax.random.split(jax.random.PRNGKey(3), 8)
  sg, sb = room1.reset(keys), room1.reset(keys)
  paid, effective, progress, rewards = [], [], [], []
  for _ in range(40):
    a = policy(sg.obs)
    sg, sb = step_g(sg, a), room1.step(sb, a)
    np.testing.assert_array_equal(np.asarray(sg.obs), np.asarray(sb.obs))
    paid.append(np.asarray(sg.metrics["reward/contact"]))
    effective.append(np.asarray(sb.metrics["reward/contact"]))
    progress.append(np.asarray(sb.metrics["reward/progress"]))
    rewards.append(np.asarray(sb.reward - sg.reward))
  paid, effective, progress = map(np.stack, (paid, effective, progress))
  np.testing.assert_array_equal(paid, effective * (progress > gate))
  assert paid.sum() > 0 and (effective - paid).sum() > 0  # both kinds of step occurred
  scale = base.config.reward.scales.contact
  np.testing.assert_allclose(np.stack(rewards), scale * (effective - paid), atol=1e-5)


def test_make_env_rejects_unknown_options_by_name():
  import relay_mjx
  with pytest.raises(KeyError, match="'episode_lenght'; did you mean episode_length"):
    relay_mjx.make_env("room", episode_lenght=3)
  with pytest.raises(KeyError, match="'scene.robot_radus'; did you mean scene.robot_radius"):
    relay_mjx.make_env("corridor", scene={"robot_radus": 0.1})
  with pytest.raises(ValueError, match="unknown env kind 'hallway'"):
    relay_mjx.make_env("hallway")


def _wall_contact_depths(env, qpos):
  """Per state: the smallest signed distance of the parcel and of robot 0 to any wall (capped
  at 5 cm), from MJX's own collision pass on ``env``'s model."""
  from mujoco import mjx
  mm = env.scene.mj_model
  names = [mm.geom(i).name for i in range(mm.ngeom)]
  wall = jnp.asarray([n.startswith("wall") for n in names])
  movers = [names.index("parcel"), names.index("robot0")]

  def one(q):
    c = mjx.forward(env.scene.mjx_model, env._data0.replace(qpos=q))._impl.contact
    out = []
    for mv in movers:
      sel = (((c.geom[:, 0] == mv) & wall[c.geom[:, 1]])
             | ((c.geom[:, 1] == mv) & wall[c.geom[:, 0]]))
      out.append(jnp.min(jnp.where(sel, c.dist, 0.05)))
    return jnp.minimum(jnp.stack(out), 0.05)
  return np.asarray(jax.jit(jax.vmap(one))(qpos))


@pytest.mark.timeout(300)
@pytest.mark.parametrize("kind,lesson", [("corridor", 2), ("room", 3)])
def test_geom_pair_cap_keeps_every_wall_contact(kind, lesson):
  """MJX's ``max_geom_pairs`` (nearest N pairs per collision type, by bounding spheres) on short
  wall boxes, as the envs default to, drops no contact of the maze or the room: parcel and
  robot find the same deepest wall contact as without the cap, in states placed near walls at
  random (robot and parcel each touching walls in many of them)."""
  cap = relay_mjx.make_env(kind, lesson=lesson)
  assert cap.config.scene.max_geom_pairs > 0 and cap.config.scene.wall_max_cells > 0
  full = relay_mjx.make_env(kind, lesson=lesson, scene=dict(max_geom_pairs=-1))
  assert full.scene.num_walls == cap.scene.num_walls > 4  # more wall pairs than the cap keeps
  lay, sc = full.layout, full.scene
  clr = lay.clearance()
  rng = np.random.default_rng(0)
  n = 256
  q = np.zeros((n, sc.nq), np.float32)
  # cells where a parcel (half side 0.15) or a robot (radius 0.08) may touch a wall
  for cols, jitter, lo, hi in ((sc.parcel_qpos[:2], 0.05, 0.05, 0.25),
                               (sc.robot_qpos[0], 0.02, 0.02, 0.1)):
    near = np.argwhere((clr > lo) & (clr < hi))
    cells = near[rng.integers(len(near), size=n)]
    q[:, cols] = np.array([lay.cell_center(c) for c in cells]) + rng.uniform(-jitter, jitter,
                                                                              (n, 2))
  q[:, sc.parcel_qpos[2]] = rng.uniform(-np.pi, np.pi, n)
  a = _wall_contact_depths(full, jnp.asarray(q))
  b = _wall_contact_depths(cap, jnp.asarray(q))
  touching = a < 0
  assert touching[:, 0].sum() > 20 and touching[:, 1].sum() > 20, touching.sum(0)
  np.testing.assert_array_equal(touching, b < 0)
  np.testing.assert_allclose(a, b, atol=1e-5)
