"""The Standby env: its reward and readiness on hand-placed robots, its baseline, its errors."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from relay_mjx.agents.heuristic import make_standby_heuristic
from relay_mjx.envs import make_env
from relay_mjx.training.rollout import evaluate_policy


@pytest.fixture(scope="module")
def env():
  return make_env("standby")


def _step_with_waiter_at(env, waiter_xy):
  """One zero-action step with the parcel and pusher at the start and the waiting robot at
  ``waiter_xy`` -> the resulting state."""
  s = env.reset(jax.random.PRNGKey(0))
  q = s.data.qpos
  sc = env.scene
  robots = q[sc.robot_qpos].at[env.active].set(jnp.asarray(waiter_xy, jnp.float32))
  data = env.make_data(q[sc.parcel_qpos[:2]], q[sc.parcel_qpos[2]], robots)
  g = env.standby_geometry(data)
  s = s.replace(data=data, info=dict(s.info, prev_zone_dist=g["zone_dist"]))
  return jax.jit(env.step)(s, jnp.zeros(2))


def test_reward_ranks_a_robot_on_the_path_below_one_beside_the_zone(env):
  zone = np.asarray(env._zone_xy)
  on_path = zone + np.array([0.5, 0.0])  # just out of the corridor, on the way to T
  beside = zone + np.array([0.3, 0.6])  # in the same room, off the route, near the zone
  a, b = _step_with_waiter_at(env, on_path), _step_with_waiter_at(env, beside)
  assert float(a.metrics["in_way"]) == 1.0 and float(a.metrics["ready"]) == 0.0
  assert float(b.metrics["in_way"]) == 0.0 and float(b.metrics["ready"]) == 1.0
  assert float(a.reward) < float(b.reward)
  # and far away from the zone is worse than beside it, though out of the way
  far = np.asarray(env._robot_cells)[np.argmax(np.linalg.norm(
      np.asarray(env._robot_cells) - zone, axis=-1))]
  c = _step_with_waiter_at(env, far)
  assert float(c.metrics["ready"]) == 0.0 and float(c.reward) < float(b.reward)


def test_the_baseline_waits_where_the_zero_policy_does_not(env):
  key = jax.random.PRNGKey(1)
  base = evaluate_policy(env, make_standby_heuristic(env), key, 32)
  idle = evaluate_policy(env, lambda o: jnp.zeros(o.shape[:-1] + (2,)), key, 32)
  # the handover happens in every episode (the pusher is not blocked) ...
  assert np.all(base["length"] < env.config.episode_length)
  # ... and the baseline is ready for it far more often than a robot that stays where it starts
  assert base["success"].mean() >= 0.75
  assert base["success"].mean() > idle["success"].mean() + 0.4


@pytest.mark.parametrize("bad, match", [
    (dict(wait_zone=0), "pusher_zone == wait_zone"),
    (dict(wait_zone=7), "wait_zone=7"),
    (dict(radius=0.0), "radius"),
    (dict(scene=dict(num_robots=1)), "num_robots"),
])
def test_bad_settings_raise_a_clear_error(bad, match):
  with pytest.raises(ValueError, match=match):
    make_env("standby", **bad)
