"""Env throughput: the jitted, vmapped MJX ``env.step`` against C MuJoCo stepping the same MJCF.

    python benchmarks/env_throughput.py [--envs room,corridor] [--batches 1,8,64,512,2048]
        [--steps N] [--out results/env_throughput_<device>.json] [--max-seconds S] [--quick]
        [--scene KEY=VALUE ...] [--sweep] [--profile [--profile-batches 512,16384]
        [--profile-steps N]] [--scale [--scale-batch 4096] [--scale-robots 1,2,3]]

Three phases, each written into the same JSON (``envs``, ``profile``, ``scale``): the throughput
sweep (below) runs by default; ``--profile`` and ``--scale`` run those phases instead, and
``--sweep`` adds the sweep back. A run without the sweep writes by default to
``results/env_throughput_<device>_<phases>.json`` (e.g. ``..._gpu_profile.json``), so it does not
overwrite the sweep's file; its ``envs`` is empty. ``--scene`` overrides apply to every phase.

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
prediction, `predict_batch_s`, is the last batch's compile time and warm-up excess plus its
calls' time scaled linearly with batch size, an upper bound on accelerators; the first batch's
warm-up excess, which holds MJX-Warp's kernel compile, is not carried over). The JSON is
rewritten after every batch, so a run cut off keeps what it measured. Defaults depend on the platform of ``jax.devices()[0]``.

``--profile`` (key ``profile``): the share of one MJX physics step spent in each stage, per env
of ``--envs`` and per batch of ``--profile-batches``. The inputs are real states: the data after
env steps 1..4 (``env.step``'s physics) from the reset states (held random actions), each carried
through MJX's own stage functions up to the stage's input, in the order ``mjx.forward`` calls
them in the installed MJX (``kinematics``, ``com_pos``, ``camlight``, ``tendon``, ``crb``,
``tendon_armature``, ``factor_m``; ``collision``; ``make_constraint``, ``transmission``,
``sensor_pos``, ``fwd_velocity``, ``sensor_vel``, ``fwd_actuation``, ``fwd_acceleration``;
``solve``). Four functions are timed, each its own AOT-compiled ``jax.vmap`` over the batch
inside a ``lax.scan`` of ``--profile-steps`` iterations that cycle through the 4 states, warmed
up twice, then the fastest of up to 10 calls: ``collision`` (``mjx.collision``), ``constraint``
(``mjx.make_constraint``), ``solve`` (``mjx.solve``: warm start and solver iterations) and
``step`` (the whole ``mjx.step``: forward, then the implicitfast integrator). Each iteration also
sums every output leaf the function wrote into a per-env checksum (so XLA can neither drop an
output nor hoist the stage out of the loop); that sum is part of every timing. ``s_per_step`` is
seconds per physics step of the whole batch; ``shares`` are collision, constraint and solve over
``max(step, collision + constraint + solve)`` and rest = ``step`` minus the three, clipped at 0,
over the same, so they sum to 1. ``ncon`` is the number of contacts MJX evaluates every step
(``d.ncon``, the contact array's size: fixed by the model and ``max_geom_pairs``, not by how many
touch; ``active_contacts_mean`` counts those inside their margin), ``nefc`` the constraint rows.
The exact method is the ``method`` string of the JSON.

``--scale`` (key ``scale``): physics steps/s at one batch (``--scale-batch``) as the scene grows:
the shipped maps room (room env, lesson 3: the corridor env needs handover zones, which the room
map lacks), corridor (corridor env, lesson 1) and maze (corridor env, lesson 2), each with its
number of wall boxes; then the maze with each of ``--scale-robots`` robots (robot 0 driven, the
others idle at their parking spots). Physics only: ``--steps`` env steps of ``step_physics``
(``env.step``'s physics: ``substeps`` x ``mjx.step`` with the env's controls held), vmapped and
scanned in one AOT-compiled jit, warmed up twice, median call, from the reset states. A case
that errors keeps its row with the error; a case identical to one already measured is copied
(``same_as``), not measured again.

``--max-seconds`` is shared out over the phases run (unused time rolls over); the profile and
the scale stop (``stopped``) when their share has run out.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx, rollout

from relay_mjx.envs import make_env
from relay_mjx.provenance import provenance, write_json
from relay_mjx.sim.scene import step_physics, warp_sizes

ENV_SPECS = {"room": ("room", 3), "corridor": ("corridor", 2)}

# Defaults per platform: (batches, steps, max_seconds, c_max_batch).
# CPU (2 cores): compiling one (env, batch) takes 15-20 s (more on a busy machine) and the maze
# env runs a few hundred to ~1000 env steps/s, so 5 batches x 2 envs fit in ~7 min; the budget
# drops the largest batch when the machine is slow. GPU (H100): each compile takes 10-13 s and
# the maze env's step nearly saturates at 16384 envs (~7 s per 100-step call), so 50 steps per
# call let both envs reach 65536 inside the budget, ~5 min for the whole run.
# The profile's and the scale's settings: (profile_batches, profile_steps, scale_batch). A profile
# batch costs 5 compiles (inputs + 4 stages); 32 physics steps per call keep a GPU call well
# above its launch overhead while the 4 stored states of 16384 maze envs take ~2 GB a copy.
DEFAULTS = {
    "cpu": dict(batches=(1, 8, 64, 512, 2048), steps=10, max_seconds=420.0, c_max_batch=2048,
                profile_batches=(64,), profile_steps=8, scale_batch=64),
    "gpu": dict(batches=(1, 64, 512, 4096, 16384, 65536), steps=50, max_seconds=330.0,
                c_max_batch=4096, profile_batches=(512, 16384), profile_steps=32,
                scale_batch=4096),
}
QUICK = dict(batches=(1, 8), steps=2, max_seconds=120.0, c_max_batch=8, profile_batches=(4,),
             profile_steps=2, scale_batch=4)
# Distinct states the profile cycles through (data after env steps 1..N from the reset states).
PROFILE_STATES = 4
PROFILE_MAX_REPS = 10  # timed calls per stage at most (each call is short)
# --scale: (case, kind, lesson) of each shipped map, and the env whose robots are counted up.
SCALE_MAPS = (("room", "room", 3), ("corridor", "corridor", 1), ("maze", "corridor", 2))
SCALE_ROBOTS_ENV = ("maze", "corridor", 2)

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
  p.add_argument("--impl", default="jax", choices=("jax", "warp"),
                 help="MJX implementation of every env (scene.impl; warp needs warp-lang). With "
                      "warp the contact buffer is sized for the largest batch measured unless "
                      "--scene warp_batch=N says otherwise; --profile times MJX-JAX's stage "
                      "functions and refuses warp")
  p.add_argument("--quick", action="store_true",
                 help="tiny smoke run: batches 1,8, 2 env steps; profile batch 4, 2 physics "
                      "steps; scale batch 4 (for tests)")
  p.add_argument("--sweep", action="store_true",
                 help="run the throughput sweep too when --profile or --scale is given (it runs "
                      "by default only without them)")
  p.add_argument("--profile", action="store_true",
                 help="time MJX's stages (collision, make_constraint, solve, whole step) per env "
                      "and batch")
  p.add_argument("--profile-batches", type=parse_ints, default=None,
                 help="batch sizes of --profile, grown in order (default: cpu "
                      f"{','.join(map(str, DEFAULTS['cpu']['profile_batches']))}; gpu "
                      f"{','.join(map(str, DEFAULTS['gpu']['profile_batches']))})")
  p.add_argument("--profile-steps", type=int, default=None,
                 help="physics steps per timed call of --profile (default: cpu "
                      f"{DEFAULTS['cpu']['profile_steps']}, gpu "
                      f"{DEFAULTS['gpu']['profile_steps']})")
  p.add_argument("--scale", action="store_true",
                 help="physics steps/s on the room, corridor and maze maps and with more robots")
  p.add_argument("--scale-batch", type=int, default=None,
                 help=f"batch of --scale (default: cpu {DEFAULTS['cpu']['scale_batch']}, gpu "
                      f"{DEFAULTS['gpu']['scale_batch']})")
  p.add_argument("--scale-robots", type=parse_ints, default=(1, 2, 3),
                 help="robot counts of --scale on the maze (default: 1,2,3)")
  a = p.parse_args(argv)
  scene = {}
  for item in a.scene:
    k, _, v = item.partition("=")
    for cast in (int, float, str):
      try:
        scene[k] = cast(v)
        break
      except ValueError:
        continue
  if a.impl != "jax":
    scene["impl"] = a.impl
  a.scene = scene
  plat = platform_name()
  d = QUICK if a.quick else DEFAULTS.get(plat, DEFAULTS["gpu"])
  a.platform = plat
  a.batches = a.batches or d["batches"]
  a.steps = a.steps or d["steps"]
  a.max_seconds = a.max_seconds if a.max_seconds is not None else d["max_seconds"]
  a.c_max_batch = a.c_max_batch if a.c_max_batch is not None else d["c_max_batch"]
  a.c_threads = a.c_threads or cpu_threads()
  a.profile_batches = a.profile_batches or d["profile_batches"]
  a.profile_steps = a.profile_steps or d["profile_steps"]
  a.scale_batch = a.scale_batch or d["scale_batch"]
  a.sweep = a.sweep or not (a.profile or a.scale)
  a.phases = [ph for ph in ("sweep", "profile", "scale") if getattr(a, ph)]
  if scene.get("impl", "jax") == "warp":
    if a.profile:
      p.error("--profile times MJX-JAX's stage functions: it does not run with --impl warp")
    scene.setdefault("warp_batch", max(list(a.batches) + [a.scale_batch]))
  tag = "" if a.sweep else "_" + "_".join(a.phases)  # don't overwrite the sweep's file
  impl_tag = "_warp" if scene.get("impl", "jax") == "warp" else ""
  a.out = a.out or os.path.join("results", f"env_throughput_{plat}{impl_tag}{tag}.json")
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
  if a.profile_steps < 1 or a.scale_batch < 1:
    p.error("--profile-steps and --scale-batch must be >= 1")
  return a


# ---------------------------------------------------------------------------------------------
# MJX


def make_rollout(env, steps: int):
  """A jitted ``run(state, action)``: ``steps`` vmapped env steps. An env with data of its own
  (`Env.params`: a batch of maps) takes it as an argument, as training does: the jitted
  function is ``run(params, state, action)`` (`measure_mjx`'s ``params``)."""
  step = jax.vmap(env.step)

  def run(state, action):
    def body(s, _):
      return step(s, action), None

    s, _ = jax.lax.scan(body, state, None, length=steps)
    return s

  if env.params is None:
    return jax.jit(run)

  def run_bound(params, state, action):
    with env.bind(params):
      return run(state, action)
  return jax.jit(run_bound)


def env_ctrl(env, action):
  """(B, nu) ctrl that env.step applies for ``action`` (B, 2): robot ``active`` driven."""
  a = jnp.clip(jnp.asarray(action, jnp.float32), -1.0, 1.0)
  ctrl = jnp.zeros((a.shape[0], env.scene.mj_model.nu), jnp.float32)
  return ctrl.at[:, 2 * env.active:2 * env.active + 2].set(a * env.spec.max_speed)


def timed_calls(fn, min_time: float, max_reps: int = 5) -> list[float]:
  times = []
  while not times or (sum(times) < min_time and len(times) < max_reps):
    t = time.perf_counter()
    fn()
    times.append(time.perf_counter() - t)
  return times


def predict_batch_s(prow: dict, c_rows: dict, batch: int, prev_batch: int, first_batch: int,
                    c_max_batch: int) -> float:
  """Seconds that measuring ``batch`` should take, from the row of the batch before it
  (``prev_batch``: its MJX row ``prow`` and C rows by thread count ``c_rows``). The calls scale
  with the batch. What the warm-up calls took beyond a steady call is a one-off of the
  executable that does not; the first batch's also holds the process's own one-offs (MJX-Warp
  compiles its kernels in its first call, ~85 s on a GPU), so that batch's is left out."""
  r = batch / prev_batch
  run_s = prow["wall_s"] * (len(prow["warmup_s"]) + prow["reps"])
  one_off = sum(max(w - prow["wall_s"], 0.0) for w in prow["warmup_s"])
  est = prow["reset_s"] + prow["compile_s"] + run_s * r
  est += 0.0 if prev_batch == first_batch else one_off
  est += sum(2 * c["wall_s"] * c["reps"] * r for th, c in c_rows.items()
             if batch <= c_max_batch and (th > 1 or batch <= C_ONE_THREAD_MAX_BATCH))
  return est


def measure_mjx(env, run_fn, state, action, batch: int, steps: int, min_time: float):
  args = (state, action) if env.params is None else (env.params, state, action)
  t = time.perf_counter()
  compiled = run_fn.lower(*args).compile()
  compile_s = time.perf_counter() - t
  warm = []
  for _ in range(2):  # warm-up: the first calls of a fresh executable pay one-off costs
    t = time.perf_counter()
    out = jax.block_until_ready(compiled(*args))
    warm.append(time.perf_counter() - t)
  holder = {}

  def call():
    holder["out"] = jax.block_until_ready(compiled(*args))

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
  first = args.batches[0]
  for batch in args.batches:
    if prev is not None:
      pb, prow, pc = prev
      est = predict_batch_s(prow, pc, batch, pb, first, args.c_max_batch)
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


# ---------------------------------------------------------------------------------------------
# --profile: MJX's stages


# mjx.forward's position stage up to collision, as the installed MJX composes it (forward.py).
POS_STAGES = ("kinematics", "com_pos", "camlight", "tendon", "crb", "tendon_armature", "factor_m")
# ... and what follows make_constraint up to solve.
PRE_SOLVE_STAGES = ("transmission", "sensor_pos", "fwd_velocity", "sensor_vel", "fwd_actuation",
                    "fwd_acceleration")
PROFILE_METHOD = (
    "Inputs: mjx.Data after env steps 1..{states} (env.step's physics, step_physics) from the "
    "reset states (action uniform(-1, 1) per env, held), each carried through MJX's own stage "
    "functions in mjx.forward's order: collision input = " + ", ".join(POS_STAGES) + " of it; "
    "make_constraint input = that + collision; solve input = that + make_constraint, "
    + ", ".join(PRE_SOLVE_STAGES) + "; step input = the data itself. Each stage is its own "
    "AOT-compiled jax.jit of a lax.scan of {steps} iterations cycling through the {states} "
    "stored states; an iteration runs jax.vmap(stage) over the batch and adds the sum of every "
    "output leaf the stage wrote to a per-env checksum (included in the time; it keeps XLA from "
    "dropping outputs or hoisting the stage out of the loop). collision = mjx.collision "
    "(including the max_geom_pairs broadphase, when set); constraint = mjx.make_constraint "
    "(friction-loss, limit and contact rows: efc_J, aref, D, pos); solve = mjx.solve (warm-start "
    "choice, then the solver's while_loop of at most opt.iterations, which a vmapped batch runs "
    "until its slowest env stops); step = mjx.step (the whole forward: the above plus "
    "kinematics, inertia, factor_m, transmission, velocity, actuation and acceleration; then the "
    "implicitfast integrator). Two warm-up calls, then up to {reps} timed calls "
    "(block_until_ready, until --min-time); the fastest call / {steps} = s_per_step, seconds "
    "per physics step of the whole batch (the fastest, as other load on the machine only adds "
    "time; median_s_per_step has the median). shares: each of collision, constraint, solve over "
    "max(step, their sum); rest = max(step - their sum, 0) over the same.")


def stage_inputs(m, d):
  """(collision input, make_constraint input, solve input) of the physics step from ``d``."""
  pos = d
  for name in POS_STAGES:
    pos = getattr(mjx, name)(m, pos)
  con = mjx.collision(m, pos)
  sol = mjx.make_constraint(m, con)
  for name in PRE_SOLVE_STAGES:
    sol = getattr(mjx, name)(m, sol)
  return pos, con, sol


def make_profile_inputs(env, nstates: int):
  """jit: (reset data, ctrl) -> the stacked (nstates, B, ...) inputs of each stage."""
  m = env.scene.mjx_model
  phys = jax.vmap(lambda d, c: step_physics(m, d, c, env._substeps))

  def run(data, ctrl):
    def body(d, _):
      d = phys(d, ctrl)
      return d, d

    _, xs = jax.lax.scan(body, data, None, length=nstates)
    pos, con, sol = jax.vmap(jax.vmap(lambda d: stage_inputs(m, d)))(xs)
    return dict(collision=pos, constraint=con, solve=sol, step=xs)

  return jax.jit(run)


def profile_stages(m) -> dict[str, Any]:
  return dict(collision=lambda d: mjx.collision(m, d),
              constraint=lambda d: mjx.make_constraint(m, d),
              solve=lambda d: mjx.solve(m, d),
              step=lambda d: mjx.step(m, d))


def make_stage_loop(stage, steps: int):
  """jit: stacked inputs (S, B, ...) -> (B,) checksum, after ``steps`` vmapped stage calls."""

  def one(d):
    out = stage(d)
    seen = {id(x) for x in jax.tree_util.tree_leaves(d)}  # leaves passed through untouched
    wrote = [x for x in jax.tree_util.tree_leaves(out) if id(x) not in seen]
    return sum((jnp.sum(x.astype(jnp.float32)) for x in wrote), jnp.float32(0.0))

  batched = jax.vmap(one)

  def run(xs):
    n, b = jax.tree_util.tree_leaves(xs)[0].shape[:2]

    def body(acc, i):
      d = jax.tree_util.tree_map(lambda x: x[i % n], xs)
      return acc + batched(d), None

    acc, _ = jax.lax.scan(body, jnp.zeros(b, jnp.float32), jnp.arange(steps))
    return acc

  return jax.jit(run)


def aot_time(fn, args: tuple, min_time: float, max_reps: int = 5) -> tuple[dict[str, Any], Any]:
  """Compiles ``fn`` ahead of time, calls it twice to warm up, then times repeated calls."""
  t = time.perf_counter()
  compiled = fn.lower(*args).compile()
  compile_s = time.perf_counter() - t
  warm = []
  for _ in range(2):
    t = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    warm.append(time.perf_counter() - t)
  holder = {}

  def call():
    holder["out"] = jax.block_until_ready(compiled(*args))

  times = timed_calls(call, min_time, max_reps)
  return dict(compile_s=compile_s, wall_s=statistics.median(times), min_wall_s=min(times),
              reps=len(times), warmup_s=warm), holder["out"]


def stage_shares(s: dict[str, float]) -> dict[str, float]:
  parts = s["collision"] + s["constraint"] + s["solve"]
  total = max(s["step"], parts)
  return dict(collision=s["collision"] / total, constraint=s["constraint"] / total,
              solve=s["solve"] / total, rest=max(s["step"] - parts, 0.0) / total)


def profile_env(name, kind, lesson, args, deadline, report, save):
  t_env = time.perf_counter()
  env = make_env(kind, lesson=lesson, scene=dict(args.scene))
  m = env.scene.mjx_model
  d0 = env._data0
  nstates = min(PROFILE_STATES, args.profile_steps)
  res = dict(kind=kind, lesson=lesson, map=env.config.map, num_walls=env.scene.num_walls,
             num_robots=env.spec.num_robots, ngeom=m.ngeom, nv=m.nv,
             ncon=int(d0._impl.ncon), contact_rows=int(d0._impl.contact.dist.shape[0]),
             nefc=int(d0._impl.nefc), substeps=env._substeps,
             solver_iterations=int(m.opt.iterations), ls_iterations=int(m.opt.ls_iterations),
             steps_per_call=args.profile_steps, states=nstates, rows=[], stopped=None)
  report[name] = res
  reset = jax.jit(jax.vmap(env.reset))
  inputs_fn = make_profile_inputs(env, nstates)
  stages = profile_stages(m)
  loops = {k: make_stage_loop(f, args.profile_steps) for k, f in stages.items()}
  for batch in args.profile_batches:
    left = deadline - time.perf_counter()
    if left <= 0:
      res["stopped"] = f"time budget: no time left for batch {batch}"
      print(f"[profile {name}] {res['stopped']}", flush=True)
      break
    row = dict(batch=batch)
    try:
      keys = jax.random.split(jax.random.PRNGKey(args.seed), batch)
      action = jax.random.uniform(jax.random.PRNGKey(args.seed + 1), (batch, env.action_size),
                                  minval=-1.0, maxval=1.0)
      t = time.perf_counter()
      state = jax.block_until_ready(reset(keys))
      ins = jax.block_until_ready(inputs_fn(state.data, env_ctrl(env, action)))
      row["inputs_s"] = time.perf_counter() - t
      del state
      dist = np.asarray(ins["constraint"]._impl.contact.dist)
      margin = np.asarray(ins["constraint"]._impl.contact.includemargin)
      active = np.sum(dist < margin, axis=-1)  # (S, B) contacts inside their margin
      row["active_contacts_mean"] = float(np.mean(active))
      row["active_contacts_max"] = int(np.max(active)) if active.size else 0
      timing = {}
      for k, loop in loops.items():
        timing[k], out = aot_time(loop, (ins[k],), args.min_time, PROFILE_MAX_REPS)
        if not np.all(np.isfinite(np.asarray(out))):
          row.setdefault("nonfinite_checksum", []).append(k)
      del ins
    except Exception as e:  # noqa: BLE001 - a failed batch is recorded, the run goes on
      row["error"] = short(e)
      res["rows"].append(row)
      res["stopped"] = (f"out of memory at batch {batch}" if is_oom(e)
                        else f"error at batch {batch}")
      print(f"[profile {name}] batch {batch}: {short(e, 200)}", flush=True)
      save()
      break
    s = {k: v["min_wall_s"] / args.profile_steps for k, v in timing.items()}
    row.update(s_per_step=s, us_per_env_step={k: 1e6 * v / batch for k, v in s.items()},
               shares=stage_shares(s), physics_steps_per_s=batch / s["step"],
               median_s_per_step={k: v["wall_s"] / args.profile_steps
                                  for k, v in timing.items()},
               compile_s={k: v["compile_s"] for k, v in timing.items()},
               reps={k: v["reps"] for k, v in timing.items()})
    res["rows"].append(row)
    sh = row["shares"]
    print(f"[profile {name}] batch {batch:6d}: step {1e3 * s['step']:.3f} ms "
          f"({row['physics_steps_per_s']:.0f} physics steps/s) | collision {sh['collision']:.1%}"
          f" constraint {sh['constraint']:.1%} solve {sh['solve']:.1%} rest {sh['rest']:.1%} "
          f"(ncon {res['ncon']}, nefc {res['nefc']}, {row['active_contacts_mean']:.2f} active "
          f"contacts)", flush=True)
    save()
  res["wall_time_s"] = time.perf_counter() - t_env
  save()
  return res


# ---------------------------------------------------------------------------------------------
# --scale: walls and robots


SCALE_METHOD = (
    "Physics only: jax.jit(lax.scan over {steps} env steps of jax.vmap(step_physics)), "
    "step_physics = env.step's physics (substeps x mjx.step with the controls held), "
    "AOT-compiled, from the reset states with actions uniform(-1, 1) per env (robot 0; other "
    "robots idle), two warm-up calls, then the median of up to 5 timed calls "
    "(block_until_ready). physics_steps_per_s = batch * steps * substeps / median call.")


def make_physics_rollout(env, steps: int):
  m = env.scene.mjx_model
  phys = jax.vmap(lambda d, c: step_physics(m, d, c, env._substeps, env.scene.warp_data))

  def run(data, ctrl):
    def body(d, _):
      return phys(d, ctrl), None

    d, _ = jax.lax.scan(body, data, None, length=steps)
    return d

  return jax.jit(run)


def scale_case(row, env, args):
  t0 = time.perf_counter()
  try:
    m = env.scene.mjx_model
    if env.scene.warp_data is None:  # MJX-JAX: contact slots and rows evaluated every step
      sizes = dict(ncon=int(env._data0._impl.ncon), nefc=int(env._data0._impl.nefc))
    else:  # MJX-Warp: the buffers' capacity (contacts over the batch, rows per env)
      naconmax, njmax = warp_sizes(env.spec, m.nv)
      sizes = dict(ncon=naconmax // max(env.spec.warp_batch, 1), naconmax=naconmax, njmax=njmax)
    row.update(map=env.config.map, num_walls=env.scene.num_walls,
               num_robots=env.spec.num_robots, ngeom=m.ngeom, nv=m.nv, **sizes,
               substeps=env._substeps)
    b = args.scale_batch
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(args.seed), b))
    action = jax.random.uniform(jax.random.PRNGKey(args.seed + 1), (b, env.action_size),
                                minval=-1.0, maxval=1.0)
    run_fn = make_physics_rollout(env, args.steps)
    timing, out = aot_time(run_fn, (state.data, env_ctrl(env, action)), args.min_time)
    eps = b * args.steps / timing["wall_s"]
    row.update(physics_steps_per_s=eps * env._substeps, env_steps_per_s=eps,
               compile_s=timing["compile_s"], wall_s=timing["wall_s"],
               min_wall_s=timing["min_wall_s"], reps=timing["reps"],
               nonfinite=int(np.sum(~np.isfinite(np.asarray(out.qpos)).all(-1))))
  except Exception as e:  # noqa: BLE001 - a case that errors keeps its row with the error
    row["error"] = short(e)
  row["case_s"] = time.perf_counter() - t0
  return row


def bench_scale(args, deadline, payload, save):
  res = dict(batch=args.scale_batch, steps_per_call=args.steps, scene=args.scene,
             method=SCALE_METHOD.format(steps=args.steps), rows=[],
             stopped=None)
  payload["scale"] = res
  cases = [(case, "walls", kind, lesson, dict(args.scene)) for case, kind, lesson in SCALE_MAPS]
  rcase, rkind, rlesson = SCALE_ROBOTS_ENV
  cases += [(f"{rcase}/robots={n}", "robots", rkind, rlesson, dict(args.scene, num_robots=n))
            for n in args.scale_robots]
  done = {}  # (kind, lesson, scene spec) -> row of the case measured
  for case, group, kind, lesson, scene in cases:
    if time.perf_counter() > deadline:
      res["stopped"] = f"time budget: no time left for case {case}"
      print(f"[scale] {res['stopped']}", flush=True)
      break
    row = dict(case=case, group=group, kind=kind, lesson=lesson, batch=args.scale_batch)
    try:
      env = make_env(kind, lesson=lesson, scene=scene)
    except Exception as e:  # noqa: BLE001 - a case that errors keeps its row with the error
      row["error"] = short(e)
      env = None
    key = (kind, lesson, env.spec if env is not None else None)
    if env is not None and key in done:
      row = dict(done[key], case=case, group=group, same_as=done[key]["case"], case_s=0.0)
    elif env is not None:
      row = scale_case(row, env, args)
      if "error" not in row:
        done[key] = row
    res["rows"].append(row)
    if "error" in row:
      print(f"[scale] {case}: {row['error'][:200]}", flush=True)
    else:
      print(f"[scale] {case:16s}: {row['num_walls']:4d} walls, {row['num_robots']} robots, "
            f"ncon {row['ncon']:4d}: {row['physics_steps_per_s']:12.1f} physics steps/s at "
            f"batch {row['batch']} (compile {row['compile_s']:.1f} s)"
            + (f" [same as {row['same_as']}]" if "same_as" in row else ""), flush=True)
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
                 platform=args.platform, warp=_version("warp-lang"),  # mujoco's: provenance
                 impl=args.scene.get("impl", "jax"), c_threads=args.c_threads,
                 seeds=[args.seed], cpu_count=os.cpu_count(), load_avg_start=_loadavg(),
                 settings=dict(envs=[n for n, _, _ in args.env_list], batches=list(args.batches),
                               steps=args.steps, max_seconds=args.max_seconds,
                               c_max_batch=args.c_max_batch, min_time=args.min_time,
                               quick=args.quick, scene=args.scene,
                               action="uniform(-1, 1) per env, held for the whole rollout",
                               phases=args.phases, profile_batches=list(args.profile_batches),
                               profile_steps=args.profile_steps, scale_batch=args.scale_batch,
                               scale_robots=list(args.scale_robots)),
                 envs={})
  msg = f"device: {payload['device']}; platform {args.platform}; budget {args.max_seconds:g} s"
  if args.sweep:
    msg += (f"; sweep: batches {list(args.batches)}, {args.steps} env steps per call, C MuJoCo "
            f"on {args.c_threads} threads and 1")
  if args.profile:
    msg += (f"; profile: batches {list(args.profile_batches)}, {args.profile_steps} physics "
            "steps per call")
  if args.scale:
    msg += (f"; scale: batch {args.scale_batch}, {args.steps} env steps per call, robots "
            f"{list(args.scale_robots)}")
  print(msg, flush=True)

  def save():
    payload["wall_time_s"] = time.perf_counter() - t0
    payload["load_avg_end"] = _loadavg()
    write_json(args.out, payload)

  for j, phase in enumerate(args.phases):  # the budget is shared out over phases, then envs
    now = time.perf_counter()
    deadline = now + (deadline_all - now) / (len(args.phases) - j)  # unused time rolls over
    if phase == "scale":
      bench_scale(args, deadline, payload, save)
      continue
    if phase == "profile":
      payload["profile"] = dict(
          method=PROFILE_METHOD.format(states=min(PROFILE_STATES, args.profile_steps),
                                       steps=args.profile_steps, reps=PROFILE_MAX_REPS),
          batches=list(args.profile_batches), steps_per_call=args.profile_steps,
          scene=args.scene, envs={})
    for i, (name, kind, lesson) in enumerate(args.env_list):
      now = time.perf_counter()
      share = (deadline - now) / (len(args.env_list) - i)  # unused time rolls over
      if phase == "sweep":
        bench_env(name, kind, lesson, args, now + share, payload["envs"], save)
      else:
        profile_env(name, kind, lesson, args, now + share, payload["profile"]["envs"], save)
  save()
  print(f"wrote {args.out} ({payload['wall_time_s']:.0f} s)", flush=True)
  for name, r in payload["envs"].items():
    if r["best"]:
      cb = r["c_best"] or {}
      print(f"  {name}: best MJX {r['best']['physics_steps_per_s']:.0f} physics steps/s at batch "
            f"{r['best_batch']}; C MuJoCo "
            + ", ".join(f"{k} {v['physics_steps_per_s']:.0f}" for k, v in cb.items()))
  for name, r in payload.get("profile", {}).get("envs", {}).items():
    for row in r["rows"]:
      if "shares" in row:
        print(f"  profile {name} batch {row['batch']}: "
              + ", ".join(f"{k} {v:.1%}" for k, v in row["shares"].items())
              + f" of {1e3 * row['s_per_step']['step']:.3f} ms per physics step")
  for row in payload.get("scale", {}).get("rows", []):
    if "physics_steps_per_s" in row:
      print(f"  scale {row['case']}: {row['num_walls']} walls, {row['num_robots']} robots: "
            f"{row['physics_steps_per_s']:.0f} physics steps/s")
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
