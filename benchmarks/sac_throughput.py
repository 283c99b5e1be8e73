"""Learner throughput: our SAC (`relay_mjx.agents.sac.SAC.train_steps`) against Brax's stock SAC.

    python benchmarks/sac_throughput.py [--config room_l1] [--set sac.num_envs=256 ...]
        [--calls N] [--steps-per-call N] [--warmup N] [--brax-epochs N]
        [--brax-steps-per-epoch N] [--env config|point_mass] [--no-brax]
        [--out results/sac_throughput_<cpu|gpu>[_quick].json] [--max-seconds S] [--quick]

Both learners train in one process on the same env (the config's, built by
`relay_mjx.training.loop.build`: our `TrainingEnv` around the config's env and lesson) at the
same settings: ``sac.num_envs``, ``batch_size``, ``grad_updates_per_step``, ``hidden_sizes``
(and the Q network's LayerNorm), ``learning_rate``, ``discounting``, ``reward_scaling``, ``tau``,
``normalize_observations``, ``min_replay_size`` and ``max_replay_size``. The figure is the
throughput of the whole training iteration in env transitions per second (all envs together):
acting in every env, the replay insert and ``grad_updates_per_step`` SGD steps on batches of
``batch_size``. By default both run the same number of train steps per dispatch (ours per
jitted call, Brax per pmapped epoch): the config's ``train.steps_per_call``, as training does.

- Ours: `SAC.init`, the replay prefill (`SAC.collect`, ``sac.fill_with``'s actions: uniform
  random in the config defaults it measures,
  ``ceil(min_replay_size / num_envs)`` steps, as Brax's), one first `SAC.train_steps` call
  (compile + run), ``--warmup`` untimed calls, then ``--calls`` timed calls of
  ``--steps-per-call`` train steps (``block_until_ready``), through the same jit path as the
  training loop. SPS = env steps of the timed calls / their summed wall time; ``compile_s`` =
  first call - the median timed call; ``retraced`` flags a second cache entry. Ours is timed
  twice, before and after Brax (``ours.before_brax``, ``ours.after_brax``: no second compile),
  so that load drifting during the run (a shared machine) shows; ``ours.sps`` pools both.
- Brax: ``brax.training.agents.sac.train.train`` on the same `TrainingEnv`, unwrapped (Brax pmaps
  ``reset``/``step`` over a leading axis of one device; `TrainingEnv.reset` takes the per-device
  batch of keys as it is), ``max_devices_per_host=1``, ``network_factory =
  make_sac_networks(hidden_layer_sizes=..., q_network_layer_norm=...)``, ``--brax-epochs``
  epochs of ``--brax-steps-per-epoch`` train steps after its own prefill. Brax times each
  epoch itself and reports ``training/sps`` to ``progress_fn``; the first epoch includes its
  compile and, like ours, ``--warmup`` more are not timed, so SPS = env steps of the epochs after
  those / their summed wall time; ``compile_s`` = first epoch - the median timed epoch.
  Two things stand in Brax 0.14.2's way, both handled here only:
  ``jax.device_put_replicated``, gone from jax >= 0.10, gets a shim (stack a leading device
  axis, ``device_put`` onto a one-axis mesh) set on ``jax`` for the duration of the call; and
  ``wrap_env=False`` dies at once (Brax defines its PRNG key ``rng`` only inside
  ``if wrap_env:``: UnboundLocalError), so after that error (recorded) it runs with
  ``wrap_env=True`` and an identity ``wrap_env_fn``, which is the same thing.
  Brax evaluates after every epoch, outside its SPS timing; so that this compiles and runs no
  second MJX rollout it evaluates on `_NullEvalEnv` (no physics, same shapes), and its
  ``episode_length`` argument, which for an unwrapped env only sizes that evaluation, is 1.
  Our `TrainingEnv` truncates episodes at the config's ``env.episode_length`` for both.

Differences that remain between the two iterations (part of what is compared): Brax's replay is
a `UniformSamplingQueue` (it rolls the whole buffer on inserts once full -- not reached unless
``max_replay_size`` is small); ours is a ring buffer. Ours also keeps the true final observation
(``info['terminal_obs']``) to bootstrap through truncation, and runs under ``jit`` where Brax
runs under ``pmap``. Initial alpha differs (Brax 1, ours ``init_log_alpha``), which costs nothing.

``--quick``: tiny learner settings on the config's env, ``min_replay_size=0`` (no prefill, so
neither learner compiles a prefill program: compiling dominates on a CPU, ~20-50 s per MJX
program on 2 cores). ``--env point_mass``: the toy PointMass task instead of the config's env
(compiles in seconds; a smoke test, and a view of the learners' own overhead).

``--max-seconds`` guards the whole run: ours stops taking timed calls when it is spent; Brax's
epochs are cut to fit what is left (predicted from ours) and a SIGALRM at the deadline stops it
between epochs (a compile in progress is not interrupted), in which case the epochs it finished
still give a figure. The JSON is rewritten after each phase. If Brax's train fails, its exception
is recorded under ``brax.error`` (and ``brax.traceback``) instead of a number.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import math
import os
import signal
import statistics
import sys
import threading
import time
import traceback
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from relay_mjx.provenance import provenance, write_json
from relay_mjx.training.config import apply_overrides, load
from relay_mjx.training.loop import build

# Measurement lengths and budget per platform. steps_per_call None: the config's
# train.steps_per_call (what the training loop runs per jitted call, 50); brax_steps_per_epoch
# None: the same as ours, so both learners run the same number of train steps per dispatch.
# GPU (H100, full config: 512 envs, 16 SGD steps of 512 per env step, 256x256 networks): the
# run is mostly its five big compiles (two resets, Brax's prefill and the two training
# programs, 10-25 s each) -- ours times 6 x 50 train steps, Brax 3 x 50 after its compile
# epoch and one warm-up epoch.
# CPU (2 cores): a train step of 512 envs takes ~1 s.
DEFAULTS = {
    "gpu": dict(calls=6, steps_per_call=None, warmup=1, brax_epochs=5,
                brax_steps_per_epoch=None, max_seconds=150.0),
    "cpu": dict(calls=2, steps_per_call=5, warmup=1, brax_epochs=4, brax_steps_per_epoch=None,
                max_seconds=900.0),
}
QUICK = dict(calls=4, steps_per_call=25, warmup=1, brax_epochs=4, brax_steps_per_epoch=None,
             max_seconds=170.0)
# --quick: tiny learner settings (the env is the config's, unchanged)
QUICK_SAC = dict(num_envs=8, batch_size=32, grad_updates_per_step=1, hidden_sizes=(32, 32),
                 min_replay_size=0, max_replay_size=8192)


class BudgetExceeded(Exception):
  """Raised by the SIGALRM handler when --max-seconds runs out."""


def platform_name() -> str:
  p = jax.devices()[0].platform
  return "cpu" if p == "cpu" else ("gpu" if p in ("gpu", "cuda", "rocm") else p)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--config", default="room_l1", help="named config (configs/NAME.py)")
  p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                 help="config override, e.g. --set sac.num_envs=256 (repeatable; applied after "
                      "--quick's settings)")
  p.add_argument("--calls", type=int, default=None,
                 help="timed train_steps calls of ours (default: gpu "
                      f"{DEFAULTS['gpu']['calls']}, cpu {DEFAULTS['cpu']['calls']})")
  p.add_argument("--steps-per-call", type=int, default=None,
                 help="train steps per call of ours (default: gpu the config's "
                      f"train.steps_per_call, cpu {DEFAULTS['cpu']['steps_per_call']}, quick "
                      f"{QUICK['steps_per_call']})")
  p.add_argument("--warmup", type=int, default=None,
                 help="untimed calls (ours) and epochs (Brax) after the compiling one "
                      "(default 1)")
  p.add_argument("--min-time", type=float, default=1.0,
                 help="time at least this many seconds of each learner: ours takes more calls "
                      "(up to 20x --calls), Brax more epochs (predicted from ours, up to 20)")
  p.add_argument("--brax-epochs", type=int, default=None,
                 help="Brax training epochs, the first (compile) and --warmup more untimed; "
                      ">= 2 + --warmup (default: gpu "
                      f"{DEFAULTS['gpu']['brax_epochs']}, cpu {DEFAULTS['cpu']['brax_epochs']})")
  p.add_argument("--brax-steps-per-epoch", type=int, default=None,
                 help="train steps per Brax epoch (default: --steps-per-call)")
  p.add_argument("--env", choices=("config", "point_mass"), default="config",
                 help="config: the config's env and lesson (default); point_mass: the toy "
                      "PointMass task (relay_mjx.envs.toy, no physics: compiles in seconds; "
                      "for smoke tests and for the learners' own overhead)")
  p.add_argument("--no-brax", action="store_true", help="measure ours only")
  p.add_argument("--breakdown", action=argparse.BooleanOptionalAction, default=None,
                 help="then time the env step, our SGD steps and Brax's SGD steps apart "
                      "(default: on a GPU)")
  p.add_argument("--out", default=None,
                 help="output JSON (default: results/sac_throughput_<cpu|gpu>.json; with "
                      "--quick results/sac_throughput_<cpu|gpu>_quick.json)")
  p.add_argument("--max-seconds", type=float, default=None,
                 help="time budget of the whole run (default: gpu "
                      f"{DEFAULTS['gpu']['max_seconds']:.0f}, cpu "
                      f"{DEFAULTS['cpu']['max_seconds']:.0f}, quick {QUICK['max_seconds']:.0f})")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--quick", action="store_true",
                 help="tiny smoke run: " + ", ".join(f"{k}={v}" for k, v in QUICK_SAC.items())
                      + f"; {QUICK['calls']} calls x {QUICK['steps_per_call']} steps; Brax "
                        f"{QUICK['brax_epochs']} epochs of as many steps")
  a = p.parse_args(argv)
  a.platform = platform_name()
  d = QUICK if a.quick else DEFAULTS.get(a.platform, DEFAULTS["gpu"])
  for k in ("calls", "steps_per_call", "warmup", "brax_epochs", "brax_steps_per_epoch",
            "max_seconds"):
    if getattr(a, k) is None:
      setattr(a, k, d[k])
  if a.calls < 1 or (a.steps_per_call or 1) < 1 or a.warmup < 0 or (
      a.brax_steps_per_epoch or 1) < 1:
    p.error("--calls, --steps-per-call, --brax-steps-per-epoch must be >= 1, --warmup >= 0")
  if a.brax_epochs < 2 + a.warmup:
    p.error("--brax-epochs must be >= 2 + --warmup (the first one compiles, --warmup more "
            "warm up)")
  if a.breakdown is None:
    a.breakdown = a.platform != "cpu"
  # a --quick run never overwrites the real figures
  a.out = a.out or os.path.join(
      "results", f"sac_throughput_{a.platform}{'_quick' if a.quick else ''}.json")
  return a


def make_config(args: argparse.Namespace):
  cfg = load(args.config)
  if args.quick:
    for k, v in QUICK_SAC.items():
      cfg.sac[k] = v
  apply_overrides(cfg, list(args.overrides))
  if args.steps_per_call is None:
    args.steps_per_call = int(cfg.train.steps_per_call)
  if args.brax_steps_per_epoch is None:
    args.brax_steps_per_epoch = args.steps_per_call
  return cfg


def learner_settings(cfg) -> dict[str, Any]:
  s = cfg.sac
  return dict(num_envs=int(s.num_envs), batch_size=int(s.batch_size),
              grad_updates_per_step=int(s.grad_updates_per_step),
              hidden_sizes=[int(h) for h in s.hidden_sizes], q_layer_norm=bool(s.layer_norm),
              learning_rate=float(s.learning_rate),
              alpha_learning_rate=float(s.alpha_learning_rate),
              discounting=float(s.discounting), reward_scaling=float(s.reward_scaling),
              tau=float(s.tau), normalize_observations=bool(s.normalize_observations),
              min_replay_size=int(s.min_replay_size), max_replay_size=int(s.max_replay_size))


def short(e: BaseException, n: int = 2000) -> str:
  s = f"{type(e).__name__}: {e}"
  return s if len(s) <= n else s[:n] + "..."


@contextlib.contextmanager
def alarm_at(deadline: float):
  """Raises `BudgetExceeded` in the main thread at ``deadline`` (time.perf_counter())."""
  usable = hasattr(signal, "SIGALRM") and threading.current_thread() is threading.main_thread()
  if not usable:
    yield
    return

  def handler(signum, frame):
    raise BudgetExceeded("--max-seconds reached")

  old = signal.signal(signal.SIGALRM, handler)
  signal.setitimer(signal.ITIMER_REAL, max(deadline - time.perf_counter(), 0.001))
  try:
    yield
  finally:
    signal.setitimer(signal.ITIMER_REAL, 0)
    signal.signal(signal.SIGALRM, old)


# ---------------------------------------------------------------------------------------------
# ours


def bench_ours(agent, cfg, args, res: dict[str, Any], save):
  """-> ``timed_block(key)``, which times more calls from where this left off."""
  n, num_envs = args.steps_per_call, int(cfg.sac.num_envs)
  res.update(calls_planned=args.calls, steps_per_call=n, warmup_calls=args.warmup)
  t = time.perf_counter()
  ts, env_state, buffer_state = jax.block_until_ready(agent.init(jax.random.PRNGKey(args.seed)))
  res["init_s"] = time.perf_counter() - t  # includes compiling the batched reset
  fill = -(-int(cfg.sac.min_replay_size) // num_envs)  # as Brax's prefill (the loop's: >= 1)
  t = time.perf_counter()
  if fill:
    ts, env_state, buffer_state, _ = jax.block_until_ready(
        agent.collect(ts, env_state, buffer_state, fill, False))
  res.update(prefill_steps=fill, prefill_s=time.perf_counter() - t)  # compile + run
  save()
  # The jit path the training loop takes. compile_s = first call - one steady call; a retrace
  # would show as a second cache entry (`retraced`). Each call also pays a fixed dispatch cost
  # (~1 ms on a 2-core CPU), hence equal train steps per dispatch for both learners.
  fn = type(agent)._train_steps  # the jitted step (train_steps passes the env data to it)
  cache0 = fn._cache_size() if hasattr(fn, "_cache_size") else None
  t = time.perf_counter()
  ts, env_state, buffer_state, m = jax.block_until_ready(
      agent.train_steps(ts, env_state, buffer_state, n))
  res["first_call_s"] = time.perf_counter() - t
  save()
  warm = []
  for _ in range(args.warmup):
    t = time.perf_counter()
    ts, env_state, buffer_state, m = jax.block_until_ready(
        agent.train_steps(ts, env_state, buffer_state, n))
    warm.append(time.perf_counter() - t)
  res["warmup_s"] = warm
  state = dict(ts=ts, env_state=env_state, buffer_state=buffer_state, m=m)
  del ts, env_state, buffer_state, m  # the state lives on in ``state`` only

  def timed_block(key: str) -> None:
    """Timed calls into ``res[key]`` (a dict), continuing from the state the last call left."""
    blk = res[key] = {}
    steps0 = int(state["ts"].env_steps)
    times, nonfinite = [], []
    try:
      while len(times) < args.calls or (sum(times) < args.min_time
                                        and len(times) < 20 * args.calls):
        t = time.perf_counter()
        out = jax.block_until_ready(
            agent.train_steps(state["ts"], state["env_state"], state["buffer_state"], n))
        times.append(time.perf_counter() - t)
        state.update(zip(("ts", "env_state", "buffer_state", "m"), out))
        nonfinite.append(state["m"]["nonfinite"])  # read after the timing
    except BudgetExceeded:
      blk["stopped"] = (f"--max-seconds {args.max_seconds:g} reached after {len(times)} timed "
                        "calls")
    blk.update(calls=len(times), call_s=times)
    if times:
      env_steps = len(times) * n * num_envs
      got = int(state["ts"].env_steps) - steps0
      if got != env_steps and "stopped" not in blk:
        raise AssertionError(f"env_steps advanced {got}, expected {env_steps}")
      blk.update(timed_env_steps=env_steps, timed_s=sum(times), sps=env_steps / sum(times),
                 median_call_sps=n * num_envs / statistics.median(times),
                 nonfinite=int(sum(int(x) for x in nonfinite)),
                 critic_loss_last=float(state["m"]["critic_loss"]),
                 load_avg=_loadavg())
    _pool(res, n, num_envs, int(cfg.sac.grad_updates_per_step))
    if cache0 is not None:
      res["retraced"] = fn._cache_size() - cache0 > 1
    save()

  timed_block("before_brax")
  b = res["before_brax"]
  if b.get("sps"):
    res["compile_s"] = res["first_call_s"] - statistics.median(b["call_s"])
    print(f"[ours] {b['sps']:,.0f} env steps/s over {b['calls']} calls x {n} steps x "
          f"{num_envs} envs (median call {statistics.median(b['call_s']):.3f} s; first call "
          f"{res['first_call_s']:.1f} s incl. compile; init {res['init_s']:.1f} s, prefill "
          f"{fill} steps {res['prefill_s']:.1f} s)", flush=True)
  if "stopped" in b:
    raise BudgetExceeded(b["stopped"])
  return timed_block


def _pool(res: dict[str, Any], n: int, num_envs: int, grad_updates: int) -> None:
  """Ours over all its timed blocks (before and after Brax: load that drifts during the run
  shows as a difference between the two)."""
  blocks = [res[k] for k in ("before_brax", "after_brax") if res.get(k, {}).get("calls")]
  calls = sum(b["calls"] for b in blocks)
  if not calls:
    return
  times = [t for b in blocks for t in b["call_s"]]
  res.update(calls=calls, timed_env_steps=calls * n * num_envs, timed_s=sum(times),
             sps=calls * n * num_envs / sum(times),
             median_call_sps=n * num_envs / statistics.median(times),
             grad_steps_per_s=calls * n * grad_updates / sum(times),
             nonfinite=sum(b["nonfinite"] for b in blocks))


# ---------------------------------------------------------------------------------------------
# Brax


def _device_put_replicated(x, devices):
  """What ``jax.device_put_replicated`` did (gone in jax >= 0.10): a leading device axis."""
  from jax.sharding import Mesh, NamedSharding, PartitionSpec
  devices = list(devices)
  sharding = NamedSharding(Mesh(np.array(devices), ("d",)), PartitionSpec("d"))
  return jax.tree.map(
      lambda a: jax.device_put(jnp.stack([jnp.asarray(a)] * len(devices)), sharding), x)


@contextlib.contextmanager
def replicated_shim():
  """Sets `_device_put_replicated` on ``jax`` while Brax's train runs, if jax lacks it."""
  if hasattr(jax, "device_put_replicated"):
    yield False
    return
  jax.device_put_replicated = _device_put_replicated
  try:
    yield True
  finally:
    del jax.device_put_replicated


class _NullEvalEnv:
  """An env of the training env's shapes that does nothing (Brax's per-epoch evaluator runs on
  it, so evaluation compiles no MJX rollout). Batched like `TrainingEnv`: reset((B, 2) keys)."""

  def __init__(self, observation_size: int, action_size: int):
    self.observation_size = int(observation_size)
    self.action_size = int(action_size)

  def reset(self, keys):
    from brax.envs import State
    z = jnp.zeros(keys.shape[:1], jnp.float32)
    return State(pipeline_state=None, obs=jnp.zeros(keys.shape[:1] + (self.observation_size,)),
                 reward=z, done=z, metrics={}, info={"steps": z})

  def step(self, state, action):
    del action
    return state.replace(info=dict(state.info, steps=state.info["steps"] + 1))


def _identity_wrap(env, **unused):
  """A ``wrap_env_fn`` that leaves the env as it is (`TrainingEnv` already batches, truncates
  and auto-resets)."""
  del unused
  return env


def brax_kwargs(tenv, cfg, args, epochs: int, steps_per_epoch: int, progress_fn):
  from brax.training.agents.sac import networks as sac_networks
  s = cfg.sac
  num_envs = int(s.num_envs)
  prefill_env_steps = -(-int(s.min_replay_size) // num_envs) * num_envs
  return dict(
      environment=tenv, wrap_env=False,
      num_timesteps=prefill_env_steps + epochs * steps_per_epoch * num_envs,
      episode_length=1,  # with wrap_env=False this only sizes the evaluation unroll
      num_envs=num_envs, num_eval_envs=1, num_evals=epochs + 1,
      learning_rate=float(s.learning_rate), discounting=float(s.discounting),
      seed=int(args.seed), batch_size=int(s.batch_size),
      normalize_observations=bool(s.normalize_observations), max_devices_per_host=1,
      reward_scaling=float(s.reward_scaling), tau=float(s.tau),
      min_replay_size=int(s.min_replay_size), max_replay_size=int(s.max_replay_size),
      grad_updates_per_step=int(s.grad_updates_per_step), deterministic_eval=True,
      network_factory=functools.partial(sac_networks.make_sac_networks,
                                        hidden_layer_sizes=tuple(int(h) for h in s.hidden_sizes),
                                        q_network_layer_norm=bool(s.layer_norm)),
      progress_fn=progress_fn,
      eval_env=_NullEvalEnv(tenv.observation_size, tenv.action_size))


def plan_brax(args, ours: dict[str, Any], left: float, num_envs: int) -> tuple[int, str | None]:
  """Epochs that fit in ``left`` seconds, predicted from our compile times and SPS."""
  epochs = args.brax_epochs
  if not ours.get("sps"):
    return epochs, None
  per_epoch = args.brax_steps_per_epoch * num_envs / ours["sps"]
  # enough timed epochs for --min-time at our rate (Brax's is of the same order)
  epochs = max(epochs, min(1 + args.warmup + math.ceil(args.min_time / per_epoch), 21))
  fixed = 1.2 * (ours.get("init_s", 0) + ours.get("prefill_s", 0) + ours.get("compile_s", 0))
  wanted = epochs
  while epochs > 2 + args.warmup and fixed + epochs * per_epoch > left:
    epochs -= 1
  note = None
  if epochs < wanted:
    note = (f"--max-seconds: {wanted} epochs predicted to overrun the {left:.0f} s left; "
            f"ran {epochs}")
  return epochs, note


def run_brax_train(kw: dict[str, Any], res: dict[str, Any], started: Callable[[], bool],
                   before_retry: Callable[[], None] = lambda: None) -> None:
  """``brax.training.agents.sac.train.train(**kw)`` under jax >= 0.10 (`replicated_shim`).
  Brax 0.14.2 defines its PRNG key ``rng`` only inside ``if wrap_env:``, so ``wrap_env=False``
  dies before anything is compiled or run; then (unless ``started()``: the error came from
  elsewhere) the same thing runs through ``wrap_env=True`` with an identity wrapper. ``res``
  records which, and the shim."""
  from brax.training.agents.sac import train as brax_sac
  with replicated_shim() as shimmed:
    res["device_put_replicated_shim"] = shimmed
    try:
      brax_sac.train(**kw)
      res["wrap_env"] = "wrap_env=False"
    except UnboundLocalError as e:
      if started() or "rng" not in str(e):
        raise
      res["wrap_env_false_error"] = short(e)
      res["wrap_env"] = "wrap_env=True, wrap_env_fn=identity (wrap_env=False: see error)"
      before_retry()
      brax_sac.train(**dict(kw, wrap_env=True, wrap_env_fn=_identity_wrap))


def bench_brax(tenv, cfg, args, epochs: int, res: dict[str, Any], save) -> None:
  num_envs = int(cfg.sac.num_envs)
  spe = args.brax_steps_per_epoch
  epoch_env_steps = spe * num_envs
  rows: list[dict[str, float]] = []

  def progress_fn(step, metrics):
    if "training/sps" in metrics:
      rows.append(dict(env_steps=int(step), sps=float(metrics["training/sps"]),
                       walltime_s=float(metrics["training/walltime"]),
                       critic_loss=float(metrics.get("training/critic_loss", float("nan")))))

  kw = brax_kwargs(tenv, cfg, args, epochs, spe, progress_fn)
  res.update(epochs_planned=epochs, steps_per_epoch=spe, epoch_env_steps=epoch_env_steps,
             num_timesteps=kw["num_timesteps"], num_evals=kw["num_evals"],
             episode_length_arg=kw["episode_length"], eval_env="_NullEvalEnv",
             max_devices_per_host=kw["max_devices_per_host"])
  t = time.perf_counter()

  def restart_clock():  # the failed wrap_env=False attempt is not Brax's time
    nonlocal t
    t = time.perf_counter()
  try:
    run_brax_train(kw, res, started=lambda: bool(rows), before_retry=restart_clock)
  except BudgetExceeded:
    res["stopped"] = f"--max-seconds {args.max_seconds:g} reached after {len(rows)} epochs"
  except Exception as e:  # noqa: BLE001 - recorded in the JSON instead of a number
    res["error"] = short(e)
    res["traceback"] = traceback.format_exc()[-4000:]
    print(f"[brax] failed: {short(e, 300)}", flush=True)
  res["wall_s"] = time.perf_counter() - t
  res["epochs"] = rows
  if rows:
    first = rows[0]
    first_s = epoch_env_steps / first["sps"]
    res["prefill_s"] = first["walltime_s"] - first_s  # Brax starts its clock at the prefill
    res["first_epoch_s"] = first_s
  res["warmup_epochs"] = args.warmup
  timed = rows[1 + args.warmup:]
  if timed:
    times = [epoch_env_steps / r["sps"] for r in timed]
    res.update(timed_epochs=len(timed), timed_env_steps=len(timed) * epoch_env_steps,
               timed_s=sum(times), sps=len(timed) * epoch_env_steps / sum(times),
               median_epoch_sps=statistics.median(r["sps"] for r in timed),
               grad_steps_per_s=len(timed) * spe * int(cfg.sac.grad_updates_per_step)
               / sum(times),
               compile_s=res["first_epoch_s"] - statistics.median(times))
    print(f"[brax] {res['sps']:,.0f} env steps/s over {len(timed)} epochs x {spe} steps x "
          f"{num_envs} envs (first epoch {res['first_epoch_s']:.1f} s incl. compile, prefill "
          f"{res['prefill_s']:.1f} s)", flush=True)
  elif "error" not in res:
    res.setdefault("error", "no timed epoch finished" + (f" ({res['stopped']})"
                                                          if "stopped" in res else ""))
  save()


# ---------------------------------------------------------------------------------------------
# where a train step's time goes


def _median_call_s(fn, args, min_time: float, reps: int = 3) -> float:
  """Median wall time of ``fn(*args)`` after two warm-up calls (compile + weak types)."""
  jax.block_until_ready(fn(*args))
  jax.block_until_ready(fn(*args))
  times = []
  while len(times) < reps or (sum(times) < min_time and len(times) < 20 * reps):
    t = time.perf_counter()
    jax.block_until_ready(fn(*args))
    times.append(time.perf_counter() - t)
  return statistics.median(times)


def bench_breakdown(agent, cfg, args, res: dict[str, Any], ours: dict[str, Any],
                    brax_res: dict[str, Any], save) -> None:
  """Per train step: the env step alone (``TrainingEnv.step``, random actions), our
  ``grad_updates_per_step`` SGD steps alone (`SAC._sgd_step`: one fused backward pass), and
  Brax's alone (its three `gradient_update_fn` updates in sequence, as ``sac.train`` runs them:
  the same networks, optimizers and batch), each ``--steps-per-call`` train steps' worth
  scanned inside one jit (as ``train_steps`` runs them), per train step."""
  from brax.training import gradients, types
  from brax.training.agents.sac import losses as brax_losses
  from jax.sharding import PartitionSpec as P
  from relay_mjx.agents.sac import AXIS
  n, g, b = args.steps_per_call, int(cfg.sac.grad_updates_per_step), int(cfg.sac.batch_size)
  obs_size, act = agent.obs_size, agent.action_size
  res.update(method=bench_breakdown.__doc__.split("\n\n")[0].replace("\n", " "),
             steps_per_call=n)
  ts, es, _ = agent.init(jax.random.PRNGKey(args.seed + 1))

  def env_scan(es, key):
    def body(es, k):
      a = jax.random.uniform(k, (es.obs.shape[0], act), minval=-1.0, maxval=1.0)
      return agent.env.step(es, a), ()
    return jax.lax.scan(body, es, jax.random.split(key, n))[0]

  res["env_step_s"] = _median_call_s(jax.jit(env_scan), (es, jax.random.PRNGKey(2)),
                                     args.min_time) / n
  save()
  k = jax.random.split(jax.random.PRNGKey(3), 5)
  tr = types.Transition(
      observation=jax.random.normal(k[0], (g, b, obs_size)),
      action=jax.random.uniform(k[1], (g, b, act), minval=-1.0, maxval=1.0),
      reward=jax.random.normal(k[2], (g, b)), discount=jnp.ones((g, b)),
      next_observation=jax.random.normal(k[3], (g, b, obs_size)),
      extras={"state_extras": {"truncation": jnp.zeros((g, b))}, "policy_extras": {}})
  noise = jax.random.normal(k[4], (g, b, 2, act))
  def repeat(f):  # n train steps' worth of SGD in one call, as train_steps runs it
    return lambda ts, *a: jax.lax.scan(lambda c, _: (f(c, *a), ()), ts, None, length=n)[0]

  ours_sgd = jax.jit(agent._sharded(
      repeat(lambda ts, batch: jax.lax.scan(agent._sgd_step, ts, batch)[0]),
      (P(), P(None, AXIS)), P()))
  res["ours_sgd_s"] = _median_call_s(ours_sgd, (ts, (tr, noise)), args.min_time) / n
  save()
  s = cfg.sac
  alpha_loss, critic_loss, actor_loss = brax_losses.make_losses(
      agent.networks, reward_scaling=s.reward_scaling, discounting=s.discounting,
      action_size=act)
  au = gradients.gradient_update_fn(alpha_loss, agent.alpha_optimizer, pmap_axis_name=None)
  cu = gradients.gradient_update_fn(critic_loss, agent.q_optimizer, pmap_axis_name=None)
  pu = gradients.gradient_update_fn(actor_loss, agent.policy_optimizer, pmap_axis_name=None)

  def brax_sgd(ts, trs, key):
    def body(carry, t):  # brax.training.agents.sac.train's sgd_step, on our TrainingState
      ts, key = carry
      key, ka, kc, kp = jax.random.split(key, 4)
      _, log_alpha, a_opt = au(ts.log_alpha, ts.policy_params, ts.normalizer_params, t, ka,
                               optimizer_state=ts.alpha_optimizer_state)
      alpha = jnp.exp(log_alpha)
      _, q, q_opt = cu(ts.q_params, ts.policy_params, ts.normalizer_params, ts.target_q_params,
                       alpha, t, kc, optimizer_state=ts.q_optimizer_state)
      _, pol, p_opt = pu(ts.policy_params, ts.normalizer_params, q, alpha, t, kp,
                         optimizer_state=ts.policy_optimizer_state)
      target = jax.tree.map(lambda x, y: x * (1 - s.tau) + y * s.tau, ts.target_q_params, q)
      return (ts.replace(policy_params=pol, policy_optimizer_state=p_opt, q_params=q,
                         q_optimizer_state=q_opt, target_q_params=target, log_alpha=log_alpha,
                         alpha_optimizer_state=a_opt), key), ()
    return jax.lax.scan(body, (ts, key), trs)[0][0]

  ts1 = jax.device_put(ts, jax.devices()[0])
  res["brax_sgd_s"] = _median_call_s(jax.jit(repeat(brax_sgd)),
                                     (ts1, tr, jax.random.PRNGKey(4)), args.min_time) / n
  res["sgd_ratio_brax_over_ours"] = res["brax_sgd_s"] / res["ours_sgd_s"]
  num_envs = int(cfg.sac.num_envs)
  if ours.get("sps"):
    it = num_envs / ours["sps"]
    res["ours_iteration_s"] = it
    res["ours_env_share"] = res["env_step_s"] / it
    res["ours_sgd_share"] = res["ours_sgd_s"] / it
  if brax_res.get("sps"):
    it = num_envs / brax_res["sps"]
    res["brax_iteration_s"] = it
    # what bounds the whole-iteration ratio: Brax's iteration over ours with SGD free
    res["ratio_bound_if_our_sgd_were_free"] = it / res["env_step_s"]
  print(f"[breakdown] per train step: env {res['env_step_s'] * 1e3:.2f} ms, our SGD "
        f"{res['ours_sgd_s'] * 1e3:.2f} ms, Brax SGD {res['brax_sgd_s'] * 1e3:.2f} ms "
        f"({res['sgd_ratio_brax_over_ours']:.2f}x)", flush=True)
  save()


# ---------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> dict[str, Any]:
  argv = list(sys.argv[1:] if argv is None else argv)
  args = parse_args(argv)
  t0 = time.perf_counter()
  deadline = t0 + args.max_seconds
  command = " ".join([os.path.basename(sys.executable), "benchmarks/sac_throughput.py", *argv])
  cfg = make_config(args)
  settings = learner_settings(cfg)
  import brax
  payload: dict[str, Any] = dict(
      name=os.path.splitext(os.path.basename(args.out))[0], **provenance(command=command),
      brax_version=brax.__version__, platform=args.platform, config=args.config,
      env=dict(kind=cfg.env_kind, lesson=int(cfg.env.lesson),
               episode_length=int(cfg.env.episode_length)),
      settings=settings, quick=args.quick, overrides=list(args.overrides), seeds=[args.seed],
      max_seconds=args.max_seconds, min_time_s=args.min_time, cpu_count=os.cpu_count(),
      load_avg_start=_loadavg(),
      metric="env transitions per second of the whole training iteration (acting in all envs, "
             "replay insert, grad_updates_per_step SGD steps), compile excluded",
      ours={}, brax={}, sps_ratio_ours_over_brax=None)

  def save():
    payload["wall_time_s"] = time.perf_counter() - t0
    payload["load_avg_end"] = _loadavg()
    write_json(args.out, payload)

  print(f"device: {payload['device']}; config {args.config}"
        f"{' (quick)' if args.quick else ''}: " + ", ".join(
            f"{k}={settings[k]}" for k in ("num_envs", "batch_size", "grad_updates_per_step",
                                           "hidden_sizes")) + f"; budget {args.max_seconds:g} s",
        flush=True)
  if args.env == "point_mass":
    from relay_mjx.agents.sac import SAC
    from relay_mjx.envs.toy import PointMass
    from relay_mjx.envs.wrappers import TrainingEnv
    pm = PointMass()
    tenv = TrainingEnv(pm, pm.config.episode_length)
    agent = SAC(tenv, cfg.sac)
    payload["env"] = dict(kind="point_mass", lesson=None,
                          episode_length=int(pm.config.episode_length))
  else:
    _, tenv, agent = build(cfg)
  payload["env"].update(observation_size=int(tenv.observation_size),
                        action_size=int(tenv.action_size))
  with alarm_at(deadline):
    rerun = None
    try:
      rerun = bench_ours(agent, cfg, args, payload["ours"], save)
    except BudgetExceeded:
      payload["ours"].setdefault("stopped", f"--max-seconds {args.max_seconds:g} reached")
    left = deadline - time.perf_counter()
    if args.no_brax:
      payload["brax"]["skipped"] = "--no-brax"
    elif left <= 0:
      payload["brax"]["skipped"] = f"--max-seconds {args.max_seconds:g} spent before Brax ran"
    else:
      epochs, note = plan_brax(args, payload["ours"], left, settings["num_envs"])
      if note:
        payload["brax"]["note"] = note
      try:
        bench_brax(tenv, cfg, args, epochs, payload["brax"], save)
      except BudgetExceeded:  # between Brax's return and our bookkeeping
        payload["brax"].setdefault("stopped", f"--max-seconds {args.max_seconds:g} reached")
      # ours once more, after Brax (no compile: the same executable and state): an A-B-A order
      ours = payload["ours"]
      if rerun is not None and payload["brax"].get("sps") and time.perf_counter() < deadline:
        try:
          rerun("after_brax")
          a = ours["after_brax"]
          if a.get("sps"):
            print(f"[ours] after Brax: {a['sps']:,.0f} env steps/s over {a['calls']} calls; "
                  f"both blocks: {ours['sps']:,.0f}", flush=True)
        except BudgetExceeded:
          ours.setdefault("after_brax", {})["stopped"] = f"--max-seconds {args.max_seconds:g}"
  ours_sps, brax_sps = payload["ours"].get("sps"), payload["brax"].get("sps")
  if ours_sps and brax_sps:
    payload["sps_ratio_ours_over_brax"] = ours_sps / brax_sps
  save()
  if args.breakdown and time.perf_counter() < deadline:
    payload["breakdown"] = {}
    try:
      with alarm_at(deadline):
        bench_breakdown(agent, cfg, args, payload["breakdown"], payload["ours"],
                        payload["brax"], save)
    except BudgetExceeded:
      payload["breakdown"]["stopped"] = f"--max-seconds {args.max_seconds:g} reached"
    save()
  print(f"wrote {args.out} ({payload['wall_time_s']:.0f} s): ours "
        f"{_fmt(ours_sps)} env steps/s, brax {_fmt(brax_sps)}"
        + (f", ratio ours/brax {payload['sps_ratio_ours_over_brax']:.2f}"
           if payload["sps_ratio_ours_over_brax"] else
           (f" ({payload['brax'].get('error') or payload['brax'].get('skipped')})"
            if not brax_sps else "")), flush=True)
  return payload


def _fmt(x) -> str:
  return "n/a" if x is None or not math.isfinite(x) else f"{x:,.0f}"


def _loadavg() -> list[float] | None:
  """1, 5, 15-minute load averages: other work on the machine skews the figures."""
  try:
    return [round(x, 2) for x in os.getloadavg()]
  except OSError:
    return None


if __name__ == "__main__":
  main()
