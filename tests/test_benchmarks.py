"""Smoke tests of benchmarks/env_throughput.py in --quick mode: the throughput sweep (room env,
batches 1 and 8), the stage profile (--profile) and the map/robot scaling (--scale)."""

from __future__ import annotations

import importlib.util
import json
import math
import os

import numpy as np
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


# the time budget skips batches predicted to overrun it: a slow machine would measure fewer
NO_BUDGET = ["--max-seconds", "3000"]


@pytest.mark.timeout(300)  # ~35 s on an idle 2-core CPU: two compiles of the room env's step
def test_env_throughput_quick(tmp_path):
  bench = _load("env_throughput")
  out = tmp_path / "env_throughput.json"
  bench.main(["--quick", *NO_BUDGET, "--envs", "room", "--out", str(out)])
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


def test_env_throughput_batch_budget_leaves_out_the_first_batchs_one_offs():
  """The budget's prediction of the next batch: steady calls scale with the batch; the first
  batch's warm-up excess (where MJX-Warp compiles its kernels, once per process) is not carried
  over, a later batch's is, unscaled. (Scaling it cut a GPU Warp sweep at its first batch.)"""
  bench = _load("env_throughput")
  row = dict(reset_s=1.0, compile_s=2.0, wall_s=0.2, reps=5, warmup_s=[85.0, 0.2])
  first = bench.predict_batch_s(row, {}, 4096, 512, 512, c_max_batch=0)
  assert first == pytest.approx(1.0 + 2.0 + 0.2 * 7 * 8)  # no 85 s, let alone 8 x 85 s
  later = bench.predict_batch_s(row, {}, 8192, 4096, 512, c_max_batch=0)
  assert later == pytest.approx(1.0 + 2.0 + 0.2 * 7 * 2 + 84.8)
  c = {16: dict(wall_s=0.5, reps=3), 1: dict(wall_s=1.0, reps=2)}
  with_c = bench.predict_batch_s(row, c, 1024, 512, 512, c_max_batch=4096)
  # C MuJoCo's two runs (16 threads and one) as well, each twice its timed calls, scaled x2
  assert with_c == pytest.approx(3.0 + 0.2 * 7 * 2 + 2 * 0.5 * 3 * 2 + 2 * 1.0 * 2 * 2)


def test_env_throughput_phases_and_defaults():
  bench = _load("env_throughput")
  a = bench.parse_args(["--profile"])
  assert a.phases == ["profile"] and not a.sweep
  # a run without the sweep must not overwrite the sweep's file
  assert a.out == os.path.join("results", f"env_throughput_{a.platform}_profile.json")
  assert a.profile_batches == bench.DEFAULTS.get(a.platform, bench.DEFAULTS["gpu"])[
      "profile_batches"]
  if a.platform == "cpu":
    assert a.profile_batches == (64,) and a.scale_batch == 64
  b = bench.parse_args(["--profile", "--scale", "--sweep", "--profile-batches", "2,4",
                        "--scale-batch", "3", "--scale-robots", "2"])
  assert b.phases == ["sweep", "profile", "scale"]
  assert b.out == os.path.join("results", f"env_throughput_{b.platform}.json")
  assert b.profile_batches == (2, 4) and b.scale_batch == 3 and b.scale_robots == (2,)
  c = bench.parse_args(["--scale", "--quick"])
  assert c.phases == ["scale"] and c.scale_batch <= 8
  assert bench.parse_args([]).phases == ["sweep"]


def test_profile_shares_are_normalised():
  bench = _load("env_throughput")
  s = bench.stage_shares(dict(collision=1.0, constraint=2.0, solve=3.0, step=10.0))
  assert s == pytest.approx(dict(collision=0.1, constraint=0.2, solve=0.3, rest=0.4))
  # stages timed apart can add up to more than the whole step: rest is 0, shares still sum to 1
  s = bench.stage_shares(dict(collision=2.0, constraint=2.0, solve=4.0, step=6.0))
  assert s["rest"] == 0.0 and sum(s.values()) == pytest.approx(1.0)
  assert s["solve"] == pytest.approx(0.5)


@pytest.mark.timeout(300)  # ~15 s on an idle 2-core CPU: one compile of forward + solve
def test_profile_stage_inputs_compose_forward():
  """The profile's stage inputs are what mjx.forward hands each stage: same contacts, same qacc."""
  import jax
  import numpy as np
  from mujoco import mjx
  from relay_mjx.envs import make_env
  from relay_mjx.sim.scene import step_physics

  bench = _load("env_throughput")
  env = make_env("room", lesson=3)
  m = env.scene.mjx_model

  @jax.jit
  def f(key):
    d = env.reset(key).data
    d = step_physics(m, d, bench.env_ctrl(env, jax.numpy.ones((1, 2)))[0], 1)  # warm start set
    pos, con, sol = bench.stage_inputs(m, d)
    fwd = mjx.forward(m, d)
    return pos, con, mjx.solve(m, sol), fwd

  pos, con, sol, fwd = f(jax.random.PRNGKey(3))
  np.testing.assert_allclose(pos.geom_xpos, fwd.geom_xpos, atol=1e-6)
  np.testing.assert_allclose(con._impl.contact.dist, fwd._impl.contact.dist, atol=1e-6)
  np.testing.assert_allclose(sol.qacc, fwd.qacc, rtol=1e-5, atol=1e-5)
  assert np.any(sol.qacc != 0)


@pytest.mark.timeout(300)  # ~55 s on an idle 2-core CPU: inputs + 4 stage compiles of the room
def test_env_throughput_profile_quick(tmp_path):
  bench = _load("env_throughput")
  out = tmp_path / "profile.json"
  bench.main(["--quick", *NO_BUDGET, "--envs", "room", "--profile", "--out", str(out)])
  r = json.loads(out.read_text())
  assert r["settings"]["phases"] == ["profile"] and r["envs"] == {}  # the sweep did not run
  p = r["profile"]
  assert "mjx.collision" in p["method"] and "mjx.solve" in p["method"]
  env = p["envs"]["room"]
  assert env["num_walls"] > 0 and env["ncon"] > 0 and env["contact_rows"] == env["ncon"]
  assert env["nefc"] >= env["ncon"]  # each contact has at least its normal row
  assert [row["batch"] for row in env["rows"]] == [4]
  for row in env["rows"]:
    assert "error" not in row, row
    s, sh = row["s_per_step"], row["shares"]
    assert set(s) == {"collision", "constraint", "solve", "step"}
    assert set(sh) == {"collision", "constraint", "solve", "rest"}
    for k, v in s.items():
      assert _positive(v), (k, row)
      assert _positive(row["compile_s"][k]) and row["reps"][k] >= 1
    for k, v in sh.items():
      assert math.isfinite(v) and 0.0 <= v <= 1.0, (k, row)
    assert abs(sum(sh.values()) - 1.0) < 1e-6
    # the whole step contains every stage: it can't be much faster than the slowest one
    assert s["step"] >= 0.5 * max(s["collision"], s["constraint"], s["solve"]), row
    parts = s["collision"] + s["constraint"] + s["solve"]
    assert sh["rest"] == pytest.approx(max(s["step"] - parts, 0.0) / max(s["step"], parts))
    assert row["physics_steps_per_s"] == pytest.approx(row["batch"] / s["step"])
    assert 0 <= row["active_contacts_mean"] <= env["ncon"]


@pytest.mark.timeout(300)  # ~60 s on an idle 2-core CPU: 4 compiles (3 maps, maze with 3 robots)
def test_env_throughput_scale_quick(tmp_path, monkeypatch):
  from relay_mjx.envs import default_config
  from relay_mjx.maps.boxes import wall_boxes
  from relay_mjx.maps.layout import load_map

  bench = _load("env_throughput")
  # a case that errors (no corridor lesson 9) must be recorded and not stop the run
  monkeypatch.setattr(bench, "SCALE_MAPS", bench.SCALE_MAPS[:2] + (("broken", "corridor", 9),)
                      + bench.SCALE_MAPS[2:])
  out = tmp_path / "scale.json"
  bench.main(["--quick", *NO_BUDGET, "--scale", "--scale-robots", "1,3", "--out", str(out)])
  r = json.loads(out.read_text())
  assert r["settings"]["phases"] == ["scale"] and r["envs"] == {}
  rows = {row["case"]: row for row in r["scale"]["rows"]}
  assert list(rows) == ["room", "corridor", "broken", "maze", "maze/robots=1", "maze/robots=3"]
  assert "lesson" in rows["broken"]["error"] and "physics_steps_per_s" not in rows["broken"]
  walls = {}
  for case in ("room", "corridor", "maze"):
    row = rows[case]
    assert "error" not in row, row
    assert row["map"] == case and row["group"] == "walls" and row["num_robots"] == 1
    # what the scene should be built from: the map's wall boxes, split as its env's config says
    kind, lesson = {"room": ("room", 3), "corridor": ("corridor", 1), "maze": ("corridor", 2)}[case]
    cells = default_config(kind, lesson).scene.wall_max_cells
    walls[case] = len(wall_boxes(load_map(case), max_cells=cells))
    assert row["num_walls"] == walls[case]
  assert walls["room"] < walls["corridor"] <= walls["maze"]
  for n in (1, 3):
    row = rows[f"maze/robots={n}"]
    assert "error" not in row, row
    assert row["group"] == "robots" and row["num_robots"] == n
    assert row["num_walls"] == walls["maze"]
  assert rows["maze/robots=1"]["same_as"] == "maze"  # identical scene: not measured twice
  assert rows["maze/robots=3"]["ncon"] > rows["maze"]["ncon"]  # more movers, more pairs
  for case, row in rows.items():
    if case == "broken":
      continue
    assert row["batch"] == 4
    for k in ("physics_steps_per_s", "env_steps_per_s", "compile_s", "wall_s"):
      assert _positive(row[k]), (k, row)
    assert row["physics_steps_per_s"] == pytest.approx(row["env_steps_per_s"] * row["substeps"])
    assert row["nonfinite"] == 0


def test_a_points_train_curve_is_its_train_csv_thinned(tmp_path):
  """time_to_success keeps a run's train.csv as ``train_curve``: every row of a short one; of a
  long one at most TRAIN_CURVE_ROWS, evenly spaced, ending on the last row (once); a blank
  episode success (no episode ended) stays None and a half-written last line is dropped."""
  tts = _load("time_to_success")
  path = tmp_path / "train.csv"
  head = "lesson,env_steps,wall_time_s,train_time_s,sps,episodes,episode_success,"
  head += "episode_return,critic_loss,actor_loss,alpha,nonfinite\n"
  row = lambda i, ok: f"1,{i * 100},{i / 10},{i / 10},1000,4,{ok},1.0,0.5,-1.0,0.1,0\n"
  path.write_text(head + row(1, "0.25") + row(2, ""))
  assert tts.train_curve(str(path)) == [[100, 0.1, 0.25, 0.1, 0.5], [200, 0.2, None, 0.1, 0.5]]
  for n in (401, 450, 1000):
    path.write_text(head + "".join(row(i, "0.5") for i in range(1, n + 1)) + "1,99")
    curve = tts.train_curve(str(path))
    steps = [c[0] for c in curve]
    assert len(curve) <= tts.TRAIN_CURVE_ROWS and steps[0] == 100 and steps[-1] == n * 100
    assert steps == sorted(set(steps)), n  # no row twice
    gaps = np.diff(steps[:-1])
    assert len(set(gaps)) == 1 and len(curve) >= tts.TRAIN_CURVE_ROWS // 2, n
  assert tts.train_curve(str(tmp_path / "none.csv")) == []  # a learner that writes none


def test_time_to_success_sweep_grid_resume_and_best(tmp_path):
  """The learner-tuning sweep: every (setting, seed) of the grid runs once, the file is rewritten
  after each, --resume keeps an earlier run's points and refuses another sweep's file, and the
  best setting is the fastest one every seed of which reached the target (training injected)."""
  tts = _load("time_to_success")
  sweep = tts.parse_sweep(["sac.num_envs=512,2048", "sac.batch_size=256"])
  settings = tts.grid(sweep)
  assert settings == [{"sac.num_envs": "512", "sac.batch_size": "256"},
                      {"sac.num_envs": "2048", "sac.batch_size": "256"}]
  with pytest.raises(SystemExit, match="KEY=V1"):
    tts.parse_sweep(["sac.num_envs"])
  pair = tts.parse_sweep(["sac.num_envs=512,2048", "sac.batch_size=256,1024"])
  assert tts.grid(pair, zipped=True) == [{"sac.num_envs": "512", "sac.batch_size": "256"},
                                         {"sac.num_envs": "2048", "sac.batch_size": "1024"}]
  assert len(tts.grid(pair)) == 4
  with pytest.raises(SystemExit, match="--zip: every --sweep needs as many values"):
    tts.grid(sweep, zipped=True)
  assert tts.parse_sweep(["sac.hidden_sizes=(256, 256);(512, 512)"]) == [
      ("sac.hidden_sizes", ["(256, 256)", "(512, 512)"])]
  # 512 reaches the target in 100 s on seed 0 and never on seed 1; 2048 in 40 and 60 s
  times = {("512", 0): 100.0, ("512", 1): None, ("2048", 0): 40.0, ("2048", 1): 60.0}
  calls = []

  def runner(config, setting, fixed, seed, budget, cache_dir=None, learner="ours"):
    calls.append((setting["sac.num_envs"], seed))
    t = times[(setting["sac.num_envs"], seed)]
    return dict(time_to_success_s=t, success=0.95 if t else 0.5, process_wall_s=budget)

  out = str(tmp_path / "tts.json")
  prov = dict(commit="abc", device="cpu", command="x")
  r = tts.sweep("room_l1", settings[:1], [], [0, 1], 120.0, out, prov, [], runner=runner,
                say=lambda *_: None)
  assert calls == [("512", 0), ("512", 1)] and r["best"] is None  # seed 1 never reached it
  kept = tts.earlier_points(out, "room_l1", [], 120.0, "abc")
  assert len(kept) == 2
  r = tts.sweep("room_l1", settings, [], [0, 1], 120.0, out, prov, kept, runner=runner,
                say=lambda *_: None)
  assert calls[2:] == [("2048", 0), ("2048", 1)]  # the kept points did not run again
  rows = {row["setting"]["sac.num_envs"]: row for row in r["settings"]}
  assert rows["512"]["seeds_reached"] == 1 and rows["512"]["median_time_to_success_s"] == 100.0
  assert rows["2048"]["median_time_to_success_s"] == 50.0
  assert r["best"]["setting"]["sac.num_envs"] == "2048"
  assert json.loads(open(out).read())["points"] == r["points"]
  with pytest.raises(SystemExit, match="another sweep"):
    tts.earlier_points(out, "room_l1", [], 60.0, "abc")  # another budget
  # interrupted during a point: the file keeps the points before it and that point's curve,
  # marked as an error, which --resume runs again
  def cut(config, setting, fixed, seed, budget, cache_dir=None, learner="ours"):
    if seed == 1:
      raise tts.Cut(dict(error="interrupted: ...", process_wall_s=7.0, curve=[[10, 5.0, 0.5, 0]]))
    return runner(config, setting, fixed, seed, budget)
  cut_out = str(tmp_path / "cut.json")
  with pytest.raises(SystemExit, match="interrupted during .*seed=1: 1 finished point"):
    tts.sweep("room_l1", settings[:1], [], [0, 1], 120.0, cut_out, prov, [], runner=cut,
              say=lambda *_: None)
  points = json.loads(open(cut_out).read())["points"]
  assert [p["seed"] for p in points] == [0, 1] and points[1]["curve"] == [[10, 5.0, 0.5, 0]]
  assert [p["seed"] for p in tts.earlier_points(cut_out, "room_l1", [], 120.0, "abc")] == [0]


def test_a_failed_points_log_tail_keeps_the_traceback_without_import_notices():
  tts = _load("time_to_success")
  out = "\n".join(["Module jax.x was imported", "Traceback (most recent call last):",
                   *[f'  File "loop.py", line {i}, in _train' for i in range(50)],
                   "Failed to import warp", "jax.errors.JaxRuntimeError: INTERNAL: boom"])
  tail = tts.log_tail(out)
  assert len(tail) == tts.LOG_TAIL_LINES and tail[-1].endswith("INTERNAL: boom")
  assert not any(ln.startswith(tts.LOG_NOISE) for ln in tail)
  assert tts.log_tail(out, 3) == ['  File "loop.py", line 48, in _train',
                                  '  File "loop.py", line 49, in _train',
                                  "jax.errors.JaxRuntimeError: INTERNAL: boom"]
  assert tts.log_tail("") == [] and tts.log_tail(None) == []


def test_a_point_cut_after_its_confirmation_counts_as_reached_and_is_kept(tmp_path):
  """A sweep point whose process was cut while it wrote its results, after a confirmed success
  at the run's target (the target read from the config.json the run wrote): it reached the
  target at the confirmation's wall time, and --resume keeps it. A confirmation below the
  target, or an unknown target, leaves an error that --resume runs again."""
  tts = _load("time_to_success")
  wd = tmp_path / "run"
  wd.mkdir()
  assert tts._target(str(wd)) is None  # no config.json yet
  (wd / "config.json").write_text(json.dumps({"train": {"target_success": 0.9}}))
  assert tts._target(str(wd)) == 0.9
  curve = [[100, 20.0, 0.93, 0, 0.6], [100, 21.5, 0.88, 1, None],
           [200, 30.0, 0.95, 0, 0.8], [200, 31.8, 0.91, 1, None], [300, 40.0, 0.97, 0, 0.9]]
  below = tts.cut_point(dict(curve=curve[:2], train_curve=[]), 0.9, 33.0)
  assert "error" in below and "time_to_success_s" not in below
  assert "error" in tts.cut_point(dict(curve=curve, train_curve=[]), None, 33.0)
  p = tts.cut_point(dict(curve=curve, train_curve=[]), 0.9, 45.0)
  assert "error" not in p and p["time_to_success_s"] == 31.8 and p["env_steps_to_success"] == 200
  assert p["stopped_by"] == tts.CUT_AFTER_TARGET and p["process_wall_s"] == 45.0

  def runner(config, setting, fixed, seed, budget, cache_dir=None, learner="ours"):
    if seed == 1:
      raise tts.Cut(p)
    return dict(time_to_success_s=50.0, success=0.95, process_wall_s=budget)
  out = str(tmp_path / "tts.json")
  prov = dict(commit="abc", device="cpu", command="x")
  with pytest.raises(SystemExit, match="seed=1 after its confirmed success at 31.8 s: 2 finished"):
    tts.sweep("room_l1", [{}], [], [0, 1, 2], 120.0, out, prov, [], runner=runner,
              say=lambda *_: None)
  kept = tts.earlier_points(out, "room_l1", [], 120.0, "abc")
  assert [q["seed"] for q in kept] == [0, 1]
  r = tts.sweep("room_l1", [{}], [], [0, 1, 2], 120.0, out, prov, kept,
                runner=lambda *a, **k: dict(time_to_success_s=60.0, success=0.95,
                                            process_wall_s=70.0),
                say=lambda *_: None)
  assert r["settings"][0]["seeds_reached"] == 3 and r["best"]["median_time_to_success_s"] == 50.0


def test_relay_sweep_pools_per_folder_reports_a_broken_map_and_resumes(tmp_path, monkeypatch):
  """benchmarks/relay_sweep.py's bookkeeping, with the relay rollout replaced by canned outcomes
  (the rollout itself is tests/test_relay.py's): rows per map and variant, pooled per folder, a
  map with no valid relay reported by name, and --resume running only what is missing."""
  import numpy as np
  sweep = _load("relay_sweep")
  calls = []

  def fake(env, act, key, episodes, steps=None, **kw):
    calls.append(env.layout.source)
    won = np.arange(episodes) < (episodes // 2 if "b" in os.path.basename(env.layout.source)
                                 else episodes)
    z = np.zeros(episodes, np.int32)
    return dict(delivered=won, t_delivered=np.where(won, 300, 2500), handovers=z + 2,
                collisions=z, interference=z, wait_steps=z, forced_handovers=z)

  monkeypatch.setattr(sweep, "evaluate_relay", fake)
  folder = tmp_path / "set"
  folder.mkdir()
  corridor = open(os.path.join(ROOT, "maps", "corridor.txt"), encoding="utf-8").read()
  (folder / "map_a.txt").write_text(corridor)
  (folder / "map_b.txt").write_text(corridor)
  room = open(os.path.join(ROOT, "maps", "room.txt"), encoding="utf-8").read()
  (folder / "map_c.txt").write_text(room.replace("T", "."))  # no target: no valid relay
  out = tmp_path / "sweep.json"
  args = ["--maps", str(folder), "--episodes", "4", "--variants", "before,after", "--out",
          str(out)]
  r = sweep.main(args)
  assert len(calls) == 4  # two valid maps x two variants
  assert "error" in r["maps"]["set/map_c.txt"] and "map_c" not in "".join(calls)
  assert r["maps"]["set/map_a.txt"]["after"]["success"] == 1.0
  assert r["maps"]["set/map_b.txt"]["before"]["success"] == 0.5
  pooled = json.loads(out.read_text())["pooled"]["set"]
  assert pooled["after"]["episodes"] == 8 and pooled["after"]["success"] == 0.75
  assert pooled["after"]["maps"] == 2
  calls.clear()
  sweep.main(args + ["--resume"])
  assert calls == []  # every row was there
  assert json.loads(out.read_text())["handover_patience"] == 150  # the relay config's default
  # another handover patience is another sweep: --resume keeps none of its rows
  r = sweep.main(args + ["--resume", "--patience", "0"])
  assert len(calls) == 4 and r["handover_patience"] == 0
  # rows carry their machine; a variant whose policies changed since runs again, the others
  # keep their rows and their machine (as do rows of a file from before rows named it)
  sweep.main(args)
  old = json.loads(out.read_text())
  assert old["maps"]["set/map_a.txt"]["after"]["device"] == old["device"]
  old["policy_digests"]["after"] = dict(room="another policy")
  for row in old["maps"].values():
    for v in ("before", "after"):
      if v in row:
        row[v].pop("device")
  old["device"] = "the other machine"
  out.write_text(json.dumps(old))
  calls.clear()
  r = sweep.main(args + ["--resume"])
  assert len(calls) == 2  # "after" on the two valid maps
  assert r["maps"]["set/map_a.txt"]["before"]["device"] == "the other machine"
  assert r["maps"]["set/map_a.txt"]["after"]["device"] != "the other machine"


def test_relay_sweep_runs_named_skills_and_refuses_a_malformed_variant(tmp_path, capsys):
  sweep = _load("relay_sweep")
  sk = sweep.skills_for("skills:heuristic_walls/heuristic/heuristic")
  assert sk.sources == dict(room="heuristic_walls", corridor="heuristic", standby="heuristic")
  for bad in ("skills:heuristic", "skills:heuristic//heuristic"):
    with pytest.raises(SystemExit):
      sweep.main(["--maps", os.path.join(ROOT, "maps", "corridor.txt"), "--variants",
                  f"after,{bad}", "--out", str(tmp_path / "x.json")])
    assert "skills:ROOM/CORRIDOR/STANDBY" in capsys.readouterr().err


def test_reward_terms_add_up_to_the_return_and_refuse_held_out_maps(tmp_path, capsys):
  bench = _load("reward_terms")
  with pytest.raises(SystemExit):
    bench.main(["--maps", "gen:9200-9201"])
  assert "are held out; diagnose the reward on training seeds" in capsys.readouterr().err
  out = tmp_path / "terms.json"
  r = bench.main(["--maps", "gen:0-1", "--policies", "", "--episodes", "4",
                  "--set", "env.episode_length=6", "--set", "env.reward.scales.collision=-2.0",
                  "--out", str(out)])
  assert json.loads(out.read_text())["policies"].keys() == {"heuristic"}
  h = r["policies"]["heuristic"]
  assert r["scales"]["collision"] == -2.0 and 0 < h["length"] <= 6
  # the terms, scaled as the reward scales them, are the whole return
  assert abs(sum(h["terms"].values()) - h["return"]) < 1e-4, h
  assert h["terms"]["reach"] != 0.0  # the robots moved towards their push points
  with pytest.raises(SystemExit):
    bench.main(["--map", "room", "--lesson", "4"])
  assert "room lessons are [1, 2, 3]" in capsys.readouterr().err
  # one shipped map's own task at lesson 1, a policy given as a run directory
  pol = os.path.join(ROOT, "results", "policies", "room_l1")
  r = bench.main(["--map", "room", "--lesson", "1", "--policies", pol, "--episodes", "4",
                  "--set", "env.episode_length=6", "--out", str(out)])
  assert (r["lesson"], r["maps"]) == (1, "room") and set(r["policies"]) == {"heuristic", pol}
  assert abs(sum(r["policies"][pol]["terms"].values()) - r["policies"][pol]["return"]) < 1e-4


def test_reward_terms_runs_each_policy_in_its_own_frame_on_the_shared_task():
  bench = _load("reward_terms")
  from relay_mjx.envs import default_config
  task = default_config("corridor", 2)
  with task.unlocked():
    task.maps, task.relay_legs = "gen:0-3", True
    task.reward.scales.collision = -7.0
  own = bench._acting(os.path.join(ROOT, "results", "policies", "corridor_l2"), task)
  assert own.obs_frame == "field" != task.obs_frame  # it was trained in the field frame
  # the task is the benchmark's: the same starts, maps and reward for every policy
  assert own.start.to_dict() == task.start.to_dict() and own.maps == "gen:0-3"
  assert own.reward.scales.collision == -7.0 and own.relay_legs


def test_episode_ends_summary_describes_the_failed_episodes():
  """episode_ends: success over episodes; distances and the end's contact share of the failures
  only (the frozen state of an episode that ended is its last)."""
  ends = _load("episode_ends")
  T = 60
  dist = np.stack([np.linspace(3.0, 0.1, T), np.full(T, 2.0), np.linspace(3.0, 1.0, T)])
  success = np.array([True, False, False])
  contact = np.zeros((3, T))
  contact[1, -ends.TAIL:] = 1.0  # pushes to the end; episode 2 stops pushing
  r = ends.summarise(dict(dist=dist, success=success, contact=contact,
                          start=np.array([3.0, 2.0, 3.0])))
  assert r["success"] == pytest.approx(1 / 3) and r["failed"] == 2
  assert r["final_dist_median"] == pytest.approx(1.5)  # episodes 1 (2.0) and 2 (1.0)
  assert r["closest_dist_median"] == pytest.approx(1.5)
  assert r["contact_share_last_steps_median"] == pytest.approx(0.5)
  assert r["start_dist_median"] == pytest.approx(3.0)


def test_the_eval_gate_replay_takes_off_the_evals_a_higher_gate_skips():
  """benchmarks/eval_gate_replay.py: under a higher gate the evals whose training window fell
  short are skipped (with a failed confirmation after one), their time taken off the recorded
  time to success; where the eval that reached the target would be skipped, or the record
  cannot tell, no time is made up. An eval past the budget always runs."""
  egr = _load("eval_gate_replay")
  # [env_steps, wall, success, confirm, train_success]: evals at 100..400; 200 reached the
  # target but failed its confirmation; 400 reached and confirmed it at 50 s
  curve = [[100, 12.0, 0.1, 0, 0.55], [200, 22.0, 0.92, 0, 0.65], [200, 24.0, 0.7, 1, None],
           [300, 34.0, 0.5, 0, 0.95], [400, 45.0, 0.95, 0, 0.85], [400, 50.0, 0.93, 1, None]]
  trained = [[100, 10.0], [200, 20.0], [300, 32.5], [400, 43.0]]  # each call's end
  point = dict(setting={}, seed=0, time_to_success_s=50.0, curve=curve,
               train_curve=[[e, w, None, None, None] for e, w in trained])
  same = egr.replay(point, 0.5, 0.5, 100.0)
  assert same == dict(time_to_success_s=50.0, saved_s=0.0, evals_skipped=0)
  # 0.6 skips the eval at 100 (2 s); 0.7 also the one at 200 and its confirmation (2 + 2 s)
  assert egr.replay(point, 0.6, 0.5, 100.0)["time_to_success_s"] == 48.0
  assert egr.replay(point, 0.7, 0.5, 100.0) == dict(time_to_success_s=44.0, saved_s=6.0,
                                                     evals_skipped=2)
  # 0.9 would skip the eval that reached the target (training at 0.85): not known
  assert egr.replay(point, 0.9, 0.5, 100.0)["time_to_success_s"] is None
  # ... unless it came after the budget: the lesson's last eval runs whatever the gate
  late = egr.replay(point, 0.9, 0.5, 40.0)  # evals at 45 s and after run regardless
  assert late == dict(time_to_success_s=44.0, saved_s=6.0, evals_skipped=2), late
  # below the gate it ran with, or without the training success of an ungated run: nothing
  assert egr.replay(point, 0.4, 0.5, 100.0)["time_to_success_s"] is None
  old = dict(point, curve=[[*r[:4], None] for r in curve])
  assert egr.replay(old, 0.6, 0.0, 100.0)["time_to_success_s"] is None
  # a skipped eval without its train row (a thinned train curve): not made up
  thin = dict(point, train_curve=point["train_curve"][1:])
  assert egr.replay(thin, 0.6, 0.5, 100.0)["time_to_success_s"] is None


def test_compile_flags_records_a_variant_xla_refuses_and_checks_its_input(tmp_path):
  """benchmarks/compile_flags.py: each variant is its own process, so flags XLA does not know
  fail that variant alone, with XLA's own message kept in the file; bad arguments are refused
  before any process starts."""
  bench = _load("compile_flags")
  out = tmp_path / "cf.json"
  assert bench.main(["--variant", "bad=--xla_no_such_flag_here=1", "--out", str(out)]) == 0
  r = json.loads(out.read_text())
  bad = r["variants"]["bad"]
  assert bad["returncode"] != 0 and "compile_s" not in bad
  assert any("xla_no_such_flag_here" in line for line in bad["error"]), bad
  assert r["config"] == "room_l1_fast" and r["commit"]
  for argv, said in ((["--variant", "noequals"], "expected NAME=FLAGS"),
                     (["--variant", "a=", "--variant", "a=x"], "given twice"),
                     (["--calls", "0"], "at least 1"),
                     (["--config", "no_such_config"], "not a shipped config"),
                     (["--set", "sac.num_envs=-3"], "--set")):
    with pytest.raises(SystemExit) as e:
      bench.main([*argv, "--out", str(tmp_path / "x.json")])
    assert said in str(e.value), (argv, e.value)


def test_compile_flags_keeps_a_childs_result_compares_with_base_and_records_a_timeout(
    tmp_path, monkeypatch):
  """benchmarks/compile_flags.py's parent: a child's RESULT line is its record even when the
  child then exits non-zero; a child with no RESULT line is an error saying so; each variant
  is set against ``base``; a variant past --timeout-s is recorded as timed out and the next
  one still runs."""
  import subprocess
  bench = _load("compile_flags")
  res = dict(compile_s=10.0, median_call_s=0.5, median_eval_call_s=2.0, policy_checksum=1.0)

  def done(rc, result=None, err=""):
    out = "noise\n" + ("RESULT " + json.dumps(result) if result else "")
    return subprocess.CompletedProcess([], rc, stdout=out, stderr=err)
  base = bench._row("f0", done(0, res), 12.0)
  fast = bench._row("f1", done(-6, dict(res, compile_s=4.0, median_call_s=1.0)), 6.0)
  quiet = bench._row("f2", done(0, err="some log\nlast"), 1.0)
  assert fast["returncode"] == -6 and fast["compile_s"] == 4.0  # kept despite the crash
  assert quiet["error"][0] == "exited 0 but printed no RESULT line"
  rows = dict(base=base, fast=fast, quiet=quiet)
  bench._compare(rows)
  assert (fast["compile_saved_s"], fast["call_time_ratio"], fast["eval_time_ratio"]) == (
      6.0, 2.0, 1.0)
  assert fast["same_numerics_as_base"] and base["compile_saved_s"] == 0.0
  assert "compile_saved_s" not in quiet
  calls, real_run = [], subprocess.run

  def fake_run(argv, **kw):
    if "--child" not in argv:  # provenance's git, say
      return real_run(argv, **kw)
    calls.append(kw["env"]["XLA_FLAGS"])
    if len(calls) == 1:
      raise subprocess.TimeoutExpired(argv, kw["timeout"])
    return done(0, res)
  monkeypatch.setattr(bench.subprocess, "run", fake_run)
  out = tmp_path / "cf.json"
  assert bench.main(["--variant", "slow=--a", "--variant", "base=--b", "--timeout-s", "7",
                     "--out", str(out)]) == 0
  r = json.loads(out.read_text())
  assert calls == ["--a", "--b"]
  assert r["variants"]["slow"]["error"] == "timed out after 7 s (--timeout-s)"
  assert r["variants"]["base"]["compile_s"] == 10.0 and r["timeout_s"] == 7.0
  # --no-eval reaches every child; rows without an eval are compared on the rest
  argvs = []

  def no_eval_run(argv, **kw):
    if "--child" not in argv:
      return real_run(argv, **kw)
    argvs.append(argv)
    return done(0, {k: v for k, v in res.items() if k != "median_eval_call_s"})
  monkeypatch.setattr(bench.subprocess, "run", no_eval_run)
  assert bench.main(["--variant", "base=--b", "--variant", "o=--c", "--no-eval",
                     "--out", str(out)]) == 0
  r = json.loads(out.read_text())
  assert all("--no-eval" in a for a in argvs) and len(argvs) == 2
  assert r["eval"] is False and "--no-eval" in r["command"]
  assert r["variants"]["o"]["call_time_ratio"] == 1.0
  assert "eval_time_ratio" not in r["variants"]["o"]
