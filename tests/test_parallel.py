"""Data parallelism: the learner on a mesh of two (CPU) devices against one device.

The two-device cases run in a subprocess started with
``XLA_FLAGS=--xla_force_host_platform_device_count=2`` (the flag must be set before jax starts),
which runs this file as a script and prints one JSON line of measurements; the tests assert on
it. The replay re-layout (`relayout_replay`) is plain numpy and is tested here directly. The
checkpoint cases (written on one layout, resumed on the other) are end-to-end ``train.py`` runs
and live with the other resume tests in tests/test_training.py.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

HERE = os.path.abspath(__file__)
TWO_DEVICES = "--xla_force_host_platform_device_count=2"


# ---------------------------------------------------------------------------------------------
# the subprocess side (python tests/test_parallel.py)

def _pm_agent(mesh, num_envs=16, batch_size=64):
  from relay_mjx.agents import sac
  from relay_mjx.envs.toy import PointMass
  from relay_mjx.envs.wrappers import TrainingEnv
  c = sac.default_config()
  c.num_envs, c.batch_size, c.grad_updates_per_step = num_envs, batch_size, 4
  c.min_replay_size, c.max_replay_size, c.hidden_sizes = 256, 8192, (64, 64)
  return sac.SAC(TrainingEnv(PointMass(), 50), c, mesh=mesh)


def _max_diff(a, b):
  import jax
  return max(float(np.max(np.abs(np.asarray(x, np.float64) - np.asarray(y, np.float64))))
             for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def _copies_identical(tree) -> bool:
  """Every device's copy of every replicated leaf holds the same bits."""
  import jax
  for x in jax.tree.leaves(tree):
    shards = [np.asarray(s.data) for s in x.addressable_shards]
    if any(s.tobytes() != shards[0].tobytes() for s in shards[1:]):
      return False
  return True


def run_cases() -> dict:
  import jax
  import jax.numpy as jnp
  from brax.training import types
  from relay_mjx.agents import sac
  from relay_mjx.training.rollout import evaluate_policy

  out = {"devices": len(jax.devices())}
  one, two = _pm_agent(sac.make_mesh(1)), _pm_agent(sac.make_mesh(2))
  out["num_devices"] = [one.num_devices, two.num_devices]
  try:
    _pm_agent(sac.make_mesh(2), num_envs=15)
    out["odd_envs_error"] = None
  except ValueError as e:
    out["odd_envs_error"] = str(e)

  # 1. one SGD step on the same global batch: two devices == one device
  ts1, _, _ = one.init(jax.random.PRNGKey(0))
  ts2, _, _ = two.init(jax.random.PRNGKey(0))
  out["init_diff"] = _max_diff(ts1, ts2)

  def batch(seed, b=64):
    k = jax.random.split(jax.random.PRNGKey(seed), 6)
    obs = jax.random.normal(k[0], (b, one.obs_size))
    tr = types.Transition(
        observation=obs, action=jax.random.uniform(k[1], (b, 2), minval=-1, maxval=1),
        reward=jax.random.normal(k[2], (b,)), discount=(jax.random.uniform(k[3], (b,)) > 0.1
                                                         ).astype(jnp.float32),
        next_observation=obs + 0.1 * jax.random.normal(k[4], (b, one.obs_size)),
        extras={"state_extras": {"truncation": jnp.zeros((b,))}, "policy_extras": {}})
    return tr, jax.random.normal(k[5], (b, 2, 2))

  a, b_ = ts1, ts2
  for i in range(3):
    a, m1 = one.sgd_update(a, batch(i))
    b_, m2 = two.sgd_update(b_, batch(i))
  out["sgd_diff"] = _max_diff((a.q_params, a.policy_params, a.log_alpha, a.target_q_params,
                               a.q_optimizer_state, a.policy_optimizer_state),
                              (b_.q_params, b_.policy_params, b_.log_alpha, b_.target_q_params,
                               b_.q_optimizer_state, b_.policy_optimizer_state))
  out["loss_diff"] = _max_diff(m1, m2)
  out["moved"] = _max_diff(ts1.policy_params, a.policy_params)
  # sensitivity: another batch gives another step (so agreement above means something)
  c, _ = two.sgd_update(ts2, batch(99))
  d, _ = two.sgd_update(ts2, batch(0))
  out["other_batch_diff"] = _max_diff(c.policy_params, d.policy_params)
  out["sgd_replicated"] = bool(all(x.sharding.is_fully_replicated
                                   for x in jax.tree.leaves(b_)))
  out["sgd_copies_identical"] = _copies_identical(b_)

  # 2. training on two devices: layout, counting, and it learns
  ts, es, bs = two.init(jax.random.PRNGKey(1))
  out["env_spec"] = list(es.obs.sharding.spec)
  out["env_shard_rows"] = sorted({s.data.shape[0] for s in es.obs.addressable_shards})
  out["buffer_shape"] = list(bs.data.shape)
  ts, es, bs, _ = two.collect(ts, es, bs, 16, False)
  for _ in range(8):
    ts, es, bs, m = two.train_steps(ts, es, bs, 50)
  out["env_steps"] = int(ts.env_steps)
  out["grad_steps"] = int(ts.grad_steps)
  out["rows_per_device"] = np.asarray(bs.sample_position).tolist()
  out["ts_copies_identical"] = _copies_identical(ts)
  out["episodes_last_call"] = float(m["episodes"])
  r = evaluate_policy(two.env.unwrapped, two.policy_apply, jax.random.PRNGKey(5), 64,
                      params=two.policy_params(ts))
  out["success"] = float(np.mean(r["success"]))
  # the same episodes with the rollout on the mesh (as the training loop evaluates), an odd
  # number of them: the batch is rounded up to the devices and padded, the results unchanged
  plain = evaluate_policy(two.env.unwrapped, two.policy_apply, jax.random.PRNGKey(6), 63,
                          params=two.policy_params(ts), episode_length=20)
  meshed = evaluate_policy(two.env.unwrapped, two.policy_apply, jax.random.PRNGKey(6), 63,
                           params=two.policy_params(ts), episode_length=20, mesh=two.mesh)
  out["eval_mesh_shapes"] = {k: list(v.shape) for k, v in meshed.items()}
  out["eval_mesh_max_diff"] = {k: float(np.max(np.abs(plain[k] - meshed[k]))) for k in plain}

  # 3. the scaling benchmark (weak scaling over 1 and 2 devices; 4 is not there)
  import importlib.util
  import tempfile
  path = os.path.join(os.path.dirname(HERE), "..", "benchmarks", "scaling_gpus.py")
  spec = importlib.util.spec_from_file_location("scaling_gpus", path)
  mod = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(mod)
  with tempfile.TemporaryDirectory() as tmp:
    dest = os.path.join(tmp, "scaling.json")
    mod.main(["--env", "point_mass", "--config", "room_l1", "--devices", "1,2,4", "--calls", "2",
              "--steps-per-call", "5", "--out", dest,
              *[a for kv in SCALING_SETS for a in ("--set", kv)]])
    with open(dest, encoding="utf-8") as f:
      out["scaling"] = json.load(f)
  return out


SCALING_SETS = ["sac.num_envs=8", "sac.batch_size=32", "sac.hidden_sizes=(32,32)",
                "sac.min_replay_size=64", "sac.max_replay_size=1024",
                "sac.grad_updates_per_step=2"]


# ---------------------------------------------------------------------------------------------
# the tests

@pytest.fixture(scope="module")
def two_device_run():
  env = dict(os.environ, XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " " + TWO_DEVICES).strip(),
             JAX_PLATFORMS="cpu")
  p = subprocess.run([sys.executable, HERE], env=env, capture_output=True, text=True,
                     timeout=600)
  assert p.returncode == 0, p.stderr[-6000:]
  return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.timeout(600)
def test_sharded_sgd_step_equals_single_device_step(two_device_run):
  r = two_device_run
  assert r["devices"] == 2 and r["num_devices"] == [1, 2]
  assert "sac.num_envs=15" in r["odd_envs_error"] and "2 devices" in r["odd_envs_error"]
  assert r["init_diff"] == 0.0  # the same parameters on any mesh
  assert r["moved"] > 1e-4  # three SGD steps changed the policy ...
  assert r["other_batch_diff"] > 1e-4  # ... and what they do depends on the batch
  # the same three steps on one device and on two (batch split 32 + 32, gradients averaged)
  assert r["sgd_diff"] < 1e-5, r["sgd_diff"]
  assert r["loss_diff"] < 1e-5, r["loss_diff"]
  assert r["sgd_replicated"] and r["sgd_copies_identical"]


@pytest.mark.timeout(600)
def test_two_device_training_splits_envs_and_replay_and_learns(two_device_run):
  r = two_device_run
  assert r["env_spec"] == ["data"] and r["env_shard_rows"] == [8]
  assert r["buffer_shape"] == [2, 4096, r["buffer_shape"][2]]
  # global counting: 16 prefill + 400 train steps of all 16 envs; 4 SGD steps each
  assert r["env_steps"] == (16 + 400) * 16 and r["grad_steps"] == 400 * 4
  # each device's ring took its own 8 envs' transitions, every step
  assert r["rows_per_device"] == [(16 + 400) * 8] * 2
  assert r["ts_copies_identical"]  # parameters stayed replicated through 400 train steps
  assert r["episodes_last_call"] > 0
  assert r["success"] >= 0.8, r["success"]  # one device: ~1.0 after ~5k env steps


def test_evaluation_on_the_mesh_equals_the_plain_one(two_device_run):
  r = two_device_run
  assert r["eval_mesh_shapes"] == {k: [63] for k in ("success", "return", "length",
                                                     "nonfinite")}, r["eval_mesh_shapes"]
  assert r["eval_mesh_max_diff"] == {k: 0.0 for k in r["eval_mesh_max_diff"]}, r


@pytest.mark.timeout(600)
def test_scaling_benchmark_weak_scales_and_skips_missing_devices(two_device_run):
  r = two_device_run["scaling"]
  assert r["visible_devices"] == 2 and r["num_devices"] == 2 and r["per_device_envs"] == 8
  rows = {row["devices"]: row for row in r["rows"]}
  assert sorted(rows) == [1, 2, 4]
  assert rows[4]["skipped"] == "only 2 device(s) visible" and "sps" not in rows[4]
  for n in (1, 2):
    row = rows[n]
    assert row["num_envs"] == 8 * n and row["batch_size"] == 32 * n
    assert row["sps"] > 0 and row["nonfinite"] == 0 and len(row["call_s"]) == 2
    # prefill of 64 n transitions (8 steps of 8 n envs), then 4 calls of 5 train steps
    assert row["env_steps_total"] == (8 + 4 * 5) * 8 * n
    assert row["timed_env_steps"] == 2 * 5 * 8 * n
  assert "efficiency" not in rows[1]
  assert rows[2]["efficiency"] == pytest.approx(rows[2]["sps"] / (2 * rows[1]["sps"]))
  assert "python benchmarks/scaling_gpus.py" in r["command"] and r["commit"]


def _buffer(rows_per_shard, cap, dim=3, seed=0):
  """A ring state of len(rows_per_shard) shards; row values encode (shard, age)."""
  from brax.training.replay_buffers import ReplayBufferState
  n = len(rows_per_shard)
  data = np.zeros((n, cap, dim), np.float32)
  ins = np.zeros(n, np.int32)
  size = np.zeros(n, np.int32)
  rng = np.random.default_rng(seed)
  for s, k in enumerate(rows_per_shard):
    start = int(rng.integers(cap)) if k > cap else 0
    for age in range(k):  # write k rows into a ring of cap, oldest first
      data[s, (start + age) % cap] = [s, age, 1.0]
    ins[s] = (start + k) % cap
    size[s] = min(k, cap)
  keys = np.arange(2 * n, dtype=np.uint32).reshape(n, 2)
  return ReplayBufferState(data=data, insert_position=ins, sample_position=size, key=keys)


def _valid(state):
  out = []
  for s in range(state.data.shape[0]):
    out.extend(map(tuple, state.data[s, :int(state.sample_position[s])]))
  return sorted(out)


@pytest.mark.parametrize("rows,to", [((5, 5), 1), ((7, 7), 1), ((6,), 2), ((3, 3), 4)])
def test_relayout_keeps_every_row_and_deals_ages_evenly(rows, to):
  from relay_mjx.agents.sac import relayout_replay
  cap = 6
  src = _buffer(rows, cap)
  dst = relayout_replay(src, to)
  assert dst.data.shape == (to, len(rows) * cap // to, 3)
  kept = sorted(tuple(r) for s in range(len(rows))
                for r in src.data[s, :int(src.sample_position[s])])
  assert _valid(dst) == kept  # nothing lost, nothing invented (7 rows in a ring of 6: 6 kept)
  counts = np.asarray(dst.sample_position)
  assert counts.max() - counts.min() <= 1 and counts.sum() == len(kept)
  np.testing.assert_array_equal(dst.insert_position, counts % dst.data.shape[1])
  for t in range(to):  # oldest first in every new ring
    ages = dst.data[t, :counts[t], 1]
    assert np.all(np.diff(ages) >= 0), ages
  assert len({tuple(k) for k in np.asarray(dst.key)}) == to  # a key of its own per ring


def test_relayout_round_trip_and_bad_split():
  from relay_mjx.agents.sac import relayout_replay
  src = _buffer((4, 4), 6)
  back = relayout_replay(relayout_replay(src, 1), 2)
  np.testing.assert_array_equal(back.data, src.data)
  np.testing.assert_array_equal(back.sample_position, src.sample_position)
  with pytest.raises(ValueError, match="does not split"):
    relayout_replay(src, 5)


def test_mesh_and_divisibility_errors():
  from relay_mjx.agents import sac
  import jax
  with pytest.raises(ValueError, match="device"):
    sac.make_mesh(len(jax.devices()) + 1)
  assert sac.make_mesh(0).devices.size == len(jax.devices())


if __name__ == "__main__":
  print(json.dumps(run_cases()))
