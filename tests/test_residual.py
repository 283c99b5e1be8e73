"""Residual policy learning (``env.residual="heuristic"``): the robot moves at the heuristic
pusher's action plus ``residual_scale`` times the policy's, in training, evaluation and the relay
alike."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from relay_mjx import load_map, make_env
from relay_mjx.agents.heuristic import make_heuristic, make_pusher
from relay_mjx.envs.relay import RelayEnv
from relay_mjx.relay.route import derive_route
from relay_mjx.relay.run import ResidualSkill, _bind_heuristics, heuristic_skills
from relay_mjx.training.config import ConfigError, load, validate

STEPS, BATCH = 12, 4


def _rollout(env, act):
  """(qpos, obs) after each of STEPS steps of ``act(obs)``, for BATCH lesson-3 starts."""
  def one(key):
    def body(s, _):
      s = env.step(s, act(s.obs))
      return s, (s.data.qpos, s.obs)
    return jax.lax.scan(body, env.reset(key), None, STEPS)[1]
  return jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(7), BATCH))


@pytest.mark.parametrize("pusher", ["heuristic", "heuristic_walls"])
def test_a_residual_policy_at_zero_is_the_heuristic_step_for_step(pusher):
  plain = make_env("room", lesson=3)
  resid = make_env("room", lesson=3, residual=pusher, residual_scale=0.5)
  assert resid.observation_size == plain.observation_size  # the same observation
  heuristic = make_pusher(pusher, plain)
  q_h, o_h = _rollout(plain, heuristic)
  q_r, o_r = _rollout(resid, lambda obs: jnp.zeros(obs.shape[:-1] + (2,)))
  np.testing.assert_allclose(np.asarray(q_r), np.asarray(q_h), atol=1e-5)
  np.testing.assert_allclose(np.asarray(o_r), np.asarray(o_h), atol=1e-5)
  assert float(jnp.abs(q_h[:, -1] - q_h[:, 0]).max()) > 0.05  # the robots did move
  # a policy's action shifts the heuristic's by residual_scale times it, clipped to [-1, 1]
  obs = o_h[:, 3]
  a = jnp.asarray([[0.4, -0.2], [1.0, 1.0], [-3.0, 0.0], [0.0, 0.0]])
  want = jnp.clip(heuristic(obs) + 0.5 * jnp.clip(a, -1, 1), -1, 1)
  np.testing.assert_allclose(np.asarray(resid.residual_action(obs, a)), np.asarray(want),
                             atol=1e-6)
  np.testing.assert_allclose(np.asarray(plain.residual_action(obs, a)),
                             np.asarray(jnp.clip(a, -1, 1)))


@pytest.mark.parametrize("scale", [0.5, 1.0])  # room_l3_gen_residual_walls_bc_wide: 1.0
def test_the_relay_runs_a_residual_skill_as_it_was_trained(scale):
  lay = load_map("corridor")
  sk = heuristic_skills()
  room_cfg = sk.configs["room"].copy_and_resolve_references()
  room_cfg.residual = "heuristic"
  room_cfg.residual_scale = scale  # the skill's own reach, from its config
  policy = lambda obs: jnp.full(obs.shape[:-1] + (2,), 0.3)  # a stand-in trained policy
  sk = dataclasses.replace(sk, configs=dict(sk.configs, room=room_cfg),
                           policies=dict(sk.policies, room=policy),
                           sources=dict(sk.sources, room="a_residual_policy"))
  env = RelayEnv(lay, derive_route(lay), sk.configs)
  bound = _bind_heuristics(env, sk)
  assert isinstance(bound.policies["room"], ResidualSkill)
  assert _bind_heuristics(env, bound).policies["room"] is bound.policies["room"]  # once
  assert not isinstance(bound.policies["corridor"], ResidualSkill)  # heuristic: as it is
  leg = next(l for l, e in zip(env.legs, env.leg_envs) if l.skill == "room")
  lenv = env.leg_envs[env.legs.index(leg)]
  obs = jax.random.normal(jax.random.PRNGKey(0), (3, lenv.observation_size))
  want = jnp.clip(make_heuristic(lenv)(obs) + scale * 0.3, -1, 1)
  np.testing.assert_allclose(np.asarray(bound.act("room", obs, None)), np.asarray(want),
                             atol=1e-6)


def test_residual_settings_are_checked():
  cfg = load("room_l3_gen_residual")
  assert cfg.env.residual == "heuristic" and not cfg.init_from
  validate(cfg)
  with cfg.unlocked():
    cfg.env.residual = "room_l3"
  with pytest.raises(ConfigError, match="env.residual='room_l3': must be '' \\(off\\) or a "
                                        "heuristic pusher without noise: 'heuristic', "
                                        "'heuristic_walls'"):
    validate(cfg)
  with pytest.raises(ValueError, match="the standby env has no residual"):
    make_env("standby", residual="heuristic")


@pytest.mark.parametrize("zero", [False, True])
def test_a_zero_initialised_mean_makes_the_untrained_residual_policy_the_heuristic(zero):
  from relay_mjx.agents import sac
  from relay_mjx.envs.wrappers import TrainingEnv
  env = make_env("room", lesson=3, residual="heuristic_walls")
  c = sac.default_config()
  c.num_envs, c.batch_size, c.min_replay_size, c.max_replay_size = 4, 32, 0, 1000
  c.hidden_sizes, c.zero_init_mean = (16, 16), zero
  agent = sac.SAC(TrainingEnv(env, 50), c)
  ts, es, _ = agent.init(jax.random.PRNGKey(0))
  params = agent.policy_params(ts)
  obs = es.obs
  mean = np.asarray(agent.make_policy(params, deterministic=True)(obs))
  drawn = np.asarray(agent.make_policy(params, deterministic=False)(obs, jax.random.PRNGKey(1)))
  assert np.abs(drawn).min() > 1e-4  # it still explores
  if zero:
    np.testing.assert_array_equal(mean, 0.0)
    np.testing.assert_allclose(np.asarray(env.residual_action(obs, mean)),
                               np.asarray(make_pusher("heuristic_walls", env)(obs)), atol=1e-6)
  else:
    assert np.abs(mean).max() > 1e-3  # a random correction on top of the heuristic
  assert load("room_l3_gen_residual_walls").sac.zero_init_mean
  assert not load("room_l3_gen_residual").sac.zero_init_mean  # as it was trained
