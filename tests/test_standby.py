"""The Standby env: its reward and readiness on hand-placed robots, its baseline, its errors."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import RUN_FAST

from relay_mjx.agents.heuristic import make_standby_heuristic
from relay_mjx.envs import make_env
from relay_mjx.training.rollout import evaluate_policy


@pytest.fixture(scope="module")
def env():
  return make_env("standby")


@pytest.fixture(scope="module")
def step_with_waiter_at(env):
  """``waiter_xy`` -> one zero-action step with the parcel and pusher at the start and the
  waiting robot at ``waiter_xy`` (one jitted program for every ``waiter_xy``)."""
  @jax.jit
  def placed(waiter_xy):
    s = env.reset(jax.random.PRNGKey(0))
    q = s.data.qpos
    sc = env.scene
    robots = q[sc.robot_qpos].at[env.active].set(waiter_xy)
    data = env.make_data(q[sc.parcel_qpos[:2]], q[sc.parcel_qpos[2]], robots)
    g = env.standby_geometry(data)
    s = s.replace(data=data, info=dict(s.info, prev_zone_dist=g["zone_dist"]))
    return env.step(s, jnp.zeros(2))
  return lambda waiter_xy: placed(jnp.asarray(waiter_xy, jnp.float32))


def test_reward_ranks_a_robot_on_the_path_below_one_beside_the_zone(env, step_with_waiter_at):
  zone = np.asarray(env._zone_xy[0])
  on_path = zone + np.array([0.5, 0.0])  # just out of the corridor, on the way to T
  beside = zone + np.array([0.3, 0.6])  # in the same room, off the route, near the zone
  a, b = step_with_waiter_at(on_path), step_with_waiter_at(beside)
  assert float(a.metrics["in_way"]) == 1.0 and float(a.metrics["ready"]) == 0.0
  assert float(b.metrics["in_way"]) == 0.0 and float(b.metrics["ready"]) == 1.0
  assert float(a.reward) < float(b.reward)
  # and far away from the zone is worse than beside it, though out of the way
  cells = np.asarray(env._robot_cells[0])
  far = cells[np.argmax(np.linalg.norm(cells - zone, axis=-1))]
  c = step_with_waiter_at(far)
  assert float(c.metrics["ready"]) == 0.0 and float(c.reward) < float(b.reward)


def test_the_baseline_waits_where_the_zero_policy_does_not(env):
  key = jax.random.PRNGKey(1)
  # runtime-bound rollouts (to the last handover, ~70 steps): XLA's default level, not the
  # suite's 0 (tests/conftest.py), at which this test ran slower on a 2-core CPU
  heuristic = make_standby_heuristic(env)
  # one rollout (one compile): the first 32 episodes run the baseline, the last 32 stay still
  both = evaluate_policy(env, lambda o: heuristic(o).at[32:].set(0.0), key, 64,
                         compiler_options=RUN_FAST)
  base, idle = ({k: v[:32] for k, v in both.items()}, {k: v[32:] for k, v in both.items()})
  # the handover happens in every episode (the pusher is not blocked) ...
  assert np.all(base["length"] < env.config.episode_length)
  # ... and the baseline is ready for it far more often than a robot that stays where it starts
  assert base["success"].mean() >= 0.75
  assert base["success"].mean() > idle["success"].mean() + 0.4


def _standby_obs(env, **blocks):
  """One standby observation with the named blocks set (the rest zero)."""
  lay = env.obs_layout
  obs = np.zeros(env.observation_size, np.float32)
  for k, v in blocks.items():
    obs[lay[k]] = v
  return jnp.asarray(obs)


def test_the_baseline_slides_along_the_route_to_a_zone_beyond_it(env):
  """The zone lies straight across the route from the robot (its field points down, into a
  route running east-west below): the baseline neither stands still nor crosses near the
  parcel, but slides along the route towards the zone's side; with the parcel far off and the
  zone out of reach it follows the field straight across."""
  act = make_standby_heuristic(env)
  r = env.config.radius
  across = dict(zone_dir=[0.0, -1.0], zone_dist=[1.2 * r], route_dir=[1.0, 0.0],
                route_rel=[0.3, -0.45])  # the route just below, the zone below it
  west, east = ([-0.4, -1.0], [0.4, -1.0])  # zone_rel: the zone a little west / east
  near = dict(parcel_rel=[0.5, -0.5])
  a_w = np.asarray(act(_standby_obs(env, **across, **near, zone_rel=west)))
  a_e = np.asarray(act(_standby_obs(env, **across, **near, zone_rel=east)))
  assert a_w[0] < -0.1 and a_e[0] > 0.1  # along the route, to the zone's side
  assert a_w[1] >= 0.0 and a_e[1] >= 0.0  # never into the route near the parcel
  far = np.asarray(act(_standby_obs(env, **across, parcel_rel=[3.0, 0.0], zone_rel=west)))
  np.testing.assert_allclose(far, [0.0, -1.0], atol=1e-6)  # on its way: down the field
  # within the zone's radius it keeps off the route even with the parcel far off
  wait = dict(across, zone_dist=[0.9 * r])
  a = np.asarray(act(_standby_obs(env, **wait, parcel_rel=[3.0, 0.0], zone_rel=west)))
  assert a[1] >= 0.0


def test_each_task_waits_at_its_own_zone_in_its_own_room():
  env = make_env("standby", tasks=((-1, 0, 1), (0, 1, -1)))
  lay = env.layout
  starts = jax.vmap(env._sample_start)(jax.random.split(jax.random.PRNGKey(0), 256))
  task, parcel, waiter = (np.asarray(x) for x in (starts[0], starts[1], starts[4]))
  assert set(task.tolist()) == {0, 1}
  for t, zone in ((0, 0), (1, 1)):
    near = np.linalg.norm(parcel[task == t] - (lay.parcel_start if t == 0 else
                                               lay.zone_center(0)), axis=-1)
    assert near.max() < 0.1  # entry: the parcel starts at P; exit: at zone 0
  # entry: the waiting robot starts in P's room, west of the corridor; exit: beyond it, east
  mouth = lay.zone_center(0)[0]
  assert np.all(waiter[task == 0][:, 0] < mouth) and np.all(waiter[task == 1][:, 0] > mouth)
  # the observation tells the task apart only through geometry: the zone it is drawn to
  s = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(1), 64))
  zone_rel = np.asarray(s.obs[:, env.obs_layout["zone_rel"]]) + np.asarray(
      s.data.qpos[:, env.scene.robot_qpos[env.active]])
  t = np.asarray(s.info["task"])
  np.testing.assert_allclose(zone_rel[t == 0], np.broadcast_to(lay.zone_center(0), (
      (t == 0).sum(), 2)), atol=0.06)
  np.testing.assert_allclose(zone_rel[t == 1], np.broadcast_to(lay.zone_center(1), (
      (t == 1).sum(), 2)), atol=0.06)


@pytest.mark.parametrize("bad, match", [
    (dict(tasks=((0, 0, -1),)), "must be different"),
    (dict(tasks=((0, 7, -1),)), "wait=7"),
    (dict(tasks=()), "at least one"),
    (dict(radius=0.0), "radius"),
    (dict(scene=dict(num_robots=1)), "num_robots"),
])
def test_bad_settings_raise_a_clear_error(bad, match):
  with pytest.raises(ValueError, match=match):
    make_env("standby", **bad)
