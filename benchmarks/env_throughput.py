"""Env throughput: the jitted, vmapped MJX ``env.step`` against C MuJoCo stepping the same MJCF.

    python benchmarks/env_throughput.py [--envs room,corridor] [--batches 1,8,64,512,2048]
        [--steps N] [--out results/env_throughput_<device>.json] [--max-seconds S] [--quick]

For each env (``room`` = Room Pushing lesson 3, ``corridor`` = Corridor Helper lesson 2 on the
maze map, which has the most walls; ``kind:lesson`` picks another lesson) and each batch size:

- MJX: ``jax.vmap(env.step)`` scanned over ``--steps`` env steps with ``jax.lax.scan`` inside one
  jit, so no Python runs between steps. Each env gets a random action drawn once and held for the
  whole rollout (so C MuJoCo can be given exactly the same controls). The function is compiled
  ahead of time (``jit(...).lower(...).compile()``: ``compile_s``), called twice to warm up, then
  timed (``block_until_ready``) over repeated calls from the same reset states; ``wall_s`` is the
  median call. Because the executable is AOT-compiled, a retrace (e.g. a weak-typed leaf) would
  raise instead of being silently timed. ``physics_steps_per_s = env_steps_per_s * substeps``.
  The MJX rate includes everything ``env.step`` does besides physics (geometry, reward, obs).
- C MuJoCo: ``mujoco.rollout.rollout`` on ``env.scene.mj_model`` (the model the MJX model was put
  from) from the same reset states (full physics state of each env) with the same constant
  controls, ``steps * substeps`` physics steps, once on all CPU threads (one MjData per thread)
  and once on the calling thread (up to batch 1024: one thread's rate is flat beyond a few
  envs), up to ``--c-max-batch``. C MuJoCo runs in float64, MJX in float32.
  ``max_abs_qpos_diff_vs_mjx`` is the largest final-qpos difference between the two (metres or
  radians): a sanity check that both stepped the same scene, not a correctness test.

The batch stops growing at the first out-of-memory error (recorded in the row) or when the next
batch is predicted to overrun the time budget (``--max-seconds``, shared out over the envs; the
prediction is the last batch's compile time plus its run time scaled linearly with batch size,
an upper bound on accelerators). The JSON is rewritten after every batch, so a run cut off keeps
what it measured. Defaults depend on the platform of ``jax.devices()[0]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from typing import Any

import jax
import mujoco
import numpy as np
from mujoco import rollout

from relay_mjx.envs import make_env
from relay_mjx.provenance import provenance, write_json

ENV_SPECS = {"room": ("room", 3), "corridor": ("corridor", 2)}

# Defaults per platform: (batches, steps, max_seconds, c_max_batch).
# CPU (2 cores): compiling one (env, batch) takes 15-20 s (more on a busy machine) and the maze
# env runs a few hundred to ~1000 env steps/s, so 5 batches x 2 envs fit in ~7 min; the budget
# drops the largest batch when the machine is slow. GPU (H100): each compile takes 10-13 s and
# the maze env's step nearly saturates at 16384 envs (~7 s per 100-step call), so 50 steps per
# call let both envs reach 65536 inside the budget, ~5 min for the whole run.
DEFAULTS = {
    "cpu": dict(batches=(1, 8, 64, 512, 2048), steps=10, max_seconds=420.0, c_max_batch=2048),
    "gpu": dict(batches=(1, 64, 512, 4096, 16384, 65536), steps=50, max_seconds=330.0,
                c_max_batch=4096),
}
QUICK = dict(batches=(1, 8), steps=2, max_seconds=120.0, c_max_batch=8)

FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
# One C thread's rate is flat from a few envs on; larger one-thread batches only cost time.
C_ONE_THREAD_MAX_BATCH = 1024


def platform_name() -> str:
  p = jax.devices()[0].platform
  return "cpu" if p == "cpu" else ("gpu" if p in ("gpu", "cuda", "rocm") else p)


def cpu_threads() -> int:
  try:
    return len(os.sched_getaffinity(0))
  except AttributeError:  # not on Linux
    return os.cpu_count() or 1


def is_oom(e: BaseException) -> bool:
  s = f"{type(e).__name__}: {e}".lower()
  return isinstance(e, MemoryError) or any(k in s for k in (
      "resource_exhausted", "resource exhausted", "out of memory", "failed to allocate",
      "cannot allocate"))


def short(e: BaseException, n: int = 400) -> str:
  s = f"{type(e).__name__}: {e}"
  return s if len(s) <= n else s[:n] + "..."


def parse_ints(s: str) -> tuple[int, ...]:
  out = tuple(int(x) for x in s.split(",") if x.strip())
  if not out or min(out) < 1:
    raise argparse.ArgumentTypeError(f"need positive integers, got {s!r}")
  return out


def parse_args(argv: list[str] | None) -> argparse.Namespace:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--envs", default="room,corridor",
                 help="comma list of room, corridor or kind:lesson (default: room,corridor = "
                      "room lesson 3 and corridor lesson 2, the maze)")
  p.add_argument("--batches", type=parse_ints, default=None,
                 help="comma list of batch sizes, grown in order (default: cpu "
                      f"{','.join(map(str, DEFAULTS['cpu']['batches']))}; gpu "
                      f"{','.join(map(str, DEFAULTS['gpu']['batches']))})")
  p.add_argument("--steps", type=int, default=None,
                 help="env steps per timed call, scanned inside one jit (default: cpu "
                      f"{DEFAULTS['cpu']['steps']}, gpu {DEFAULTS['gpu']['steps']})")
  p.add_argument("--out", default=None,
                 help="output JSON (default: results/env_throughput_<cpu|gpu>.json)")
  p.add_argument("--max-seconds", type=float, default=None,
                 help="time budget of the whole sweep, shared out over the envs (default: cpu "
                      f"{DEFAULTS['cpu']['max_seconds']:.0f}, gpu "
                      f"{DEFAULTS['gpu']['max_seconds']:.0f})")
  p.add_argument("--c-max-batch", type=int, default=None,
                 help="largest batch stepped with C MuJoCo (its rate does not grow past a few "
                      "envs per thread; default: cpu 2048, gpu 4096)")
  p.add_argument("--c-threads", type=int, default=None,
                 help=f"threads of the all-thread C MuJoCo run (default: all, {cpu_threads()})")
  p.add_argument("--min-time", type=float, default=1.0,
                 help="repeat timed calls until this many seconds are timed (at most 5 calls)")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--scene", action="append", default=[], metavar="KEY=VALUE",
                 help="override a scene setting of every env (e.g. max_geom_pairs=4 "
                      "wall_max_cells=6); repeatable")
  p.add_argument("--quick", action="store_true",
                 help="tiny smoke run: batches 1,8, 2 env steps (for tests)")
  a = p.parse_args(argv)
  scene = {}
  for item in a.scene:
    k, _, v = item.partition("=")
    try:
      scene[k] = int(v)
    except ValueError:
      scene[k] = float(v)
  a.scene = scene
  plat = platform_name()
  d = QUICK if a.quick else DEFAULTS.get(plat, DEFAULTS["gpu"])
  a.platform = plat
  a.batches = a.batches or d["batches"]
  a.steps = a.steps or d["steps"]
  a.max_seconds = a.max_seconds if a.max_seconds is not None else d["max_seconds"]
  a.c_max_batch = a.c_max_batch if a.c_max_batch is not None else d["c_max_batch"]
  a.c_threads = a.c_threads or cpu_threads()
  a.out = a.out or os.path.join("results", f"env_throughput_{plat}.json")
  a.env_list = []
  for name in (x.strip() for x in a.envs.split(",") if x.strip()):
    if ":" in name:
      kind, lesson = name.split(":", 1)
      a.env_list.append((name, kind, int(lesson)))
    elif name in ENV_SPECS:
      a.env_list.append((name, *ENV_SPECS[name]))
    else:
      p.error(f"unknown env {name!r}: use room, corridor or kind:lesson")
  if a.steps < 1:
    p.error("--steps must be >= 1")
  return a


# ---------------------------------------------------------------------------------------------
# MJX


def make_rollout(env, steps: int):
  step = jax.vmap(env.step)

  def run(state, action):
    def body(s, _):
      return step(s, action), None

    s, _ = jax.lax.scan(body, state, None, length=steps)
    return s

  return jax.jit(run)


def timed_calls(fn, min_time: float, max_reps: int = 5) -> list[float]:
  times = []
  while not times or (sum(times) < min_time and len(times) < max_reps):
    t = time.perf_counter()
    fn()
    times.append(time.perf_counter() - t)
  return times


def measure_mjx(env, run_fn, state, action, batch: int, steps: int, min_time: float):
  t = time.perf_counter()
  compiled = run_fn.lower(state, action).compile()
  compile_s = time.perf_counter() - t
  warm = []
  for _ in range(2):  # warm-up: the first calls of a fresh executable pay one-off costs
    t = time.perf_counter()
    out = jax.block_until_ready(compiled(state, action))
    warm.append(time.perf_counter() - t)
  holder = {}

  def call():
    holder["out"] = jax.block_until_ready(compiled(state, action))

  times = timed_calls(call, min_time)
  wall = statistics.median(times)
  eps = batch * steps / wall
  row = dict(batch=batch, env_steps_per_s=eps, physics_steps_per_s=eps * env._substeps,
             compile_s=compile_s, wall_s=wall, min_wall_s=min(times), reps=len(times),
             warmup_s=warm)
  return row, holder["out"]


# ---------------------------------------------------------------------------------------------
# C MuJoCo


def c_inputs(env, state, action) -> tuple[np.ndarray, np.ndarray]:
  """Full physics states (B, nstate) of the reset states and the ctrl (B, nu) env.step applies."""
  m = env.scene.mj_model
  d = mujoco.MjData(m)
  qpos = np.asarray(state.data.qpos, np.float64)
  qvel = np.asarray(state.data.qvel, np.float64)
  init = np.empty((qpos.shape[0], mujoco.mj_stateSize(m, FULL)))
  for i in range(qpos.shape[0]):
    mujoco.mj_resetData(m, d)
    d.qpos[:] = qpos[i]
    d.qvel[:] = qvel[i]
    mujoco.mj_getState(m, d, init[i], FULL)
  a = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
  ctrl = np.zeros((qpos.shape[0], m.nu))
  ctrl[:, 2 * env.active:2 * env.active + 2] = a * env.spec.max_speed
  return init, ctrl


def measure_c(env, init, ctrl, nstep: int, threads: int, min_time: float):
  m = env.scene.mj_model
  b = init.shape[0]
  control = np.ascontiguousarray(np.broadcast_to(ctrl[:, None, :], (b, nstep, m.nu)))
  out = np.empty((b, nstep, init.shape[1]))
  data = [mujoco.MjData(m) for _ in range(threads)] if threads > 1 else mujoco.MjData(m)

  def call():
    rollout.rollout(m, data, init, control, state=out, nstep=nstep, persistent_pool=True)

  call()  # warm-up (starts the thread pool)
  times = timed_calls(call, min_time)
  wall = statistics.median(times)
  pps = b * nstep / wall
  row = dict(batch=b, threads=threads, physics_steps_per_s=pps,
             env_steps_per_s=pps / env._substeps, wall_s=wall, min_wall_s=min(times),
             reps=len(times))
  return row, out[:, -1]


# ---------------------------------------------------------------------------------------------


def bench_env(name, kind, lesson, args, deadline, report, save):
  t_env = time.perf_counter()
  env = make_env(kind, lesson=lesson, scene=dict(args.scene))
  m = env.scene.mj_model
  nstep = args.steps * env._substeps
  qpos_slice = slice(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME),
                     mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME) + m.nq)
  res = dict(kind=kind, lesson=lesson, map=env.config.map, num_walls=env.scene.num_walls,
             ngeom=m.ngeom, nq=m.nq, nu=m.nu, substeps=env._substeps,
             timestep=float(m.opt.timestep), steps_per_call=args.steps,
             physics_steps_per_call=nstep, c_threads=args.c_threads, rows=[], c_rows=[],
             best_batch=None, best=None, c_best=None, stopped=None, errors=[])
  report[name] = res
  reset = jax.jit(jax.vmap(env.reset))
  run_fn = make_rollout(env, args.steps)
  threads = sorted({args.c_threads, 1}, reverse=True)
  prev = None  # (batch, mjx row, {threads: c row})
  for batch in args.batches:
    if prev is not None:
      pb, prow, pc = prev
      r = batch / pb
      run_s = sum(prow["warmup_s"]) + prow["wall_s"] * prow["reps"]
      est = prow["reset_s"] + prow["compile_s"] + run_s * r
      est += sum(2 * c["wall_s"] * c["reps"] * r for th, c in pc.items()
                 if batch <= args.c_max_batch and (th > 1 or batch <= C_ONE_THREAD_MAX_BATCH))
      left = deadline - time.perf_counter()
      if est > left:
        res["stopped"] = (f"time budget: batch {batch} predicted {est:.0f} s, {left:.0f} s left "
                          f"of this env's share of --max-seconds {args.max_seconds:g}")
        print(f"[{name}] {res['stopped']}", flush=True)
        break
    keys = jax.random.split(jax.random.PRNGKey(args.seed), batch)
    try:
      t = time.perf_counter()
      state = jax.block_until_ready(reset(keys))
      action = jax.random.uniform(jax.random.PRNGKey(args.seed + 1), (batch, env.action_size),
                                  minval=-1.0, maxval=1.0)
      reset_s = time.perf_counter() - t
      row, out = measure_mjx(env, run_fn, state, action, batch, args.steps, args.min_time)
      row["reset_s"] = reset_s
    except Exception as e:  # noqa: BLE001 - memory errors end the sweep, others propagate
      if not is_oom(e):
        raise
      res["rows"].append(dict(batch=batch, error=short(e)))
      res["stopped"] = f"out of memory at batch {batch}"
      print(f"[{name}] batch {batch}: {short(e, 200)}", flush=True)
      save()
      break
    row["nonfinite"] = int(np.sum(~np.isfinite(np.asarray(out.data.qpos)).all(-1)))
    crows = {}
    if batch <= args.c_max_batch:
      init, ctrl = c_inputs(env, state, action)
      mjx_q = np.asarray(out.data.qpos, np.float64)
      for th in threads:
        if th == 1 and len(threads) > 1 and batch > C_ONE_THREAD_MAX_BATCH:
          continue
        try:
          crow, last = measure_c(env, init, ctrl, nstep, th, args.min_time)
        except MemoryError as e:
          res["errors"].append(f"C MuJoCo batch {batch}, {th} threads: {short(e)}")
          args.c_max_batch = batch - 1
          break
        diff = np.max(np.abs(last[:, qpos_slice] - mjx_q), axis=-1)  # (B,) per env
        crow["max_abs_qpos_diff_vs_mjx"] = float(np.max(diff))
        crow["median_abs_qpos_diff_vs_mjx"] = float(np.median(diff))
        res["c_rows"].append(crow)
        crows[th] = crow
    res["rows"].append(row)
    prev = (batch, row, crows)
    msg = (f"[{name}] batch {batch:6d}: MJX {row['env_steps_per_s']:12.1f} env steps/s "
           f"{row['physics_steps_per_s']:12.1f} physics steps/s (compile {row['compile_s']:.1f} s,"
           f" call {row['wall_s']:.3f} s x{row['reps']})")
    for th, c in crows.items():
      msg += f" | C {th}thr {c['physics_steps_per_s']:.0f}"
    print(msg, flush=True)
    _summarise(res)
    save()
  shutdown = getattr(rollout, "shutdown_persistent_pool", None)
  if shutdown is not None:
    shutdown()
  res["wall_time_s"] = time.perf_counter() - t_env
  _summarise(res)
  save()
  return res


def _summarise(res):
  ok = [r for r in res["rows"] if "error" not in r]
  if ok:
    best = max(ok, key=lambda r: r["physics_steps_per_s"])
    res["best_batch"] = best["batch"]
    res["best"] = {k: best[k] for k in ("batch", "env_steps_per_s", "physics_steps_per_s")}
  cb = {}
  for label, th in (("all_threads", res["c_threads"]), ("one_thread", 1)):
    rows = [r for r in res["c_rows"] if r["threads"] == th]
    if rows:
      b = max(rows, key=lambda r: r["physics_steps_per_s"])
      cb[label] = {k: b[k] for k in ("batch", "threads", "env_steps_per_s",
                                     "physics_steps_per_s")}
  res["c_best"] = cb or None
  if res["best"] and "all_threads" in cb:
    res["mjx_over_c_all_threads"] = (res["best"]["physics_steps_per_s"]
                                     / cb["all_threads"]["physics_steps_per_s"])
  if res["best"] and "one_thread" in cb:
    res["mjx_over_c_one_thread"] = (res["best"]["physics_steps_per_s"]
                                    / cb["one_thread"]["physics_steps_per_s"])


def main(argv: list[str] | None = None) -> dict[str, Any]:
  argv = list(sys.argv[1:] if argv is None else argv)
  args = parse_args(argv)
  t0 = time.perf_counter()
  deadline_all = t0 + args.max_seconds
  command = " ".join([os.path.basename(sys.executable), "benchmarks/env_throughput.py", *argv])
  payload = dict(name=os.path.splitext(os.path.basename(args.out))[0],
                 **provenance(command=command),
                 platform=args.platform, mujoco=mujoco.__version__,
                 mjx=_version("mujoco-mjx"), c_threads=args.c_threads,
                 seeds=[args.seed], cpu_count=os.cpu_count(), load_avg_start=_loadavg(),
                 settings=dict(envs=[n for n, _, _ in args.env_list], batches=list(args.batches),
                               steps=args.steps, max_seconds=args.max_seconds,
                               c_max_batch=args.c_max_batch, min_time=args.min_time,
                               quick=args.quick, scene=args.scene,
                               action="uniform(-1, 1) per env, held for the whole rollout"),
                 envs={})
  print(f"device: {payload['device']}; platform {args.platform}; batches {list(args.batches)}; "
        f"{args.steps} env steps per call; budget {args.max_seconds:g} s; "
        f"C MuJoCo on {args.c_threads} threads and 1", flush=True)

  def save():
    payload["wall_time_s"] = time.perf_counter() - t0
    payload["load_avg_end"] = _loadavg()
    write_json(args.out, payload)

  for i, (name, kind, lesson) in enumerate(args.env_list):
    now = time.perf_counter()
    share = (deadline_all - now) / (len(args.env_list) - i)  # unused time rolls over
    bench_env(name, kind, lesson, args, now + share, payload["envs"], save)
  save()
  print(f"wrote {args.out} ({payload['wall_time_s']:.0f} s)", flush=True)
  for name, r in payload["envs"].items():
    if r["best"]:
      cb = r["c_best"] or {}
      print(f"  {name}: best MJX {r['best']['physics_steps_per_s']:.0f} physics steps/s at batch "
            f"{r['best_batch']}; C MuJoCo "
            + ", ".join(f"{k} {v['physics_steps_per_s']:.0f}" for k, v in cb.items()))
  return payload


def _loadavg() -> list[float] | None:
  """1, 5, 15-minute load averages: other work on the machine skews the figures."""
  try:
    return [round(x, 2) for x in os.getloadavg()]
  except OSError:
    return None


def _version(dist: str) -> str | None:
  try:
    from importlib.metadata import version
    return version(dist)
  except Exception:  # noqa: BLE001
    return None


if __name__ == "__main__":
  main()
