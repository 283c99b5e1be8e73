"""The Affordance Net and its learner hooks: labels, f_psi, the affordance map, the joint SAC step,
replay windows, policies without a learner, and corridor input checks."""

from __future__ import annotations

import functools
import json
import math
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
import optax
import pytest
from conftest import RUN_FAST
from brax.training import types

import relay_mjx
from relay_mjx.agents import affordance as A
from relay_mjx.agents import sac
from relay_mjx.agents.policy import load_policy
from relay_mjx.envs import lesson_config
from relay_mjx.envs.wrappers import TrainingEnv
from relay_mjx.training import checkpoint as ckpt

EMPTY_ROOM = """\
; an empty room with two zones far apart, for the affordance map's symmetry
##############################
#............................#
#............................#
#............................#
#.HHH....................HHH.#
#.HHH....................HHH.#
#.HHH....................HHH.#
#............................#
#............................#
#............................#
##############################
"""


def leaves(tree):
  return [np.asarray(x) for x in jax.tree.leaves(tree)]


def changed(a, b):
  return sum(not np.array_equal(x, y) for x, y in zip(leaves(a), leaves(b)))


# ---------------------------------------------------------------------------------------------
# labels from K-step windows

K, MARGIN = 4, 0.1


def label(touching, dist0, dists, ends=None, terms=None):
  dists = np.asarray(dists, np.float32)[None]
  ends = np.zeros_like(dists) if ends is None else np.asarray(ends, np.float32)[None]
  terms = np.zeros_like(dists) if terms is None else np.asarray(terms, np.float32)[None]
  y, m = jax.jit(A.label_windows, static_argnums=5)(
      np.array([touching]), np.array([dist0], np.float32), dists, ends, terms, MARGIN)
  return int(y[0]), bool(m[0])


def test_labels_of_hand_made_windows():
  eff, rep = A.EFFECTIVE, A.REPOSITION
  # an advancing push: the field value falls 0.15 within K steps while touching
  assert label(True, 2.0, [1.97, 1.93, 1.89, 1.85]) == (eff, True)
  # stuck against a wall: touching, the value barely moves
  assert label(True, 2.0, [2.0, 1.99, 2.0, 1.98]) == (rep, True)
  # pushed the wrong way (into a wall corner, parcel sliding back)
  assert label(True, 2.0, [2.05, 2.1, 2.12, 2.2]) == (rep, True)
  # the same fall without touching at t: the robot is not pushing, so Reposition
  assert label(False, 2.0, [1.97, 1.93, 1.89, 1.85]) == (rep, True)
  # the episode is truncated at step 1 (ends after it): the fall at steps 2-3 is the next
  # episode's, not this one's, and the window was cut before it could tell: unknown
  assert label(True, 2.0, [1.99, 1.98, 0.5, 0.4], ends=[0, 1, 0, 0]) == (rep, False)
  # a fall seen before the cut is known
  assert label(True, 2.0, [1.95, 1.85, 5.0, 5.0], ends=[0, 1, 0, 0]) == (eff, True)
  # terminated (success) within the window: the outcome is known
  assert label(True, 0.12, [0.08, 0.04, 9.0, 9.0], ends=[0, 1, 0, 0],
               terms=[0, 1, 0, 0]) == (eff, True)
  # the next episode's big fall after a truncation is not counted, and a window the episode
  # fills is known
  assert label(True, 2.0, [2.0, 2.0, 2.0, 0.1], ends=[0, 0, 1, 0]) == (rep, False)
  assert label(True, 2.0, [2.0, 2.0, 2.0, 2.0], ends=[0, 0, 0, 1]) == (rep, True)


def test_harvest_labels_never_read_past_the_data():
  """The last K steps of a rollout are masked unless their fall came in time."""

  class Slices:  # the blocks label_rollout reads, in a 6-float observation
    def get(self, obs, name):
      return {"field_dist": obs[..., 0:1], "contact": obs[..., 1:5]}[name]
  aff = type("Aff", (), {"slices": Slices()})()
  t, b = 10, 1
  dist = np.linspace(3.0, 2.1, t + 1, dtype=np.float32)  # falls 0.09 a step: margin in 2 steps
  obs = np.zeros((t, b, 6), np.float32)
  obs[:, 0, 0], obs[:, 0, 1] = dist[:-1], 1.0
  nxt = obs.copy()
  nxt[:, 0, 0] = dist[1:]
  out = dict(obs=obs, next_obs=nxt, done=np.zeros((t, b), np.float32),
             truncation=np.zeros((t, b), np.float32))
  import relay_mjx.training.harvest as H
  real = A.own_push
  try:  # label_rollout also builds f_psi inputs; they are not under test here
    A.own_push = lambda sl, o: (o[..., :1], o[..., :1])
    _, _, y, m, _, touching = jax.device_get(H.label_rollout(aff, out, horizon=3, margin=0.15))
  finally:
    A.own_push = real
  # steps 0..7 see a 0.18 fall within 2 steps; steps 8 and 9 have less than K=3 steps of data
  # left, and one step (a 0.09 fall) shows too little: unknown
  np.testing.assert_array_equal(y[:8], A.EFFECTIVE)
  assert m[:9].all() and not m[9]  # step 8 saw its 0.18 fall within its two steps
  assert touching.all()


# ---------------------------------------------------------------------------------------------
# f_psi


def test_affordance_net_learns_a_separable_labelling():
  """A labelling decided by a wall ahead in the patch and the field direction."""
  net = A.AffordanceNet((8, 8), (32, 32))
  rng = np.random.default_rng(0)
  n = 4096
  patch = (rng.random((n, 16, 4)) < 0.3).astype(np.float32)
  pose = rng.normal(size=(n, A.POSE_FEATURES)).astype(np.float32)
  wall_ahead = patch[:, [15, 0, 1], :2].max((1, 2)) > 0
  y = np.where(~wall_ahead & (pose[:, 0] > 0), A.EFFECTIVE, A.REPOSITION).astype(np.int32)
  params = net.init(jax.random.PRNGKey(0), patch[:1], pose[:1])
  opt = optax.adam(3e-3)
  tp, tq, ty = jnp.asarray(patch), jnp.asarray(pose), jnp.asarray(y)

  # compute-bound (400 SGD steps of a conv net): XLA's default optimisation level, not the
  # suite's level 0 for compile-bound work (tests/conftest.py): 163 s -> 14 s on a 2-core CPU
  @functools.partial(jax.jit, compiler_options=RUN_FAST)
  def fit(params, key):
    def step(carry, k):
      p, s = carry
      i = jax.random.randint(k, (256,), 0, 3072)
      loss, g = jax.value_and_grad(lambda q: A.cross_entropy(
          net.apply(q, tp[i], tq[i]), ty[i], jnp.ones(256)))(p)
      u, s = opt.update(g, s)
      return (optax.apply_updates(p, u), s), loss
    return jax.lax.scan(step, (params, opt.init(params)), jax.random.split(key, 400))

  (params, _), losses = fit(params, jax.random.PRNGKey(1))
  held = A.metrics(net.apply(params, patch[3072:], pose[3072:]), y[3072:], np.ones(1024, bool))
  assert held["accuracy"] >= 0.95, held
  assert held["roc_auc"] >= 0.97, held
  assert float(losses[-20:].mean()) < 0.5 * float(losses[:20].mean())


def test_metrics_match_their_definitions():
  logits = np.array([[2.0, 0.0], [0.0, 1.0], [1.0, 0.0], [0.0, 3.0], [0.5, 0.0]])
  y = np.array([A.EFFECTIVE, A.EFFECTIVE, A.REPOSITION, A.REPOSITION, A.EFFECTIVE])
  m = np.array([True, True, True, True, False])
  got = A.metrics(logits, y, m)
  assert got["accuracy"] == 0.5 and got["balanced_accuracy"] == 0.5
  # scores (EC - R): 2, -1 for the positives; 1, -3 for the negatives: 3 of 4 pairs ordered
  assert got["roc_auc"] == pytest.approx(0.75)
  assert (got["effective"], got["reposition"], got["unlabelled"]) == (2, 2, 1)


def test_rotate_patch_turns_by_whole_and_half_rows():
  patch = np.arange(16 * 2, dtype=np.float32).reshape(16, 2)
  rot = jax.jit(A.rotate_patch)
  np.testing.assert_allclose(rot(patch, np.float32(0.0)), patch)
  np.testing.assert_allclose(rot(patch, np.float32(2 * np.pi * 3 / 16)), np.roll(patch, -3, 0),
                             atol=1e-4)
  half = rot(patch, np.float32(2 * np.pi * 0.5 / 16))
  np.testing.assert_allclose(half, 0.5 * (patch + np.roll(patch, -1, 0)), atol=1e-4)


# ---------------------------------------------------------------------------------------------
# the affordance map on the corridor env's observation


@pytest.fixture(scope="module")
def room_env():
  return relay_mjx.make_env("corridor", map=EMPTY_ROOM, start_zone=0, goal_zone=1)


def obs_at(env, parcel_xy, yaw, robot_xy):
  @jax.jit
  def f(p, y, r):
    u = env.unwrapped
    data = u.make_data(p, y, u._park.at[u.active].set(r))
    return u.flatten(u.observe(u.geometry(data, jnp.int32(0)), jnp.zeros(2)))
  return f(jnp.asarray(parcel_xy, jnp.float32), jnp.float32(yaw), jnp.asarray(robot_xy,
                                                                               jnp.float32))


def test_affordance_map_shape_order_and_turning(room_env):
  cfg = A.default_config()
  aff = A.Affordance(A.ObsSlices.from_env(room_env), cfg)
  params = aff.init(jax.random.PRNGKey(5))
  m = room_env.config.num_candidates
  centre, yaw = np.array([1.4, 0.55]), 0.3
  o = jnp.stack([obs_at(room_env, centre, yaw, centre + [0.0, 0.5]),
                 obs_at(room_env, centre, yaw + np.pi / 2, centre + [0.0, 0.5])])
  amap, to_robot = jax.jit(aff.affordance_map)(params, o)
  assert amap.shape == (2, m) and to_robot.shape == (2, m, 2)
  assert np.all((amap >= 0) & (amap <= 1))
  # candidate k sits at angle yaw + 2 pi k / M around the parcel
  parcel_rel = np.asarray(o[0, room_env.obs_layout["parcel_rel"]])
  offsets = np.asarray(to_robot[0]) - parcel_rel
  ang = np.arctan2(offsets[:, 1], offsets[:, 0])
  np.testing.assert_allclose(np.cos(ang - yaw - 2 * np.pi * np.arange(m) / m), 1.0, atol=1e-4)
  # a parcel turned by 90 degrees turns its map: candidate k of the turned parcel is
  # candidate k + M/4 of the first (the same point), and it scores the same there
  np.testing.assert_allclose(amap[1], np.roll(amap[0], -m // 4), atol=2e-3)
  assert float(np.ptp(amap[0])) > 1e-3  # the map is not constant (else the check is empty)
  feats = jax.jit(aff.features)(params, o)
  assert feats.shape == (2, m + 2)
  best = int(np.argmax(amap[0]))
  np.testing.assert_allclose(feats[0, m:], to_robot[0, best], atol=1e-6)


# ---------------------------------------------------------------------------------------------
# the learner with the affordance module: replay windows, joint step, checkpoints


def tiny_sac_config(num_envs=4):
  c = sac.default_config()
  c.num_envs, c.batch_size, c.grad_updates_per_step = num_envs, 16, 2
  c.hidden_sizes, c.min_replay_size, c.max_replay_size = (16, 16), 8, 64
  return c


@pytest.fixture(scope="module")
def joint(room_env):
  cfg = A.default_config()
  cfg.horizon, cfg.batch_size, cfg.channels, cfg.hidden_sizes = 3, 8, (4,), (8,)
  tenv = TrainingEnv(room_env, 30)
  aff = A.Affordance(A.ObsSlices.from_env(room_env), cfg)
  agent = sac.SAC(tenv, tiny_sac_config(), aux=aff)
  ts, es, bs = agent.init(jax.random.PRNGKey(0))
  return agent, ts, es, bs


def fake_window_batch(agent, ts, es, key):
  """A joint batch from real observations: transitions, noise and K-step windows."""
  k = jax.random.split(key, 4)
  obs = es.obs
  b = obs.shape[0]
  tr = types.Transition(observation=obs, action=jax.random.uniform(k[0], (b, 2)),
                        reward=jax.random.normal(k[1], (b,)), discount=jnp.ones(b),
                        next_observation=obs + 0.01,
                        extras={"state_extras": {"truncation": jnp.zeros(b)},
                                "policy_extras": {}, "aux": {"episode_end": jnp.zeros(b)}})
  kk = agent.window
  win = jax.tree.map(lambda x: jnp.repeat(x[:, None], kk, 1), tr)
  # touching at t, and the parcel's field value falling along the window for half the envs
  lay = agent.aux.slices.layout
  c0, d0 = lay["contact"][0], lay["field_dist"][0]
  o = win.observation.at[:, :, c0].set(1.0)
  fall = jnp.where(jnp.arange(b) % 2 == 0, 0.2, 0.0)[:, None] * jnp.arange(1, kk + 1)
  no = win.next_observation.at[:, :, d0].set(o[:, :, d0] - fall)
  win = win._replace(observation=o, next_observation=no)
  return tr, jax.random.normal(k[2], (b, 2, 2)), win


def test_replay_windows_are_one_envs_consecutive_steps(joint):
  agent, ts, es, bs = joint
  envs, cap = agent.config.num_envs, agent.replay._data_shape[0]
  step = jax.jit(agent.replay.insert_internal)
  bs = jax.tree.map(lambda x: x[0], bs)
  for t in range(cap // envs + 5):  # past one full wrap of the ring
    obs = jnp.zeros((envs, agent.obs_size)).at[:, 0].set(t).at[:, 1].set(jnp.arange(envs))
    tr = agent._dummy_transition
    batch = jax.tree.map(lambda x: jnp.broadcast_to(x, (envs,) + x.shape), tr)
    bs = step(bs, batch._replace(observation=obs))
  win = jax.jit(agent._windows, static_argnums=(2, 3))(bs, jax.random.PRNGKey(2), 256, 3)
  o = np.asarray(win.observation)
  assert (o[:, 1:, 1] == o[:, :1, 1]).all()  # one env
  np.testing.assert_array_equal(np.diff(o[:, :, 0], axis=1), 1)  # consecutive steps
  t_last = cap // envs + 4
  assert o[:, :, 0].max() == t_last and o[:, :, 0].min() >= t_last - cap // envs + 1


def test_joint_step_trains_both_and_round_trips(joint, tmp_path):
  agent, ts0, es, bs = joint
  batch = fake_window_batch(agent, ts0, es, jax.random.PRNGKey(1))
  ts1, m1 = agent.sgd_update(ts0, batch)
  ts2, m2 = agent.sgd_update(ts1, batch)
  assert agent.sgd_update._cache_size() == 1  # nothing retraced
  assert changed(ts0.aux_params, ts2.aux_params) == len(leaves(ts0.aux_params))
  assert changed(ts0.policy_params, ts2.policy_params) > 0
  assert changed(ts0.q_params, ts2.q_params) > 0
  assert changed(ts0.aux_optimizer_state, ts2.aux_optimizer_state) > 0
  assert np.isfinite(float(m2["affordance_loss"])) and "affordance_accuracy" in m2
  # checkpoint round trip with the affordance state, and a bitwise resume from it
  root = str(tmp_path / "ck")
  ckpt.save(root, 1, {"ts": ts1}, {}, keep=1)
  _, got = ckpt.restore_latest(root, {"ts": ts1})
  restored = jax.device_put(jax.tree.map(jnp.asarray, got["ts"]), agent.replicated)
  assert changed(ts1, restored) == 0
  ts2b, _ = agent.sgd_update(restored, batch)
  assert changed(ts2, ts2b) == 0
  assert agent.sgd_update._cache_size() == 1
  # the SAC terms do not train f_psi: with the aux loss weighted 0 its params stay put
  frozen_cfg = agent.aux.config.copy_and_resolve_references()
  frozen_cfg.loss_weight = 0.0
  agent0 = sac.SAC(agent.env, agent.config, aux=A.Affordance(agent.aux.slices, frozen_cfg))
  ts_f, _ = agent0.sgd_update(ts0, batch)
  assert changed(ts0.aux_params, ts_f.aux_params) == 0
  assert changed(ts0.policy_params, ts_f.policy_params) > 0


def test_frozen_affordance_is_not_trained(room_env):
  cfg = A.default_config()
  cfg.joint, cfg.channels, cfg.hidden_sizes = False, (4,), (8,)
  aff = A.Affordance(A.ObsSlices.from_env(room_env), cfg)
  agent = sac.SAC(TrainingEnv(room_env, 30), tiny_sac_config(), aux=aff)
  assert agent.window == 0 and agent.input_size == agent.obs_size + room_env.config.num_candidates + 2
  ts, es, _ = agent.init(jax.random.PRNGKey(0))
  assert ts.aux_optimizer_state == {}
  tr, noise, _ = fake_window_batch(type("W", (), {"window": 1, "aux": aff})(), ts, es,
                                   jax.random.PRNGKey(1))
  tr = tr._replace(extras={"state_extras": {"truncation": tr.extras["state_extras"]["truncation"]},
                           "policy_extras": {}})
  ts1, _ = agent.sgd_update(ts, (tr, noise))
  assert changed(ts.aux_params, ts1.aux_params) == 0
  assert changed(ts.policy_params, ts1.policy_params) > 0


# ---------------------------------------------------------------------------------------------
# policies without a learner; lessons; bad corridor input


def test_load_policy_restores_a_published_policy_without_a_learner(monkeypatch):
  def no_learner(*a, **k):
    raise AssertionError("load_policy built a learner")
  monkeypatch.setattr(sac.SAC, "__init__", no_learner)
  pol = load_policy("results/policies/room_l1")
  assert pol.env_kind == "room" and pol.lesson == 1 and pol.affordance is None
  env = relay_mjx.make_env("room", lesson=1)
  obs = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 4)).obs
  act = np.asarray(jax.jit(pol.apply)(pol.params, obs))
  assert act.shape == (4, 2) and np.all(np.abs(act) <= 1) and np.ptp(act) > 0
  with pytest.raises(ValueError, match="without the affordance net"):
    pol.affordance_map(obs)


def test_load_policy_rejects_a_corrupt_policy(tmp_path):
  import shutil
  dst = tmp_path / "pol"
  shutil.copytree("results/policies/room_l1", dst)
  (dst / ckpt.MARKER).write_text("{not json")
  with pytest.raises(ckpt.CheckpointError, match="corrupt"):
    load_policy(str(dst))


def test_lesson_table_owns_what_a_lesson_means():
  l1 = relay_mjx.default_config("corridor", 1)
  l2 = lesson_config("corridor", l1, 2)
  assert (l2.lesson, l2.map, l2.start_zone, l2.goal_zone) == (2, "maze", 0, 3)
  assert l2.episode_length == relay_mjx.default_config("corridor", 2).episode_length
  own = l1.copy_and_resolve_references()
  own.map = "my_corridor.txt"
  assert lesson_config("corridor", own, 1).map == "my_corridor.txt"  # same lesson: kept
  assert lesson_config("room", relay_mjx.default_config("room"), 3).lesson == 3
  with pytest.raises(ValueError, match="corridor lessons are"):
    lesson_config("corridor", l1, 3)


def test_evaluate_at_another_lesson_runs_that_lessons_env(monkeypatch):
  """evaluate --lesson 2 on a corridor lesson-1 policy evaluates the maze, not lesson 1's map."""
  import relay_mjx.evaluate as E
  import relay_mjx.training.rollout as R
  seen = {}

  def fake(env, policy, key, episodes, params=None, sample=False):
    seen["cfg"] = env.config
    return {k: np.zeros(episodes) for k in ("success", "return", "length", "nonfinite")}
  monkeypatch.setattr(R, "evaluate_policy", fake)
  fake_policy = type("P", (), dict(
      config=ml_collections.ConfigDict(dict(env_kind="corridor",
                                            env=relay_mjx.default_config("corridor", 1))),
      lesson=1, apply=None, params=None))()
  monkeypatch.setattr("relay_mjx.agents.policy.load_policy", lambda run: fake_policy)
  res = E.evaluate_run("x", lesson=2, episodes=2)
  assert (res["map"], res["lesson"], seen["cfg"].map, seen["cfg"].goal_zone) == (
      "maze", 2, "maze", 3)
  res = E.evaluate_run("x", lesson=2, episodes=2, overrides=["env.goal_zone=2"])
  assert seen["cfg"].goal_zone == 2  # --set applies after the lesson


@pytest.mark.parametrize("zones,expect", [
    (dict(start_zone=0, goal_zone=0), "start_zone == goal_zone == 0"),
    (dict(start_zone=0, goal_zone=7), "goal_zone=7: the map has 2 handover zone"),
    (dict(start_zone=-1, goal_zone=1), "start_zone=-1"),
])
def test_corridor_zones_are_checked(zones, expect):
  with pytest.raises(ValueError, match=expect):
    relay_mjx.make_env("corridor", map=EMPTY_ROOM, **zones)


# ---------------------------------------------------------------------------------------------
# train.py --config corridor_l2 end to end (a subprocess, tiny sizes), and its policy on a map
# it never saw

HELD_OUT_CORRIDOR = """\
; a corridor the policy never saw: 8 cells wide, 2 m long
##########################################
#..........##################............#
#..........##################............#
#..........HH::::::::::::::::HH..........#
#...P......HH::::::::::::::::HH......T...#
#..........HH::::::::::::::::HH..........#
#..........HH::::::::::::::::HH..........#
#..........HH::::::::::::::::HH..........#
#..........HH::::::::::::::::HH..........#
#..........HH::::::::::::::::HH..........#
#..........HH::::::::::::::::HH..........#
#..........##################............#
#..........##################............#
##########################################
"""
TINY_CORRIDOR = [
    "sac.num_envs=8", "sac.batch_size=32", "sac.grad_updates_per_step=2",
    "sac.hidden_sizes=(32,32)", "sac.min_replay_size=16", "sac.max_replay_size=1024",
    "env.episode_length=30", "train.steps_per_call=5", "train.eval_every=80",
    "train.num_timesteps=96", "train.eval_episodes=8", "train.final_eval_episodes=8",
    "train.progress_bar=False", "train.max_wall_time_s=100000.0", "curriculum.lessons=(2,)",
    "curriculum.budget_s=(100000.0,)", "affordance.harvest.num_envs=8",
    "affordance.harvest.steps=40", "affordance.harvest.rounds=1",
    "affordance.harvest.sources=('heuristic',)", "affordance.pretrain.steps=30",
    "affordance.pretrain.batch_size=64", "affordance.batch_size=8", "affordance.horizon=5",
    "affordance.channels=(4,)", "affordance.hidden_sizes=(16,)",
]


REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module", autouse=True)
def corridor_run(tmp_path_factory):
  """train.py --config corridor_l2 (tiny), started when this module starts: it compiles in its
  own process beside the in-process tests above, which leave the second core mostly idle."""
  root = tmp_path_factory.mktemp("corridor_l2")
  wd = root / "run"
  args = [sys.executable, "train.py", "--config", "corridor_l2", "--workdir", str(wd)]
  for s in TINY_CORRIDOR:
    args += ["--set", s]
  with open(root / "out", "w") as out, open(root / "err", "w") as err:
    p = subprocess.Popen(args, cwd=REPO, stdout=out, stderr=err)
  yield p, wd, root
  if p.poll() is None:
    p.kill()
    p.wait()


def test_train_py_corridor_l2_end_to_end(corridor_run, tmp_path):
  p, wd, root = corridor_run
  rc = p.wait(timeout=900)
  out, err = (root / "out").read_text(), (root / "err").read_text()
  assert rc == 0, out[-3000:] + err[-3000:]
  assert "[affordance] pretrain: held-out accuracy" in out
  ev = json.loads((wd / "eval.json").read_text())
  assert ev["lesson"] == 2 and ev["config"]["affordance"]["enabled"] is True
  rep = json.loads((wd / "affordance.json").read_text())
  for k in ("accuracy", "balanced_accuracy", "roc_auc"):
    assert 0.0 <= rep[k] <= 1.0 or math.isnan(rep[k]), (k, rep[k])
  assert rep["held_out"]["effective"] + rep["held_out"]["reposition"] > 0
  assert (wd / "affordance" / ckpt.MARKER).exists()
  # the policy loads without a learner, with its affordance net, trained on past pretraining
  pol = load_policy(str(wd))
  assert pol.affordance is not None and pol.lesson == 2
  pre = ckpt.load_policy(str(wd / "affordance"), {"aux_params": pol.params[2]})[0]["aux_params"]
  assert changed(pre, pol.params[2]) > 0  # joint training moved f_psi
  # and runs through the corridor of a map it never saw, between zones named on the command line
  mp = tmp_path / "held_out.txt"
  mp.write_text(HELD_OUT_CORRIDOR)
  e = subprocess.run([sys.executable, "-m", "relay_mjx.evaluate", "--run", str(wd), "--map",
                      str(mp), "--set", "env.start_zone=1", "--set", "env.goal_zone=0",
                      "--episodes", "4", "--json"], cwd=REPO, capture_output=True, text=True,
                     timeout=600)
  assert e.returncode == 0, e.stderr[-3000:]
  res = json.loads(e.stdout)
  assert res["map"] == str(mp) and res["episodes"] == 4 and res["lesson"] == 2
  bad = subprocess.run([sys.executable, "-m", "relay_mjx.evaluate", "--run", str(wd), "--map",
                        str(mp), "--set", "env.goal_zone=5", "--episodes", "4"], cwd=REPO,
                       capture_output=True, text=True, timeout=600)
  assert bad.returncode == 2 and "goal_zone=5" in bad.stderr and "Traceback" not in bad.stderr
