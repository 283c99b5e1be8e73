"""The heuristic pushers (`relay_mjx.agents.heuristic.PUSHERS`): the wall-sliding one gets round
an obstacle the straight-line one stays stuck behind, and is the same pusher wherever no wall is
in its way."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from relay_mjx import make_env
from relay_mjx.agents.heuristic import PUSHERS, is_noisy, make_pusher
from relay_mjx.agents.policy import heuristic_run, load_any
from relay_mjx.training.config import ConfigError, load, validate

# maps/room.txt: its tall obstacle fills x 1.6-2.0 m, y 1.5-2.3 m; T is at (3.35, 1.95)
PARCEL, ROBOT_BEHIND_OBSTACLE = (2.5, 1.9), (1.3, 1.9)


@pytest.fixture(scope="module")
def env():
  return make_env("room", lesson=3)


def _start(env, parcel, robot):
  s = env.reset(jax.random.PRNGKey(0))
  data = env.make_data(jnp.asarray(parcel, jnp.float32), jnp.float32(0.0),
                       env._park.at[env.active].set(jnp.asarray(robot, jnp.float32)))
  g = env.geometry(data, jnp.int32(0))
  obs = env.flatten(env.observe(g, jnp.zeros(2)))
  return s.replace(data=data, obs=obs, info=dict(s.info, prev_dist=g["dist"],
                                                 prev_reach=g["reach"], frame=env.frame(g)))


def _rollout(env, act, state, steps):
  def body(s, _):
    s = env.step(s, act(s.obs))
    return s, (s.data.qpos, s.metrics["dist_to_goal"])
  return jax.jit(lambda s: jax.lax.scan(body, s, None, steps))(state)[1]


def test_the_wall_pusher_gets_round_an_obstacle_the_straight_one_stays_behind(env):
  start = _start(env, PARCEL, ROBOT_BEHIND_OBSTACLE)
  d0 = float(start.info["prev_dist"])
  rx = env.scene.robot_qpos[env.active, 0]
  (q_s, d_s), (q_w, d_w) = (_rollout(env, make_pusher(n, env), start, 150)
                            for n in ("heuristic", "heuristic_walls"))
  # straight: pressed against the obstacle's left face (x = 1.6) for all 15 s, parcel unmoved
  assert float(jnp.max(q_s[:, rx])) < 1.6 - env.spec.robot_radius + 0.02
  assert float(jnp.min(d_s)) > d0 - 0.02
  # sliding: round the obstacle and the parcel to the target
  assert float(jnp.min(d_w)) < env.config.success_radius


def test_the_two_pushers_act_alike_away_from_walls_and_while_touching_the_parcel(env):
  straight, walls = make_pusher("heuristic", env), make_pusher("heuristic_walls", env)
  lay = env.obs_layout
  rng = np.random.default_rng(0)
  # open floor right of the tall obstacle: no wall within the 0.4 m occupancy patch of a robot
  # at x 2.45-3.6 m, y 1.5-2.6 m
  obs = []
  while len(obs) < 16:
    p, r = rng.uniform((2.7, 1.7), (3.2, 2.3)), rng.uniform((2.45, 1.5), (3.6, 2.6))
    if np.hypot(*(p - r)) > 0.3:  # not inside the parcel
      obs.append(_start(env, p, r).obs)
  obs = jnp.stack(obs)
  assert float(obs[:, lay["occupancy"]].max()) < 0.5
  np.testing.assert_allclose(np.asarray(walls(obs)), np.asarray(straight(obs)), atol=1e-6)
  # pressed against the obstacle's face, heading into it: the two differ, unless the robot
  # touches the parcel (then it is pushing, and a wall beside it must not turn the push)
  stuck = _start(env, PARCEL, (1.6 - env.spec.robot_radius, 1.9)).obs
  assert float(jnp.abs(walls(stuck) - straight(stuck)).max()) > 0.5
  touching = stuck.at[lay["contact"].start].set(1.0)
  np.testing.assert_allclose(np.asarray(walls(touching)), np.asarray(straight(touching)),
                             atol=1e-6)


def test_pushers_are_named_runs_and_residual_bases():
  assert heuristic_run("heuristic_walls:room") == ("heuristic_walls", "room")
  assert heuristic_run("heuristic:corridor") == ("heuristic", "corridor")
  assert heuristic_run("results/policies/room_l3") is None
  assert heuristic_run("nonsense:room") is None
  pol = load_any("heuristic_walls:room")
  assert pol.meta["name"] == "heuristic_walls" and pol.path == "heuristic_walls:room"
  with pytest.raises(ValueError, match="unknown heuristic pusher 'bogus'"):
    make_pusher("bogus", make_env("room", lesson=1))
  cfg = load("room_l3_gen_residual")
  for name in PUSHERS:
    with cfg.unlocked():
      cfg.env.residual = name
    if is_noisy(name):  # a residual's base is a function of the observation
      with pytest.raises(ConfigError, match="without noise"):
        validate(cfg)
    else:
      validate(cfg)
  with cfg.unlocked():
    cfg.env.residual = "bogus"
  with pytest.raises(ConfigError, match="'heuristic', 'heuristic_walls'"):
    validate(cfg)


def test_the_noisy_pusher_is_heuristic_walls_in_its_mean_and_adds_noise_when_sampled(env):
  noisy, walls = make_pusher("heuristic_walls_noisy", env), make_pusher("heuristic_walls", env)
  assert is_noisy("heuristic_walls_noisy") and not is_noisy("heuristic_walls")
  obs = jax.vmap(lambda k: env.reset(k).obs)(jax.random.split(jax.random.PRNGKey(0), 8))
  np.testing.assert_allclose(np.asarray(noisy(obs)), np.asarray(walls(obs)), atol=1e-6)
  key = jax.random.PRNGKey(1)
  np.testing.assert_array_equal(np.asarray(walls.sample(obs, key)), np.asarray(walls(obs)))
  draws = np.asarray(jax.vmap(lambda k: noisy.sample(obs[0], k))(jax.random.split(key, 2000)))
  np.testing.assert_array_equal(draws[0], np.asarray(noisy.sample(obs[0], jax.random.split(
      key, 2000)[0])))  # a key's draw is the same each time
  assert np.abs(draws).max() <= 1.0
  dev = draws - np.asarray(noisy(obs[0]))
  inner = np.abs(draws) < 0.99  # unclipped draws
  assert 0.3 < dev[inner].std() < noisy.noise + 0.02
  pol = load_any("heuristic_walls_noisy:room")
  np.testing.assert_allclose(np.asarray(pol.apply(pol.params, obs)), np.asarray(walls(obs)),
                             atol=1e-6)
  assert not np.allclose(np.asarray(pol.apply_sample(pol.params, obs, key)),
                         np.asarray(walls(obs)))


def test_the_relay_runs_a_named_pusher_in_a_pushing_role(env):
  from relay_mjx import load_map
  from relay_mjx.envs.relay import RelayEnv
  from relay_mjx.relay.route import derive_route
  from relay_mjx.relay.run import _bind_heuristics, trained_skills
  sk = trained_skills("results/policies", dict(room="heuristic_walls", corridor="heuristic",
                                               standby="heuristic"))
  assert sk.sources == dict(room="heuristic_walls", corridor="heuristic", standby="heuristic")
  lay = load_map("corridor")
  relay = RelayEnv(lay, derive_route(lay), sk.configs)
  bound = _bind_heuristics(relay, sk)
  room_leg = next(i for i, l in enumerate(relay.legs) if l.skill == "room")
  lenv = relay.leg_envs[room_leg]
  # the relay's room pusher is heuristic_walls on the leg's observation, not the straight one:
  # the stuck robot of the room map above (an observation reads alike in any room leg), and
  # the leg's own random starts
  stuck = _start(env, PARCEL, (1.6 - env.spec.robot_radius, 1.9)).obs
  obs = jnp.concatenate([stuck[None], jax.vmap(lambda k: lenv.reset(k).obs)(
      jax.random.split(jax.random.PRNGKey(0), 16))])
  got = bound.policies["room"](obs)
  assert float(jnp.abs(got[0] - make_pusher("heuristic", lenv)(obs[0])).max()) > 0.5
  np.testing.assert_allclose(np.asarray(got),
                             np.asarray(make_pusher("heuristic_walls", lenv)(obs)), atol=1e-6)
  with pytest.raises(ValueError, match="heuristic_walls pushes"):
    trained_skills("results/policies", dict(standby="heuristic_walls"))
