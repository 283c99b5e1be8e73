"""Smoke tests of benchmarks/sac_throughput.py (ours against Brax's stock SAC) in --quick mode.

The tests run both learners on the toy PointMass env (``--env point_mass``: ~20 s on a 2-core
CPU). On the room env a --quick run compiles four MJX programs (~100 s on an idle 2-core CPU):
that is a benchmark run (``python benchmarks/sac_throughput.py --quick``), not a test.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys

import jax
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "benchmarks", "sac_throughput.py")


def _load():
  spec = importlib.util.spec_from_file_location("benchmarks_sac_throughput", SCRIPT)
  mod = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(mod)
  return mod


def _positive(x) -> bool:
  return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def _check(bench, r: dict, env_kind: str) -> None:
  for key in ("name", "device", "commit", "command", "jax", "brax_version", "platform",
              "settings", "env", "ours", "brax", "sps_ratio_ours_over_brax", "wall_time_s"):
    assert key in r, key
  assert "--quick" in r["command"]
  assert r["platform"] == bench.platform_name()
  assert r["env"]["kind"] == env_kind
  s = r["settings"]
  for k, v in bench.QUICK_SAC.items():
    assert s[k] == (list(v) if isinstance(v, tuple) else v), k
  ours, brax = r["ours"], r["brax"]
  for k in ("sps", "median_call_sps", "compile_s", "first_call_s", "timed_s"):
    assert _positive(ours[k]), (k, ours)
  assert ours["calls"] >= bench.QUICK["calls"] and ours["steps_per_call"] == 25
  assert ours["timed_env_steps"] == ours["calls"] * 25 * s["num_envs"]
  assert ours["retraced"] is False
  assert ours["nonfinite"] == 0
  before, after = ours["before_brax"], ours["after_brax"]  # timed on both sides of Brax
  assert _positive(before["sps"]) and _positive(after["sps"])
  assert ours["calls"] == before["calls"] + after["calls"]
  assert ours["sps"] == pytest.approx(ours["timed_env_steps"] / ours["timed_s"])
  assert "error" not in brax, brax.get("traceback", brax.get("error"))
  for k in ("sps", "median_epoch_sps", "compile_s", "first_epoch_s", "timed_s"):
    assert _positive(brax[k]), (k, brax)
  assert brax["timed_epochs"] >= bench.QUICK["brax_epochs"] - 1 - bench.QUICK["warmup"]
  assert brax["timed_epochs"] == len(brax["epochs"]) - 1 - brax["warmup_epochs"]
  assert brax["steps_per_epoch"] == 25 and brax["epoch_env_steps"] == 25 * s["num_envs"]
  assert [e["env_steps"] for e in brax["epochs"]] == [
      (i + 1) * brax["epoch_env_steps"] for i in range(len(brax["epochs"]))]
  assert brax["device_put_replicated_shim"] == (not hasattr(jax, "device_put_replicated"))
  assert r["sps_ratio_ours_over_brax"] == pytest.approx(ours["sps"] / brax["sps"])


@pytest.mark.timeout(240)  # ~20 s on an idle 2-core CPU
def test_sac_throughput_quick_point_mass(tmp_path):
  bench = _load()
  had_shim = hasattr(jax, "device_put_replicated")
  out = tmp_path / "sac_throughput.json"
  payload = bench.main(["--quick", "--env", "point_mass", "--breakdown", "--out", str(out)])
  r = json.loads(out.read_text())
  assert r["ours"]["sps"] == pytest.approx(payload["ours"]["sps"])
  _check(bench, r, "point_mass")
  bd = r["breakdown"]
  for k in ("env_step_s", "ours_sgd_s", "brax_sgd_s", "ours_iteration_s", "brax_iteration_s"):
    assert _positive(bd[k]), (k, bd)
  assert bd["sgd_ratio_brax_over_ours"] == pytest.approx(bd["brax_sgd_s"] / bd["ours_sgd_s"])
  # the parts of our iteration, timed apart, fit inside it (loosely: timings on a busy CPU)
  assert bd["ours_env_share"] + bd["ours_sgd_share"] < 3.0, bd
  assert hasattr(jax, "device_put_replicated") == had_shim  # the shim did not outlive Brax


@pytest.mark.timeout(120)
def test_sac_throughput_budget_guard(tmp_path):
  """A budget that runs out early still writes the JSON, saying what was cut (own process: the
  SIGALRM lands anywhere in jax)."""
  out = tmp_path / "cut.json"
  p = subprocess.run([sys.executable, SCRIPT, "--quick", "--env", "point_mass",
                      "--max-seconds", "2", "--out", str(out)], cwd=ROOT, capture_output=True,
                     text=True, timeout=110)
  assert p.returncode == 0, p.stderr[-3000:]
  r = json.loads(out.read_text())
  assert r["max_seconds"] == 2
  assert "stopped" in r["ours"] or "skipped" in r["brax"] or "stopped" in r["brax"], r
  assert r["wall_time_s"] < 60


def test_sac_throughput_defaults():
  bench = _load()
  a = bench.parse_args([])
  assert a.out == os.path.join("results", f"sac_throughput_{a.platform}.json")
  assert a.max_seconds == bench.DEFAULTS.get(a.platform, bench.DEFAULTS["gpu"])["max_seconds"]
  cfg = bench.make_config(a)
  assert a.steps_per_call == (cfg.train.steps_per_call if a.platform != "cpu"
                              else bench.DEFAULTS["cpu"]["steps_per_call"])
  assert a.brax_steps_per_epoch == a.steps_per_call
  assert cfg.sac.num_envs == 512  # the config's own settings unless --quick / --set
  q = bench.parse_args(["--quick", "--set", "sac.batch_size=16", "--brax-epochs", "3"])
  assert q.out == os.path.join("results", f"sac_throughput_{q.platform}_quick.json")
  qc = bench.make_config(q)
  assert qc.sac.num_envs == 8 and qc.sac.batch_size == 16 and q.brax_epochs == 3
  assert q.steps_per_call == bench.QUICK["steps_per_call"] == q.brax_steps_per_epoch
  with pytest.raises(SystemExit):
    bench.parse_args(["--brax-epochs", "2"])  # with the default --warmup 1: nothing left to time
  assert bench.parse_args(["--brax-epochs", "2", "--warmup", "0"]).brax_epochs == 2


def test_brax_sac_run_stops_at_the_first_eval_at_target_or_at_its_budget():
  """benchmarks/brax_sac_run.py (the Brax side of time_to_success --learner brax), on PointMass:
  with target 0 the run ends at Brax's first eval after training (not its eval of the untrained
  policy at step 0), which is then the time and env steps to success; with no budget it ends at
  that first, untrained eval, unreached. What Brax learns does not enter either assertion."""
  import ml_collections
  sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
  import brax_sac_run as B
  from relay_mjx.agents import sac
  from relay_mjx.envs.toy import PointMass
  from relay_mjx.envs.wrappers import TrainingEnv
  s = sac.default_config()
  s.update(dict(num_envs=16, batch_size=64, grad_updates_per_step=1, min_replay_size=64,
                max_replay_size=4096, hidden_sizes=(16, 16)))
  cfg = ml_collections.ConfigDict(dict(sac=s, train=dict(
      target_success=0.0, eval_every=160, num_timesteps=2000, final_eval_episodes=8,
      max_wall_time_s=600.0, eval_sample=False)))
  envs = lambda: (TrainingEnv(PointMass(), 20), TrainingEnv(PointMass(), 20))
  r = B.train_to_target(*envs(), cfg, 0, 20, say=lambda *_: None)
  assert r["stopped_by"] == "target" and r["learner"] == "brax", r
  assert r["steps_per_epoch"] == 10 and r["episodes"] == 8
  first = r["first_success_at_target"]
  # the prefill (64 env steps) and one epoch of 10 steps x 16 envs
  assert [e["env_steps"] for e in r["evals"]] == [0, 64 + 160] and first == r["evals"][-1]
  assert r["env_steps"] == 224 and 0 < first["wall_time_s"] <= r["wall_time_s"]
  r = B.train_to_target(*envs(), cfg, 0, 20, budget_s=0.0, say=lambda *_: None)
  assert r["stopped_by"] == "wall_time" and r["first_success_at_target"] is None
  assert [e["env_steps"] for e in r["evals"]] == [0]
  # a curriculum would be another task for Brax's one-env train: refused before anything runs
  with pytest.raises(SystemExit, match="curriculum"):
    B.main(["--config", "room_curriculum", "--workdir", os.devnull + "_unused"])
