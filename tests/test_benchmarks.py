"""Smoke test of benchmarks/env_throughput.py in --quick mode (room env, batches 1 and 8)."""

from __future__ import annotations

import importlib.util
import json
import math
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load(name: str):
  path = os.path.join(ROOT, "benchmarks", f"{name}.py")
  spec = importlib.util.spec_from_file_location(f"benchmarks_{name}", path)
  mod = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(mod)
  return mod


def _positive(x) -> bool:
  return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


@pytest.mark.timeout(300)  # ~35 s on an idle 2-core CPU: two compiles of the room env's step
def test_env_throughput_quick(tmp_path):
  bench = _load("env_throughput")
  out = tmp_path / "env_throughput.json"
  bench.main(["--quick", "--envs", "room", "--out", str(out)])
  r = json.loads(out.read_text())
  for key in ("name", "device", "commit", "command", "platform", "settings", "envs",
              "wall_time_s"):
    assert key in r, key
  assert "--quick" in r["command"]
  env = r["envs"]["room"]
  assert env["num_walls"] > 0 and env["substeps"] >= 1
  assert [row["batch"] for row in env["rows"]] == [1, 8]
  for row in env["rows"]:
    for k in ("env_steps_per_s", "physics_steps_per_s", "compile_s", "wall_s"):
      assert _positive(row[k]), (k, row)
    assert row["physics_steps_per_s"] == pytest.approx(row["env_steps_per_s"] * env["substeps"])
    assert row["nonfinite"] == 0
  threads = {c["threads"] for c in env["c_rows"]}
  assert 1 in threads
  for c in env["c_rows"]:
    assert _positive(c["physics_steps_per_s"]) and _positive(c["wall_s"])
    # both simulators stepped the same scene from the same states with the same controls
    assert c["max_abs_qpos_diff_vs_mjx"] < 1e-2
  assert env["best_batch"] in (1, 8)
  assert _positive(env["best"]["physics_steps_per_s"])
  assert _positive(env["c_best"]["one_thread"]["physics_steps_per_s"])
  assert _positive(env["c_best"]["all_threads"]["physics_steps_per_s"])


def test_env_throughput_defaults_follow_platform():
  bench = _load("env_throughput")
  a = bench.parse_args([])
  assert a.out == os.path.join("results", f"env_throughput_{a.platform}.json")
  assert [n for n, _, _ in a.env_list] == ["room", "corridor"]
  assert a.env_list[0][1:] == ("room", 3) and a.env_list[1][1:] == ("corridor", 2)
  if a.platform == "cpu":
    assert max(a.batches) <= 4096
  b = bench.parse_args(["--envs", "room:1", "--batches", "2,4", "--steps", "3"])
  assert b.env_list == [("room:1", "room", 1)] and b.batches == (2, 4) and b.steps == 3
