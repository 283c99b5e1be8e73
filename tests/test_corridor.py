"""The corridor env's training starts (spread along the path), its evaluation env, and the
field-aligned observation frame."""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from relay_mjx.agents.heuristic import make_heuristic
from relay_mjx.envs import geometry as geo
from relay_mjx.envs import make_env
from relay_mjx.maps import fields as F
from relay_mjx.maps.layout import load_map
from relay_mjx.shipped import shipped_dir


@pytest.fixture(scope="module")
def maze_spread():
  return make_env("corridor", lesson=2, start={"spread": 1.0, "robot_anywhere": 0.25})


def test_spread_starts_cover_the_path_and_keep_the_robot_clear(maze_spread):
  env = maze_spread
  keys = jax.random.split(jax.random.PRNGKey(0), 512)
  parcel, yaw, robot = jax.jit(jax.vmap(env._sample_start))(keys)
  d = np.asarray(F.lookup(env.fields.dist[0], env.fields.cell, parcel))
  d_zone = float(F.lookup(env.fields.dist[0], env.fields.cell, env._start_xy))
  # starts from the start zone to near the goal, not only at the zone
  assert d.max() > 0.9 * d_zone and d.min() < 0.25 * d_zone
  assert np.all(d < 0.5 * F.UNREACHABLE)
  clear = np.asarray(F.lookup(env.fields.clearance, env.fields.cell, robot))
  assert np.mean(clear >= env.spec.robot_radius + 0.02) > 0.99
  # the robot never starts inside the parcel
  g = jax.vmap(lambda p, y, r: env.geometry(env.make_data(p, y, env._park.at[0].set(r)),
                                            jnp.int32(0)))(parcel, yaw, robot)
  assert float(np.min(g["gap"])) >= 0.0


def test_start_path_runs_from_the_start_zone_down_the_field(maze_spread):
  env = maze_spread
  path = env.start_path()
  d = np.asarray(F.lookup(env.fields.dist[0], env.fields.cell, jnp.asarray(path, jnp.float32)))
  assert np.linalg.norm(path[0] - np.asarray(env._start_xy)) < 2 * env.layout.cell
  assert np.all(np.diff(d) < 0)  # strictly down the field
  steps = np.linalg.norm(np.diff(path, axis=0), axis=-1)
  assert steps.max() <= np.sqrt(2) * env.layout.cell + 1e-6  # 8-connected cells


def test_evaluation_env_starts_at_the_zone(maze_spread):
  ev = maze_spread.for_evaluation()
  assert ev is not maze_spread and ev.config.start.spread == 0.0
  assert maze_spread.config.start.spread == 1.0  # the training env is unchanged
  plain = make_env("corridor", lesson=2)
  assert plain.for_evaluation() is plain
  keys = jax.random.split(jax.random.PRNGKey(1), 64)
  parcel = jax.vmap(ev._sample_start)(keys)[0]
  jit = ev.config.start.jitter
  assert float(jnp.max(jnp.abs(parcel - ev._start_xy))) <= jit + 1e-6


def test_training_build_evaluates_the_task():
  from relay_mjx.training import config as C
  from relay_mjx.training.loop import build
  cfg = C.load("corridor_l1_noaff")
  env, tenv, _ = build(cfg)
  assert tenv.unwrapped.config.start.spread > 0.0
  assert env.config.start.spread == 0.0


@pytest.mark.parametrize("bad", [{"spread": 1.5}, {"robot_anywhere": -0.1}])
def test_spread_settings_out_of_range_raise(bad):
  with pytest.raises(ValueError, match="start.spread"):
    make_env("corridor", lesson=1, start=bad)


def _rotate_map_text(text: str) -> str:
  """The map turned 90 degrees clockwise (comment lines dropped)."""
  rows = [ln for ln in text.splitlines() if ln and not ln.startswith(";")]
  return "\n".join("".join(r[c] for r in reversed(rows)) for c in range(len(rows[0]))) + "\n"


def test_field_frame_observation_is_the_same_in_a_rotated_corridor():
  """A corridor turned by 90 degrees, the parcel and robot turned with it: in the field frame
  every observation block is unchanged (in the world frame the vectors would turn)."""
  with open(os.path.join(shipped_dir("maps"), "corridor.txt"), encoding="utf-8") as f:
    text = f.read()
  lay_a = load_map(text)
  lay_b = load_map(_rotate_map_text(text))
  h = lay_a.shape[0]
  # A's cell (r, c) is B's (c, H-1-r): world points map as xy_B = R xy_A + t (R: -90 degrees)
  rc = np.array([[5, 10], [20, 40], [3, 60]])
  xa = lay_a.cell_center(rc)
  xb = lay_b.cell_center(np.stack([rc[:, 1], h - 1 - rc[:, 0]], -1))
  rot = np.array([[0.0, 1.0], [-1.0, 0.0]])
  t = xb[0] - rot @ xa[0]
  assert np.allclose(xb, xa @ rot.T + t)
  # the same zones (the rotated map may number them differently)
  za = [lay_a.zone_center(k) for k in (0, 1)]
  zb = [min(range(lay_b.num_zones), key=lambda j: np.linalg.norm(
      lay_b.zone_center(j) - (rot @ z + t))) for z in za]
  a = make_env("corridor", map=lay_a, lesson=1, obs_frame="field")
  b = make_env("corridor", map=lay_b, lesson=1, obs_frame="field", start_zone=zb[0],
               goal_zone=zb[1])
  p = np.asarray(a._start_xy) + np.array([0.4, 0.02])
  yaw = 0.1
  u = F.direction(a.fields.dist[0], a.fields.cell, jnp.asarray(p, jnp.float32))
  r = np.asarray(geo.push_point(jnp.asarray(p, jnp.float32), jnp.float32(yaw),
                                a.spec.parcel_half, u, a.spec.robot_radius, 0.05))

  def obs(env, p, yaw, r):
    data = env.make_data(jnp.asarray(p, jnp.float32), jnp.float32(yaw),
                         env._park.at[0].set(jnp.asarray(r, jnp.float32)))
    return env.observe(env.geometry(data, jnp.int32(0)), jnp.zeros(2))

  oa = obs(a, p, yaw, r)
  ob = obs(b, rot @ p + t, yaw - np.pi / 2, rot @ r + t)
  assert float(jnp.linalg.norm(oa["field_dir"] - jnp.array([1.0, 0.0]))) < 1e-3
  for name in oa:
    np.testing.assert_allclose(np.asarray(oa[name]), np.asarray(ob[name]), atol=2e-3,
                               err_msg=name)
  # and the world frame does see the turn
  wa = obs(make_env("corridor", map=lay_a, lesson=1), p, yaw, r)
  wb = obs(make_env("corridor", map=lay_b, lesson=1, start_zone=zb[0], goal_zone=zb[1]),
           rot @ p + t, yaw - np.pi / 2, rot @ r + t)
  np.testing.assert_allclose(np.asarray(wb["field_dir"]), rot @ np.asarray(wa["field_dir"]),
                             atol=1e-3)
  assert not np.allclose(np.asarray(wa["field_dir"]), np.asarray(wb["field_dir"]), atol=0.1)


def test_field_frame_changes_nothing_the_heuristic_does():
  """The heuristic reads only relative vectors, and the env turns the action back into the world:
  its trajectory is the same in either frame."""
  def run(frame):
    env = make_env("corridor", lesson=1, obs_frame=frame)
    pol = make_heuristic(env)

    @jax.jit
    def roll(key):
      s = env.reset(key)

      def body(s, _):
        s = env.step(s, pol(s.obs))
        return s, s.data.qpos
      return jax.lax.scan(body, s, None, length=40)[1]
    return np.asarray(roll(jax.random.PRNGKey(3)))
  world, field = run("world"), run("field")
  np.testing.assert_allclose(world, field, atol=1e-3)
  assert np.linalg.norm(world[-1, :2] - world[0, :2]) > 0.2  # and the parcel did move


def test_goal_beyond_the_zone_is_a_band_of_room_cells_past_the_mouth():
  from relay_mjx.envs.corridor import beyond_zone
  from relay_mjx.maps.layout import ROOM
  lay = load_map("corridor")
  zone = lay.zone_cells(1)
  band = beyond_zone(lay, zone, 0.35)
  assert len(band) > 0
  assert np.all(lay.region[tuple(band.T)] == ROOM) and not lay.walls[tuple(band.T)].any()
  d = np.min(np.linalg.norm(band[:, None] - zone[None], axis=-1), axis=1) * lay.cell
  assert np.all((d >= 0.35 - 1e-9) & (d < 0.35 + lay.cell + 1e-9))
  # on the far side of zone 1 from the corridor (room B), not back towards zone 0
  assert lay.cell_center(band)[:, 0].min() > lay.zone_center(1)[0]
  with pytest.raises(ValueError, match="beyond the zone"):
    beyond_zone(lay, zone, 50.0)
