"""Wall-clock time to a confirmed success, across learner settings: the learner-tuning sweep.

    python benchmarks/time_to_success.py --config room_l1 --sweep sac.num_envs=512,2048,8192,16384
        [--sweep sac.batch_size=512,2048 ...] [--set KEY=VALUE ...] [--seeds 0,1]
        [--budget-s 240] [--out results/time_to_success_<config>_<device>.json] [--resume]
        [--zip] [--cache-dir DIR] [--learner ours|brax]

Every point of the grid (the product of the ``--sweep`` lists, each with the ``--set`` options
and each seed; a list holding commas, such as tuples, is split on ``;``; ``--zip`` pairs the
lists value by value instead, to grow settings together) is one fresh
``python train.py --config C`` process in its own work dir, with
an empty persistent compilation cache, so the time includes every compile a first run pays
(``train.max_wall_time_s`` = ``--budget-s``, stopping at the config's target once an eval of
``final_eval_episodes`` confirms it). One point runs at a time: points sharing a GPU would time
each other. Per point the file holds the loop's time to the first confirmed target
(``time_to_success_s``: from the start of ``train()``, envs, compiles and evals included; None
if the budget ran out first), the whole process's wall time, env steps to the target, the first
train call (compile plus one call) and the final success. Per setting: the median over seeds
that reached the target, and how many did. ``best`` is the setting with the smallest median
among those where every seed reached it. ``--learner brax`` runs Brax's stock SAC on
the same env and settings instead (`benchmarks/brax_sac_run.py`: its time runs, as ours does,
from just before its envs are built, compiles included, to its first eval of
``final_eval_episodes`` at the target); its default file ends in ``_brax``.

The file is rewritten after every point. ``--resume`` keeps the points an earlier run of the same
config, overrides, budget and commit wrote to ``--out`` and runs the rest (a call cut short goes
on where it stopped; a point cut after its confirmed success at the target counts as reached,
at the confirmation's time, and is kept). ``--plot`` draws time to success against the first
``--sweep`` key beside the file (``.png``).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import shlex
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable

CHILD_ENV = dict(os.environ)  # the training processes get the caller's environment
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from relay_mjx import compile_cache, provenance, xla_flags  # noqa: E402


def parse_sweep(items: list[str]) -> list[tuple[str, list[str]]]:
  """``["sac.num_envs=512,2048", ...]`` -> ``[("sac.num_envs", ["512", "2048"]), ...]``."""
  out = []
  for it in items:
    key, sep, vals = it.partition("=")
    # values holding commas (tuples: "sac.hidden_sizes=(256, 256);(512, 512)") split on ";"
    values = [v.strip() for v in vals.split(";" if ";" in vals else ",") if v.strip()]
    if not sep or not key or not values:
      raise SystemExit(f"--sweep {it!r}: expected KEY=V1,V2,...")
    if key in dict(out):
      raise SystemExit(f"--sweep {key} given twice")
    out.append((key, values))
  return out


def grid(sweep: list[tuple[str, list[str]]], zipped: bool = False) -> list[dict[str, str]]:
  """Every combination of the sweep's values, in the order given (the first key slowest); with
  ``zipped``, the i-th values of every key together (the lists must be equally long)."""
  keys = [k for k, _ in sweep]
  if zipped:
    lengths = {len(v) for _, v in sweep}
    if len(lengths) > 1:
      raise SystemExit("--zip: every --sweep needs as many values (" + ", ".join(
          f"{k}: {len(v)}" for k, v in sweep) + ")")
    return [dict(zip(keys, combo)) for combo in zip(*(v for _, v in sweep))]
  return [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in sweep))]


def point_id(setting: dict[str, str], seed: int) -> str:
  return " ".join(f"{k}={v}" for k, v in setting.items()) + f" seed={seed}"


def run_point(config: str, setting: dict[str, str], fixed: list[str], seed: int,
              budget_s: float, cache_dir: str | None = None,
              learner: str = "ours") -> dict[str, Any]:
  """One fresh training process (its own work dir; an empty compile cache, or ``cache_dir``'s
  as the points before it left it): its measurements."""
  tmp = tempfile.mkdtemp(prefix="relay_mjx_tts_")
  env = {k: v for k, v in CHILD_ENV.items() if not k.startswith("JAX_COMPILATION")}
  env[compile_cache.ENV] = cache_dir or os.path.join(tmp, "xla")
  entries_before = compile_cache.entries(env[compile_cache.ENV])
  wd = os.path.join(tmp, "run")
  sets = [f"train.max_wall_time_s={budget_s}", "train.progress_bar=False",
          "train.publish=False", "checkpoint.every_s=0", *fixed,
          *(f"{k}={v}" for k, v in setting.items())]
  script = "train.py" if learner == "ours" else os.path.join("benchmarks", "brax_sac_run.py")
  cmd = [sys.executable, script, "--config", config, "--workdir", wd, "--seed", str(seed)]
  for s in sets:
    cmd += ["--set", s]
  t = time.time()
  try:
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
      stdout, stderr = proc.communicate()
    except KeyboardInterrupt:
      # Ctrl-C, or a `timeout -s INT` around the sweep: the training process (which may have
      # had the signal too) checkpoints and ends; its evaluations so far are kept
      _end(proc)
      raise Cut(cut_point(_curves(wd), _target(wd), round(time.time() - t, 1)))
    wall = time.time() - t
    if proc.returncode != 0:
      tail = log_tail(stderr or stdout)
      return dict(error=f"{os.path.basename(script)} exited {proc.returncode}: "
                  + " | ".join(tail[-3:]), log_tail=tail, process_wall_s=round(wall, 1),
                  train_curve=train_curve(os.path.join(wd, "train.csv")))
    with open(os.path.join(wd, "eval.json"), encoding="utf-8") as f:
      ev = json.load(f)
    if ev.get("error"):  # a Brax run that failed writes its error instead of a result
      return dict(error=ev["error"], process_wall_s=round(wall, 1))
    curves = _curves(wd)
  finally:
    shutil.rmtree(tmp, ignore_errors=True)
  first = ev.get("first_success_at_target")
  return dict(
      time_to_success_s=None if first is None else round(first["wall_time_s"], 1),
      env_steps_to_success=None if first is None else first["env_steps"],
      process_wall_s=round(wall, 1), wall_time_s=round(ev["wall_time_s"], 1),
      first_train_call_s=None if ev.get("compile_s") is None else round(ev["compile_s"], 1),
      startup=ev.get("startup"), success=ev["success"], success_ci95=ev.get("success_ci95"),
      train_time_s=ev.get("train_time_s"), eval_s=ev.get("eval_s"),
      checkpoint_s=ev.get("checkpoint_s"),
      env_steps=ev["env_steps"], stopped_by=ev.get("stopped_by"),
      cache_entries_before=entries_before,
      target_success=ev["config"]["train"]["target_success"], **curves)


# lines of a failed point's output that say nothing about the failure (import notices)
LOG_NOISE = ("Module ", "Failed to import")
LOG_TAIL_LINES = 40


def log_tail(text: str, n: int = LOG_TAIL_LINES) -> list[str]:
  """The last ``n`` lines of a failed point's output, without `LOG_NOISE` lines: enough of the
  traceback to say where it failed (the error's own last lines often do not)."""
  return [ln for ln in (text or "").strip().splitlines() if not ln.startswith(LOG_NOISE)][-n:]


class Cut(Exception):
  """The sweep was interrupted during a point: ``point`` holds what its process left."""

  def __init__(self, point: dict[str, Any]):
    super().__init__(point.get("error") or point.get("stopped_by"))
    self.point = point


CUT_AFTER_TARGET = "target, then cut"  # a cut point's stopped_by where its curve holds the target


def first_confirmation(curve: list[list] | None, target: float | None) -> list | None:
  """The first row of an eval curve (`eval_curve`) that confirms a success at ``target``; None
  if none does (or the target is unknown)."""
  for row in curve or []:
    if row[3] and target is not None and row[2] >= target:
      return row
  return None


def cut_point(curves: dict[str, list], target: float | None, wall_s: float) -> dict[str, Any]:
  """What a point cut short leaves: its curves and process wall time. If its eval curve holds a
  confirmed success at ``target`` (the process was cut after it, while it wrote its results),
  the point reached the target then, and counts as finished (--resume keeps it); else it is an
  error, which --resume runs again."""
  point = dict(process_wall_s=wall_s, **curves)
  row = first_confirmation(curves.get("curve"), target)
  if row is None:
    return dict(point, error="interrupted: the sweep was stopped during this point")
  env_steps, wall, success = row[:3]
  return dict(point, time_to_success_s=wall, env_steps_to_success=env_steps, success=success,
              stopped_by=CUT_AFTER_TARGET, target_success=target)


def _target(wd: str) -> float | None:
  """The run's ``train.target_success``, from the config.json it wrote as it started (None if
  it had not)."""
  try:
    with open(os.path.join(wd, "config.json"), encoding="utf-8") as f:
      return float(json.load(f)["train"]["target_success"])
  except (OSError, ValueError, KeyError, TypeError):
    return None


def _end(proc: subprocess.Popen, grace_s: float = 60.0) -> None:
  """Asks ``proc`` to stop as Ctrl-C does (train.py checkpoints first) and waits for it, killing
  it after ``grace_s``. Its pipes are drained meanwhile: a process blocked on a full pipe would
  never end."""
  if proc.poll() is None:
    proc.send_signal(signal.SIGINT)
  try:
    proc.communicate(timeout=grace_s)
  except subprocess.TimeoutExpired:
    proc.kill()
    proc.communicate()


def _curves(wd: str) -> dict[str, list]:
  """A point's run directory's ``curve`` (`eval_curve`) and ``train_curve`` (`train_curve`)."""
  return dict(curve=eval_curve(os.path.join(wd, "metrics.csv")),
              train_curve=train_curve(os.path.join(wd, "train.csv")))


def eval_curve(path: str) -> list[list[float]]:
  """A run's evaluations as ``[env_steps, wall_time_s, success, confirm, train_success]`` rows
  (where the time went between start-up and the target; ``train_success``: the training
  episodes' since the eval before, None if none ended or not recorded); empty where the learner
  writes no metrics.csv. Read here with csv, not through relay_mjx.training: this process must
  not import jax, which could take the GPU's memory from the training processes."""
  if not os.path.exists(path):
    return []
  with open(path, encoding="utf-8", newline="") as f:
    return [[int(float(r["env_steps"])), round(float(r["wall_time_s"]), 1),
             round(float(r["success"]), 4), int(float(r.get("confirm") or 0)),
             round(float(r["train_success"]), 4) if r.get("train_success") else None]
            for r in csv.DictReader(f)]


TRAIN_CURVE_ROWS = 200  # at most this many rows of a point's train curve (evenly thinned)


def train_curve(path: str) -> list[list[float | None]]:
  """A run's train calls (its train.csv) as ``[env_steps, wall_time_s, episode_success,
  alpha, critic_loss]`` rows: what the training did between evaluations, as a collapse or a
  stall far from the target shows there only. At most `TRAIN_CURVE_ROWS` (every k-th and the
  last); empty where the learner writes no train.csv. Read with csv, as `eval_curve`."""
  if not os.path.exists(path):
    return []
  num = lambda v, d=4: round(float(v), d) if v not in (None, "") else None
  rows = []
  with open(path, encoding="utf-8", newline="") as f:
    reader = csv.DictReader(f)
    for r in reader:
      if r.get(reader.fieldnames[-1]) is None:  # a killed process's half-written last line
        continue
      try:
        rows.append([int(float(r["env_steps"])), num(r["wall_time_s"], 1),
                     num(r["episode_success"]), num(r.get("alpha"), 6),
                     num(r.get("critic_loss"), 6)])
      except (KeyError, TypeError, ValueError):  # a field that is not a number
        continue
  k = -(-len(rows) // TRAIN_CURVE_ROWS)
  if k <= 1:
    return rows
  return [rows[i] for i in range(0, len(rows) - 1, k)][:TRAIN_CURVE_ROWS - 1] + rows[-1:]


def summarise(points: list[dict[str, Any]], settings: list[dict[str, str]],
              seeds: list[int]) -> tuple[list[dict[str, Any]], dict[str, Any] | None]:
  """Per setting: the median time over the seeds that reached the target, and how many did;
  the best setting among those every seed of which reached it."""
  rows, best = [], None
  for s in settings:
    mine = [p for p in points if p["setting"] == s and p["seed"] in seeds]
    times = [p["time_to_success_s"] for p in mine if p.get("time_to_success_s") is not None]
    row = dict(setting=s, seeds_run=len(mine), seeds_reached=len(times),
               median_time_to_success_s=statistics.median(times) if times else None)
    rows.append(row)
    if (len(mine) == len(seeds) and len(times) == len(seeds)
        and (best is None or row["median_time_to_success_s"]
             < best["median_time_to_success_s"])):
      best = row
  return rows, best


def sweep(config: str, settings: list[dict[str, str]], fixed: list[str], seeds: list[int],
          budget_s: float, out: str, prov: dict[str, Any], kept: list[dict[str, Any]],
          runner: Callable[..., dict[str, Any]] = run_point, say=print,
          cache_dir: str | None = None, learner: str = "ours") -> dict[str, Any]:
  """Runs every (setting, seed) not in ``kept``, rewriting ``out`` after each."""
  points = list(kept)
  done = {point_id(p["setting"], p["seed"]) for p in points}

  def write():
    rows, best = summarise(points, settings, seeds)
    return provenance.write_json(out, dict(
        name="time_to_success", config=config, learner=learner, overrides=fixed,
        budget_s=budget_s,
        seeds=seeds, sweep_keys=list(settings[0]) if settings else [], points=points,
        compile_cache=cache_mode(cache_dir),
        settings=rows, best=best, method=__doc__.split("\n\n")[1], **prov))

  for setting in settings:
    for seed in seeds:
      pid = point_id(setting, seed)
      if pid in done:
        continue
      say(f"[tts] {config} {pid} ...")
      try:
        r = runner(config, setting, fixed, seed, budget_s, cache_dir, learner)
      except Cut as cut:  # the file keeps the points so far and this one's evaluations
        points.append(dict(setting=setting, seed=seed, **cut.point))
        write()
        if "error" not in cut.point:
          raise SystemExit(f"[tts] interrupted during {pid} after its confirmed success at "
                           f"{cut.point['time_to_success_s']} s: {len(points)} finished point(s) "
                           f"are in {out}; --resume runs the rest") from None
        raise SystemExit(f"[tts] interrupted during {pid}: {len(points) - 1} finished point(s) "
                         f"and this one's {len(cut.point['curve'])} evaluation(s) are in {out}; "
                         "--resume runs it again") from None
      points.append(dict(setting=setting, seed=seed, **r))
      fin = "-" if r.get("success") is None else f"{r['success']:.3f}"
      say(f"[tts] {pid}: " + (r.get("error") or f"time to success {r['time_to_success_s']} s, "
                               f"final {fin}, process {r['process_wall_s']} s"))
      write()
  write()
  with open(out, encoding="utf-8") as f:
    return json.load(f)


def cache_mode(cache_dir: str | None) -> str:
  return "shared: " + cache_dir if cache_dir else "empty at every point"


def earlier_points(out: str, config: str, fixed: list[str], budget_s: float,
                   commit: str, learner: str = "ours",
                   cache_dir: str | None = None) -> list[dict[str, Any]]:
  """The points of an earlier run of the same config, overrides, budget and commit in ``out``
  (errors dropped: they run again); a file of another run is refused, not overwritten."""
  if not os.path.exists(out):
    return []
  try:
    with open(out, encoding="utf-8") as f:
      r = json.load(f)
  except (OSError, json.JSONDecodeError) as e:
    raise SystemExit(f"--resume: cannot read {out}: {e}")
  mine = dict(config=config, overrides=fixed, budget_s=budget_s, commit=commit, learner=learner,
              compile_cache=cache_mode(cache_dir))
  # what files written before a field existed meant by its absence
  before = dict(learner="ours", compile_cache=cache_mode(None))
  other = {k: (r.get(k, before.get(k)), v) for k, v in mine.items()
           if r.get(k, before.get(k)) != v}
  if other:
    raise SystemExit(f"--resume: {out} holds another sweep (" + ", ".join(
        f"{k}: {a!r} there, {b!r} here" for k, (a, b) in other.items()) + "); choose another "
                     "--out or run without --resume")
  return [p for p in r.get("points", []) if "error" not in p]


def plot(result: dict[str, Any], path: str) -> str | None:
  keys = result["sweep_keys"]
  if not keys:
    return None
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  key = keys[0]
  fig, ax = plt.subplots(figsize=(5, 3.4))
  rest = sorted({tuple((k, v) for k, v in r["setting"].items() if k != key)
                 for r in result["settings"]})
  for other in rest:
    rows = [r for r in result["settings"]
            if tuple((k, v) for k, v in r["setting"].items() if k != key) == other]
    xs = [float(r["setting"][key]) for r in rows if r["median_time_to_success_s"] is not None]
    ys = [r["median_time_to_success_s"] for r in rows if r["median_time_to_success_s"] is not None]
    ax.plot(xs, ys, "o-", label=" ".join(f"{k}={v}" for k, v in other) or None)
  ax.set_xscale("log", base=2)
  ax.set_xlabel(key)
  ax.set_ylabel("time to confirmed success (s)")
  ax.set_title(f"{result['config']} on {result['device']}", fontsize=9)
  if rest and rest[0]:
    ax.legend(fontsize=7)
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)
  return path


def main(argv=None) -> dict[str, Any]:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--config", default="room_l1")
  p.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...")
  p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                 help="an override every point shares")
  p.add_argument("--zip", action="store_true",
                 help="pair the --sweep lists value by value instead of taking their product "
                      "(e.g. sac.num_envs and sac.batch_size grown together)")
  p.add_argument("--seeds", default="0")
  p.add_argument("--budget-s", type=float, default=240.0,
                 help="train.max_wall_time_s of each point (it starts after the run's "
                      "build and precompile: a point's process runs for its start-up, the "
                      "budget and a final eval)")
  p.add_argument("--learner", choices=("ours", "brax"), default="ours",
                 help="ours: train.py; brax: Brax's stock SAC on the same env and settings "
                      "(benchmarks/brax_sac_run.py)")
  p.add_argument("--cache-dir", default=None,
                 help="one persistent compile cache for every point, kept between them (default: "
                      "an empty one per point); each point records how full it found it, so a "
                      "second seed of a setting measures a warm start")
  p.add_argument("--out", default=None)
  p.add_argument("--resume", action="store_true")
  p.add_argument("--plot", action="store_true")
  a = p.parse_args(argv)
  try:
    seeds = [int(s) for s in a.seeds.split(",") if s]
  except ValueError:
    raise SystemExit(f"--seeds {a.seeds!r}: expected comma-separated integers")
  if not seeds or a.budget_s <= 0:
    raise SystemExit("--seeds needs at least one seed and --budget-s must be > 0")
  settings = grid(parse_sweep(a.sweep), zipped=a.zip)
  # this process only starts the training processes and records the device: it must not take
  # the GPU's memory from them (JAX preallocates most of it when it first starts a backend)
  os.environ["XLA_PYTHON_CLIENT_PREALLOCATE"] = "false"
  # train.py's XLA flags, for every training process (Brax's too: equal flags) and in this
  # file's provenance, which records what its points ran with
  xla_flags.apply_defaults(CHILD_ENV)
  if "XLA_FLAGS" in CHILD_ENV:
    os.environ["XLA_FLAGS"] = CHILD_ENV["XLA_FLAGS"]
  from env_throughput import platform_name
  out = a.out or os.path.join(ROOT, "results",
                              f"time_to_success_{a.config}_{platform_name()}"
                              + ("_brax" if a.learner == "brax" else "") + ".json")
  cmd = shlex.join(["python", "benchmarks/time_to_success.py",
                    *(argv if argv is not None else sys.argv[1:])])
  prov = provenance.provenance(cmd)
  cache_dir = os.path.abspath(a.cache_dir) if a.cache_dir else None
  kept = (earlier_points(out, a.config, a.set, a.budget_s, prov["commit"], a.learner, cache_dir)
          if a.resume else [])
  r = sweep(a.config, settings, a.set, seeds, a.budget_s, out, prov, kept,
            cache_dir=cache_dir, learner=a.learner)
  print(json.dumps(dict(settings=r["settings"], best=r["best"]), indent=1))
  if a.plot:
    print("plot:", plot(r, os.path.splitext(out)[0] + ".png"))
  return r


if __name__ == "__main__":
  main()
