"""The training loop: SAC on a named config, with evals, logs, checkpoints and resume.

Impure boundary: this module does the I/O (files, TensorBoard, progress bar, clocks); everything
it calls per step (`SAC.train_steps`, `evaluate_policy`) is a pure jitted function.

A workdir holds::

    config.json            the resolved config
    metrics.csv            one row per evaluation (success, CI, return, env steps, wall time)
    events.out.tfevents.*  TensorBoard scalars (training and eval)
    checkpoints/           complete TrainingState checkpoints (see training.checkpoint)
    policy/                the newest policy (normalizer, policy, Q params) for evaluation
    eval.json              the final evaluation, in the results format of docs/design.md
    train.log              what orbax and asyncio log (kept out of the terminal)
    affordance/            the pre-trained affordance net (configs with affordance.enabled)
    affordance.json        its held-out metrics and the harvest's class counts

A fresh run refuses a workdir that holds anything (``overwrite`` deletes an earlier run's
files first); ``resume`` continues from the newest checkpoint that restores, or says that there
is none and starts fresh. SIGINT / SIGTERM checkpoint the current step and raise `Interrupted`
(a second one exits at once); checkpoints are also written every ``checkpoint.every_s``.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import json
import os
import shutil
import signal
import sys
import threading
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

from relay_mjx import compile_cache, provenance
from relay_mjx.agents.sac import SAC, make_mesh, relayout_replay
from relay_mjx.envs import lesson_config, make_env
from relay_mjx.maps.sets import generated_seeds, map_block
from relay_mjx.sim.scene import size_warp_batch
from relay_mjx.envs.wrappers import TrainingEnv
from relay_mjx.training import checkpoint as ckpt
from relay_mjx.training import config as C
from relay_mjx.training.config import REPO
from relay_mjx.training.rollout import evaluate_policy, lower_evaluate, wilson_ci

# what a run writes in its workdir (``overwrite`` deletes these, and nothing else)
RUN_FILES = ("config.json", "metrics.csv", "metrics.csv.tmp", "train.csv", "train.csv.tmp",
             "eval.json", "eval.json.tmp",
             "train.log", "checkpoints", "policy", "policy.tmp", "policy.old", "affordance",
             "affordance.tmp", "affordance.old", "affordance.json", "affordance.json.tmp")
TB_PREFIX = "events.out.tfevents."
# config keys a resume may change: how long to train, and how the run is done (not what)
RESUMABLE = ("train.num_timesteps", "train.max_wall_time_s", "curriculum.budget_s",
             "train.eval_batch", "train.precompile_evals_later",
             "train.progress_bar", "checkpoint.keep", "checkpoint.every_s", "parallel.devices")

CSV_FIELDS = ["lesson", "env_steps", "grad_steps", "wall_time_s", "train_time_s", "success",
              "success_ci95_low", "success_ci95_high", "return", "length", "episodes",
              "nonfinite", "confirm",  # confirm: 1 on the eval that checks a reached target
              # the training episodes (sampled actions) that ended since the last eval was due:
              # their success rate (blank where none ended; what train.eval_gate reads)
              "train_success"]
# train.csv: one row per train call (`train.steps_per_call` steps of every env); the episode
# columns are of the training episodes that ended in the call (blank where none did), the
# losses and alpha the call's means
TRAIN_CSV_FIELDS = ["lesson", "env_steps", "wall_time_s", "train_time_s", "sps", "episodes",
                    "episode_success", "episode_return", "critic_loss", "actor_loss", "alpha",
                    "nonfinite"]


def map_stream_every(cfg: ml_collections.ConfigDict,
                     env_cfg: ml_collections.ConfigDict | None = None) -> int:
  """Env steps between map blocks when the run trains on a stream of generated maps (a
  ``gen:`` batch and ``train.map_refresh_every`` > 0); 0 when it does not. ``env_cfg``: the
  env config to read ``maps`` from (default ``cfg.env``)."""
  every = int(cfg.train.get("map_refresh_every", 0) or 0)
  maps = (cfg.env if env_cfg is None else env_cfg).get("maps", "") or ""
  return every if every and generated_seeds(maps) is not None else 0


def map_block_at(cfg: ml_collections.ConfigDict, env_steps: int) -> int:
  """The block of generated maps a run trains on at ``env_steps`` (``train.map_refresh_every``;
  0 without a refresh or a ``gen:`` batch): a function of the step, so a resumed run picks up
  the block it was on."""
  every = map_stream_every(cfg)
  return int(env_steps) // every if every else 0


def build_envs(cfg: ml_collections.ConfigDict, lesson: int | None = None, block: int = 0,
               sizes: dict | None = None):
  """-> (env, training env) for ``cfg`` (see `build`); a run with a stream of generated maps
  pads each batch's arrays to at least ``sizes`` (a `PushEnv.sizes`), with headroom."""
  env_cfg = cfg.env if lesson is None else lesson_config(cfg.env_kind, cfg.env, lesson)
  if block:
    env_cfg = env_cfg.copy_and_resolve_references()
    env_cfg.maps = map_block(env_cfg.maps, block)
  # MJX-Warp's contact buffer is sized for a batch: the largest this run steps at once
  env_cfg = size_warp_batch(env_cfg, max(int(cfg.sac.num_envs), int(cfg.train.eval_episodes),
                                         int(cfg.train.final_eval_episodes)))
  stream = bool(map_stream_every(cfg, env_cfg))
  train_env = make_env(cfg.env_kind, config=env_cfg, sizes=sizes if stream else None,
                       headroom=stream)
  tenv = TrainingEnv(train_env, env_cfg.episode_length)
  env = train_env.for_evaluation()  # evaluations (and the published policy) face the task
  return env, tenv


def build(cfg: ml_collections.ConfigDict, lesson: int | None = None, block: int = 0,
          envs: tuple | None = None):
  """-> (env, training env, SAC learner) for ``cfg`` (at ``lesson`` if given: the env's lesson
  table decides what else that lesson changes, `relay_mjx.envs.lesson_config`; on block
  ``block`` of its stream of generated maps, `map_block_at`); ``envs``: `build_envs`' result,
  if built already."""
  from relay_mjx.agents.policy import make_affordance
  env, tenv = envs if envs is not None else build_envs(cfg, lesson, block)
  # configs written before data parallelism (published policies) have no 'parallel' group
  devices = int(cfg.get("parallel", {}).get("devices", 0))
  return env, tenv, SAC(tenv, cfg.sac, mesh=make_mesh(devices), aux=make_affordance(cfg, {}, env))


class MapPrefetch:
  """Builds the envs of a run's next block of generated maps in a background thread while the
  current block trains (generating maps and their distance fields is host work of tens of
  seconds for 256 maps; the training step runs on the device meanwhile)."""

  def __init__(self):
    self._key, self._thread, self._out = None, None, None

  @staticmethod
  def _key_of(lesson, block, sizes):
    return (lesson, block, tuple(sorted((sizes or {}).items())))

  def start(self, cfg, lesson, block, sizes):
    """Starts building block ``block``'s envs, padded to at least ``sizes``."""
    key = self._key_of(lesson, block, sizes)
    if self._key == key:
      return
    self.wait()

    def work():
      try:
        self._out = ("ok", build_envs(cfg, lesson, block, sizes=sizes))
      except BaseException as e:  # re-raised where the envs are needed
        self._out = ("error", e)
    self._key, self._out = key, None
    self._thread = threading.Thread(target=work, name=f"maps-block-{block}", daemon=True)
    self._thread.start()

  def wait(self):
    """Waits for a build under way (its result is kept for `take`)."""
    if self._thread is not None:
      self._thread.join()

  def take(self, cfg, lesson, block, sizes):
    """The envs of ``block`` padded to at least ``sizes``: the prefetched ones if they were
    started so, else built now."""
    if self._key == self._key_of(lesson, block, sizes):
      self.wait()
      kind, out = self._out
      self._key, self._thread, self._out = None, None, None
      if kind == "error":
        raise out
      return out
    self.wait()
    return build_envs(cfg, lesson, block, sizes=sizes)


def refresh_maps(cfg, lesson, block, env, tenv, agent, prefetch: MapPrefetch | None = None):
  """Moves a run on to block ``block`` of its generated maps -> (env, training env, learner,
  kept). Where the new maps' arrays fit the current sizes, the current env objects take them
  (`PushEnv.load`) and the learner and its compiled steps are kept (``kept``: True); else all
  three are built anew (their steps compile on first use). ``prefetch``: the envs may have been
  built already (`MapPrefetch`)."""
  train_env = tenv.unwrapped
  new_env, new_tenv = (prefetch or MapPrefetch()).take(cfg, lesson, block, train_env.sizes)
  evaluates_itself = env is train_env
  if evaluates_itself == (new_env is new_tenv.unwrapped) and train_env.load(new_tenv.unwrapped):
    if evaluates_itself or env.load(new_env):
      return env, tenv, agent, True
  return (*build(cfg, lesson, block, envs=(new_env, new_tenv)), False)


def policy_payload(ts) -> dict[str, Any]:
  """What evaluation and warm starts need: normalizer, policy and Q parameters."""
  return dict(normalizer_params=ts.normalizer_params, policy_params=ts.policy_params,
              q_params=ts.q_params, log_alpha=ts.log_alpha, aux_params=ts.aux_params)


def _warm_start(ts, params: dict[str, Any], cfg) -> Any:
  """A fresh train state ``ts`` that starts from a saved policy's ``params`` (`load_policy_dir`):
  policy, Q (the target Q too) and normalizer, and with ``cfg.init_from_alpha`` also its
  ``log_alpha``. Optimiser states stay fresh: a saved policy has none. Alpha's
  (``alpha_optimizer_state``, Adam's moments and step count for ``log_alpha``) is a field of its
  own and stays fresh too: with ``init_from_alpha`` its first updates start from the saved
  ``log_alpha`` with zero moments, as a fresh run's start from ``sac.init_log_alpha``."""
  ts = ts.replace(policy_params=params["policy_params"], q_params=params["q_params"],
                  target_q_params=params["q_params"],
                  normalizer_params=params["normalizer_params"])
  if cfg.get("init_from_alpha", False):
    # the train state's shape and dtype (a float32 scalar): the programs lowered on a fresh
    # state (the early precompile) are still the ones the first calls run
    ts = ts.replace(log_alpha=jnp.asarray(params["log_alpha"], ts.log_alpha.dtype)
                    .reshape(ts.log_alpha.shape))
  return ts


def load_policy_dir(run: str, agent: SAC) -> tuple[dict[str, Any], dict[str, Any]]:
  """Loads the policy of ``run`` (a workdir or results/policies/NAME) for ``agent``'s networks."""
  path = os.path.join(run, "policy") if os.path.isdir(os.path.join(run, "policy")) else run
  marker = os.path.join(path, ckpt.MARKER)
  if os.path.exists(marker):  # networks of other sizes: one clear line, not orbax's shape error
    with open(marker, encoding="utf-8") as f:
      theirs = json.load(f).get("config", {}).get("sac", {}).get("hidden_sizes")
    ours = list(agent.config.hidden_sizes)
    if theirs is not None and list(theirs) != ours:
      raise C.ConfigError(f"{run} has networks of hidden_sizes {tuple(theirs)}, this config "
                          f"{tuple(ours)}: set sac.hidden_sizes={tuple(theirs)} (a warm start "
                          "needs the networks it starts from)")
  ts, _, _ = jax.eval_shape(agent.init, jax.random.PRNGKey(0))
  target = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), policy_payload(ts))
  return ckpt.load_policy(path, target)


class RunError(ValueError):
  """A run that cannot start as asked (a non-empty workdir, a resume with another config)."""


class Interrupted(Exception):
  """Training stopped by a signal, after checkpointing the current step."""

  def __init__(self, signum: int, env_steps: int, lesson: int, checkpoint: str):
    self.signum, self.env_steps, self.lesson, self.checkpoint = signum, env_steps, lesson, checkpoint
    super().__init__(f"{signal.Signals(signum).name}: stopped at env step {env_steps:,} "
                     f"(lesson {lesson}), checkpoint {checkpoint}")


def _open_csv(path: str, fields: list[str], upto: int | None):
  """-> (file, writer, kept rows) of a CSV log appended to: a resumed run (``upto``: the env
  step it resumed from) keeps the rows up to it, a fresh one none. Written whole and renamed
  into place first, so that once the file exists it has its header (an older killed run's
  missing header is written back)."""
  rows = _read_rows(path, fields) if upto is not None else []
  rows = [r for r in rows if _int(r.get("env_steps")) is not None
          and _int(r["env_steps"]) <= upto]
  tmp = path + ".tmp"
  with open(tmp, "w", newline="", encoding="utf-8") as f:
    w = csv.DictWriter(f, fieldnames=fields)
    w.writeheader()
    w.writerows({k: r.get(k) for k in fields} for r in rows)
  os.replace(tmp, path)
  f = open(path, "a", newline="", encoding="utf-8")
  return f, csv.DictWriter(f, fieldnames=fields), rows


def _summary_writer():
  """tensorboardX's ``SummaryWriter`` (None without tensorboardX), imported without PyTorch.

  tensorboardX imports torch whenever it can, only to accept torch tensors (the logger writes
  floats). On a machine that has PyTorch (the GPU machines here do) that import alone cost
  every run a few seconds of start-up, inside the build's ``logs_s``. Unless this process has
  imported torch already, tensorboardX's import finds none; later imports of torch work."""
  hide = "torch" not in sys.modules
  if hide:
    sys.modules["torch"] = None  # `import torch` raises ImportError while this is set
  try:
    from tensorboardX import SummaryWriter
  except ImportError:
    return None
  finally:
    if hide and sys.modules.get("torch", 0) is None:
      del sys.modules["torch"]
  return SummaryWriter


class _Logger:
  """metrics.csv (the evaluations), train.csv (every train call) and TensorBoard.

  ``upto``: a resumed run keeps only the rows up to the env step it resumed from (rows a killed
  process wrote after its last checkpoint would be trained again).
  """

  def __init__(self, workdir: str, upto: int | None = None):
    self.csv_path = os.path.join(workdir, "metrics.csv")
    self._csv, self._writer, rows = _open_csv(self.csv_path, CSV_FIELDS, upto)
    self.kept = [_typed_row(r) for r in rows]  # the evaluations of the processes before this
    # what the training episodes and losses did between evaluations (with the eval gate on,
    # the only record of a run far from its target)
    self._train_csv, self._train_writer, _ = _open_csv(os.path.join(workdir, "train.csv"),
                                                       TRAIN_CSV_FIELDS, upto)
    writer = _summary_writer()
    self.tb = writer(workdir) if writer is not None else None  # TensorBoard is optional

  def train_row(self, row: dict[str, Any]):
    self._train_writer.writerow({k: row.get(k) for k in TRAIN_CSV_FIELDS})
    self._train_csv.flush()

  def scalars(self, prefix: str, metrics: dict[str, float], step: int):
    if self.tb is not None:
      for k, v in metrics.items():
        self.tb.add_scalar(f"{prefix}/{k}", float(v), step)

  def eval_row(self, row: dict[str, Any]):
    self._writer.writerow({k: row.get(k) for k in CSV_FIELDS})
    self._csv.flush()

  def close(self):
    self._csv.close()
    self._train_csv.close()
    if self.tb is not None:
      self.tb.close()


def _int(v):
  try:
    return int(float(v))
  except (TypeError, ValueError):
    return None


def _typed_row(r: dict[str, str]) -> dict[str, Any]:
  """A metrics.csv row with the numbers `_first_at_target` reads as numbers."""
  num = lambda v: float(v) if v not in (None, "") else float("nan")
  return dict(r, lesson=_int(r.get("lesson")), env_steps=_int(r.get("env_steps")),
              episodes=_int(r.get("episodes")), confirm=_int(r.get("confirm")) or 0,
              success=num(r.get("success")), wall_time_s=num(r.get("wall_time_s")))


def _read_rows(path: str, fields: list[str] = CSV_FIELDS) -> list[dict[str, str]]:
  """The rows of a CSV log of ``fields`` (metrics.csv's by default), with or without its header
  line (a killed run's may lack it)."""
  if not os.path.exists(path):
    return []
  with open(path, encoding="utf-8", newline="") as f:
    lines = f.read().splitlines()
  if not lines:
    return []
  has_header = lines[0].split(",")[:2] == fields[:2]
  return list(csv.DictReader(lines[1:] if has_header else lines,
                             fieldnames=lines[0].split(",") if has_header else fields))


def eval_batch_of(cfg) -> int:
  """``train.eval_batch`` as the run uses it: at most the larger of the two evaluation sizes (a
  batch beyond it would only pad every evaluation; the CPU profile's 64, say, in a run that
  evaluates 8 episodes); 0: each evaluation in one batch."""
  b = int(cfg.train.get("eval_batch", 0))
  return min(b, max(int(cfg.train.eval_episodes), int(cfg.train.final_eval_episodes))) if b else 0


def _evaluate(env, agent, ts, key, episodes, sample: bool = False,
              batch: int = 0) -> dict[str, Any]:
  # params as an argument: every eval of the run reuses one compiled rollout (a policy closing
  # over its params recompiled the env rollout at each eval); on the learner's mesh: its
  # devices share the episodes, and the physics step traced for training is reused.
  # ``sample`` (train.eval_sample): the policy's sampled actions instead of its mean
  # ``batch`` (train.eval_batch): the episodes in batches of that many (0: one batch)
  r = evaluate_policy(env, key=key, episodes=episodes, batch=batch or None,
                      **_eval_args(agent, ts, sample))
  s = float(r["success"].mean())
  lo, hi = wilson_ci(float(r["success"].sum()), len(r["success"]))
  return dict(success=s, success_ci95=[lo, hi], episodes=int(len(r["success"])),
              **{"return": float(r["return"].mean())}, length=float(r["length"].mean()),
              nonfinite=int(r["nonfinite"].sum()), actions="sampled" if sample else "mean")


def _eval_args(agent, ts, sample) -> dict[str, Any]:
  return dict(policy=agent.policy_sample if sample else agent.policy_apply,
              params=agent.policy_params(ts), mesh=agent.mesh, sample=bool(sample))


Jobs = list[tuple[str, Callable[[], Any]]]  # (name, lower): lower() -> a jax.stages.Lowered


def precompile(jobs: Jobs, later: Jobs = ()) -> dict[str, Any]:
  """Compiles programs before their first call: ``jobs`` are ``(name, lower)``, ``lower()``
  returning a `jax.stages.Lowered`. Each is traced and lowered on this thread (Python: one at a
  time) and handed to a thread pool to compile while the next one lowers; XLA compiles outside
  Python's lock, so the programs compile side by side on the host's cores. Returns the wall time
  and the compile events (`compile_cache.CompileTimes`); the first calls then compile nothing.

  ``later``: programs needed only after a while (a run's evaluations). Once ``jobs`` are
  lowered, they lower on a thread of their own and compile in the background (`_Later`): this
  returns once ``jobs`` are compiled, with their handle under ``"later"``."""
  from concurrent.futures import ThreadPoolExecutor
  t0 = time.time()
  # per program, seconds from the start: when its lowering ended and when its compile did (the
  # last to end is the critical path)
  when: dict[str, dict[str, float]] = {}
  after = None
  with compile_cache.CompileTimes() as ct, ThreadPoolExecutor(max_workers=len(jobs)) as pool:
    pending: list = []
    _lower_and_submit(jobs, pool, t0, when, pending)
    if later:
      after = _Later(later, t0)
    try:
      for f in pending:
        f.result()
    except BaseException:
      if after is not None:  # nobody will wait for them
        after.cancel()
      raise
  out = dict(wall_s=round(time.time() - t0, 2), programs_asked=[n for n, _ in jobs],
             **ct.totals(), programs_timeline=when)
  if after is not None:
    out["later"] = after
  return out


def _lower_and_submit(jobs: Jobs, pool, t0: float, when: dict[str, dict[str, float]],
                      pending: list, wrap: Callable[[], Any] = contextlib.nullcontext,
                      cancelled: threading.Event | None = None) -> None:
  """Traces and lowers each of ``jobs`` on this thread, one at a time, and hands each to
  ``pool`` to compile as soon as it is lowered, appending the compile's future to ``pending``
  (those already submitted stay there if a later lowering raises). Stamps ``when[name]`` with
  ``lowered_s`` and ``compiled_s``, seconds from ``t0``. Each compile runs inside ``wrap()``
  (the background's `CompileTimes.only_here`); once ``cancelled`` is set, no further job
  lowers (RuntimeError)."""
  def compile_one(name, lowered):
    with wrap():
      lowered.compile()
    when[name]["compiled_s"] = round(time.time() - t0, 2)

  for name, lower in jobs:
    if cancelled is not None and cancelled.is_set():
      raise RuntimeError(f"precompile: cancelled before lowering {name}")
    lowered = lower()
    when[name] = dict(lowered_s=round(time.time() - t0, 2))
    pending.append(pool.submit(compile_one, name, lowered))


class _Later:
  """`precompile`'s ``later`` programs: lowered one by one on a thread of their own, each
  compiled in a pool as soon as it is lowered, while the caller goes on. Their compile events
  are theirs alone (`CompileTimes.only_here`), not those of the phase the caller is timing.

  The threads are no daemons: a process that exits while XLA compiles on a daemon thread
  aborts (SIGABRT, not its own exit status). An exit waits for the compiles under way instead;
  `cancel` (a run that ends before its first eval) lowers no more programs."""

  def __init__(self, jobs: Jobs, t0: float):
    self._names, self._t0 = [n for n, _ in jobs], t0
    self._ct = compile_cache.CompileTimes()
    self._when: dict[str, dict[str, float]] = {}  # as precompile's programs_timeline
    self._cancelled = threading.Event()
    self._error: BaseException | None = None
    self._done_s = 0.0
    self._record: dict[str, Any] | None = None
    self._thread = threading.Thread(target=self._run, args=(list(jobs),),
                                    name="precompile-later")
    self._thread.start()

  def _run(self, jobs):
    from concurrent.futures import ThreadPoolExecutor
    pool = ThreadPoolExecutor(max_workers=len(jobs))
    pending: list = []
    try:
      with self._ct.only_here():
        _lower_and_submit(jobs, pool, self._t0, self._when, pending, self._ct.only_here,
                          self._cancelled)
    except BaseException as e:  # re-raised by wait
      self._error = e
    pool.shutdown()  # the compiles under way end either way
    for f in pending:
      self._error = self._error or f.exception()
    self._done_s = round(time.time() - self._t0, 2)

  def cancel(self):
    """Lowers no more of the programs (those lowering or compiling now finish)."""
    self._cancelled.set()

  def wait(self) -> dict[str, Any]:
    """Blocks until every program is compiled, re-raising what failed in a lowering or a
    compile -> what they cost: the programs asked, their compile events, their
    ``programs_timeline`` and ``done_s`` (the last compile's end), both in seconds from
    `precompile`'s start, and ``waited_s``: how long the first call blocked."""
    if self._record is None:
      t = time.time()
      self._thread.join()
      if self._error is not None:
        raise self._error
      self._record = dict(programs_asked=self._names, **self._ct.totals(),
                          programs_timeline=self._when, done_s=self._done_s,
                          waited_s=round(time.time() - t, 2))
    return self._record


def _startup_jobs(cfg, env, agent, ts, env_state, buffer_state, fill_prior: bool,
                  sampled: bool) -> Jobs:
  """What a lesson's first calls compile, in the order they lower: the train step (which also
  fills the replay: `SAC.train_step`; ``fill_prior``: with ``sac.fill_with``'s policy) and the
  evaluations of ``final_eval_episodes`` and ``eval_episodes`` (named ``eval_...``).
  `precompile` lowers them one at a time on one thread and starts each compile as soon as its
  program is lowered, so the wall time is the latest (lowering end + compile) of any: the
  longest compiles lower first. On a GPU that is the train step's (a whole env step and the
  SGD steps; an H200's programs_timeline in
  results/time_to_success_room_l1_gpu_s33_scaling.json: 28-30 s), then the evals' (17-21 s).
  The fill had a program of its own until the train step took it over: another whole env
  step, 25-26 s of compile there, and on a 2-core CPU 14 s of the precompile's 37 s."""
  n_call = int(cfg.train.steps_per_call)
  states = (ts, env_state, buffer_state)

  def evals(episodes, batch, also=()):
    return lambda: lower_evaluate(env, key=jax.random.PRNGKey(0), episodes=episodes,
                                  batch=batch or None, also=also,
                                  **_eval_args(agent, ts, sampled))
  jobs = [("train", lambda: agent.lower_train_steps(*states, n_call, fill_prior))]
  batch = eval_batch_of(cfg)
  sizes = {int(cfg.train.eval_episodes), int(cfg.train.final_eval_episodes)}
  if batch:  # both sizes run batches of one shape: one program
    jobs.append((f"eval_batch_{batch}", evals(batch, batch, tuple(sorted(sizes)))))
  for n in ([] if batch else sorted(sizes, reverse=True)):  # the larger batch compiles longer
    jobs.append((f"eval_{n}", evals(n, 0)))
  return jobs


def _fill_prior(cfg, restored: bool) -> bool:
  """What the train step's replay fill acts with (`SAC.train_step`'s static ``fill_prior``):
  True, ``sac.fill_with`` (uniform random actions, or a heuristic pusher), for a fresh run (a
  resumed one's saved replay may still be part-filled); False, the policy's, for a warm start
  (unless ``sac.fill_with`` names a pusher) or a resume that did not save its replay
  (``restored``). The precompile and the loop both ask here: a static argument that differs
  between them is a second compile of the train step at its first call."""
  pusher_fill = cfg.sac.get("fill_with", "uniform") != "uniform"
  return not ((cfg.init_from and not pusher_fill) or restored)


def _precompile_fresh(cfg, env, agent, key, lesson, sampled) -> dict[str, Any]:
  """A fresh run's precompile (`precompile`), started before its state exists: the programs of
  `SAC.init` and of the first lesson's first calls, lowered on the state's shapes
  (`SAC.abstract_state`), all compile side by side. (Compiled after `init`, as a resumed run's
  are, the two init programs would compile one after the other first: seconds on a GPU.)
  With ``train.precompile_evals_later`` the evaluations' programs, not needed before the first
  eval, lower and compile in the background while training starts (`precompile`'s ``later``).
  -> {"pc": what `precompile` did, "state": the shapes lowered on}."""
  state = agent.abstract_state(key)
  jobs = _startup_jobs(cfg, env, agent, *state, _fill_prior(cfg, restored=False), sampled)
  later = []
  if cfg.train.get("precompile_evals_later", False):
    later = [j for j in jobs if j[0].startswith("eval")]
    jobs = [j for j in jobs if not j[0].startswith("eval")]
  jobs += agent.lower_init(key)
  print(f"[compile] lesson {lesson}: compiling {', '.join(n for n, _ in jobs)} side by side "
        "(train.precompile)" + (f", then {', '.join(n for n, _ in later)} in the background "
                                "(train.precompile_evals_later)" if later else "") + " ...",
        flush=True)
  pc = precompile(jobs, later)
  _say_compiled(lesson, pc)
  return dict(pc=pc, state=state)


def _say_compiled(lesson, pc):
  print(f"[compile] lesson {lesson}: done in {pc['wall_s']:.0f} s"
        f" ({pc['backend_compile_s']:.0f} s of XLA compiles side by side"
        + (f", {pc['cache_loads']} loaded from the cache" if pc["cache_loads"] else "")
        + ")", flush=True)


def _shapes(tree):
  """Each leaf's shape, dtype, weak type and sharding: what picks a jitted function's program."""
  return [(x.shape, x.dtype, getattr(jax.typeof(x), "weak_type", False), x.sharding)
          for x in jax.tree.leaves(tree)]


def train(cfg: ml_collections.ConfigDict, workdir: str, resume: bool = False,
          command: str | None = None, overwrite: bool = False) -> dict[str, Any]:
  """Trains ``cfg`` in ``workdir``; returns the final evaluation record.

  Raises `RunError` (the workdir or the resume refused, before anything is built),
  `Interrupted` (a signal stopped the run, after checkpointing it), ``config.ConfigError`` (a
  value out of range) and ``checkpoint.CheckpointError`` (no checkpoint of a resume restores,
  or a checkpoint or policy write failed: raised at the next save or at the end).
  """
  C.validate(cfg, num_devices=jax.device_count())
  found = _prepare_workdir(workdir, resume, overwrite)
  if found:
    _check_resume_config(os.path.join(workdir, "config.json"), cfg)
  # orbax's and asyncio's logs go to train.log, not the terminal
  # build_ct: what building the envs and the state compiles (_train ends it after the build;
  # the with ends it on any error before)
  # on_exit: what ends with the run, however it ends (a background precompile's cancel)
  with ckpt.quiet_orbax(os.path.join(workdir, "train.log")), _StopRequest() as stop, \
      compile_cache.CompileTimes() as build_ct, contextlib.ExitStack() as on_exit:
    return _train(cfg, workdir, found, command, stop, build_ct, on_exit)


def _train(cfg, workdir, resume, command, stop, build_ct, on_exit):
  t_start = t_build0 = time.time()  # (t_start goes back by a resumed run's earlier wall time)
  ckpt_dir = os.path.join(workdir, "checkpoints")
  cfg_path = os.path.join(workdir, "config.json")
  with open(cfg_path, "w", encoding="utf-8") as f:
    f.write(cfg.to_json_best_effort(indent=2))
  lessons = tuple(cfg.curriculum.lessons) or (cfg.env.lesson,)
  budgets = tuple(cfg.curriculum.budget_s) or tuple(
      cfg.train.max_wall_time_s / len(lessons) for _ in lessons)
  # the build's parts (seconds): the accelerator's start (jax's first array), the envs and the
  # learner, the state's init (with the trace of its shapes for the precompile), the state's
  # restore, warm start, affordance net and placement on the mesh, and the logs and provenance
  parts, t_part = {}, time.time()

  def part(name):
    nonlocal t_part
    parts[name] = round(time.time() - t_part, 2)
    t_part = time.time()
  key = jax.block_until_ready(jax.random.PRNGKey(cfg.seed))
  part("backend_s")
  block = 0  # the block of generated maps trained on (map_block_at)
  env, tenv, agent = build(cfg, lessons[0])
  part("envs_s")
  sampled = bool(cfg.train.eval_sample)  # evaluations act on sampled actions
  eval_batch = eval_batch_of(cfg)  # episodes per rollout call (0: all)
  early = None  # a fresh run's precompile, before its state exists (`_precompile_fresh`)
  later = None  # its programs compiling in the background (train.precompile_evals_later)
  if cfg.train.get("precompile", True) and not resume:
    with build_ct.paused():
      early = _precompile_fresh(cfg, env, agent, key, lessons[0], sampled)
    t_part += early["pc"]["wall_s"]  # its own phase
    later = early["pc"].pop("later", None)
    if later is not None:
      on_exit.callback(later.cancel)
  ts, env_state, buffer_state = agent.init(key)
  jax.block_until_ready((ts, env_state, buffer_state))
  part("init_s")
  lesson_idx, restored_from, need_fill, train_time0, lesson_wall0 = 0, None, True, 0.0, 0.0
  if resume:
    # a checkpoint's replay has the layout of the device count that wrote it (its marker says)
    target = lambda meta: _payload(ts, env_state, agent.replay_shapes(
        int(meta.get("devices", agent.num_devices))), cfg)
    got = ckpt.restore_latest(ckpt_dir, target)
    if got is not None:
      step, payload = got
      meta = ckpt.read_meta(ckpt_dir, step)
      lesson_idx = int(meta.get("lesson_idx", 0))
      # wall time, train time and the lesson's use of its budget accumulate over the
      # processes of one run
      t_start -= float(meta.get("wall_time_s", 0.0))
      train_time0 = float(meta.get("train_time_s", 0.0))
      lesson_wall0 = float(meta.get("lesson_wall_s", 0.0))
      block = map_block_at(cfg, int(meta.get("env_steps", 0)))
      if lesson_idx != 0 or block != 0:
        env, tenv, agent = build(cfg, lessons[lesson_idx], block)
      ts = jax.tree.map(jnp.asarray, payload["ts"])
      if "buffer" in payload:
        env_state = jax.tree.map(jnp.asarray, payload["env"])
        buffer_state = payload["buffer"]
        if buffer_state.data.shape[0] != agent.num_devices:
          print(f"[resume] replay of {buffer_state.data.shape[0]} device(s) re-split over "
                f"{agent.num_devices}", flush=True)
          buffer_state = relayout_replay(buffer_state, agent.num_devices)
        buffer_state = jax.tree.map(jnp.asarray, buffer_state)
        need_fill = False
      else:  # fresh env starts from the saved key; the buffer refills with the current policy
        env_state = agent.reset_envs(jax.random.fold_in(ts.key, 1))
      restored_from = int(meta.get("env_steps", ts.env_steps))
      print(f"[resume] resumed from env step {restored_from:,} (lesson {lessons[lesson_idx]}, "
            f"{int(ts.grad_steps):,} grad steps, {float(meta.get('wall_time_s', 0.0)):.0f} s of "
            f"wall time) of {ckpt.step_dir(ckpt_dir, step)}"
            + ("" if not need_fill else "; the replay buffer was not saved: refilling it"),
            flush=True)
  elif cfg.init_from:
    params, _ = load_policy_dir(_resolve(cfg.init_from), agent)
    ts = _warm_start(ts, params, cfg)
  if agent.aux is not None and restored_from is None:
    ts = _prepare_affordance(cfg, lessons, agent, ts, workdir, jax.random.fold_in(key, 0xAF))
  ts, env_state, buffer_state = agent.shard(ts, env_state, buffer_state)
  jax.block_until_ready((ts, env_state, buffer_state))
  part("state_s")
  log = _Logger(workdir, upto=restored_from)
  prov = provenance.provenance(command)
  # every evaluation of the run, those of the processes before a resume included
  history: list[dict[str, Any]] = list(log.kept)
  blocks = [map_block(cfg.env.maps, block)] if cfg.env.get("maps", "") else []
  refreshes: list[dict[str, Any]] = []  # each move on to fresh maps: when, and what it cost
  train_time = train_time0
  compile_s = None
  # start-up, per phase (seconds; each first call includes its compile): building the envs and
  # the learner until the loop starts, the replay fill, the first train call, the first eval
  # (a fresh run's precompile ran inside the build: its wall time is its own phase's; a wait
  # for its background programs is the time of the phase it holds up, in the record's
  # waited_s, not a phase of its own)
  part("logs_s")
  startup: dict[str, Any] = dict(build_s=time.time() - t_build0
                                 - (early["pc"]["wall_s"] if early else 0.0), build_parts=parts)
  build_ct.__exit__()
  # per phase: jax's compile events inside it (tracing, lowering, XLA or a cache load)
  startup["compile"] = dict(build=build_ct.totals())
  precompiled: dict[int, dict[str, Any]] = {}  # lesson -> what its precompile did
  if early:
    startup["precompile_s"], startup["compile"]["precompile"] = early["pc"]["wall_s"], early["pc"]
    # the programs were lowered on the state's shapes: they are the first calls' if the state
    # the loop starts from (after a warm start or the affordance net's training) still has them
    if _shapes(early["state"]) == _shapes((ts, env_state, buffer_state)):
      precompiled[lessons[0]] = early["pc"]
    else:
      print("[compile] the training state's shapes changed after the precompile: "
            "compiling the lesson's programs again", flush=True)
  eval_key = jax.random.PRNGKey(10_000 + cfg.seed)
  final_key = jax.random.PRNGKey(20_000 + cfg.seed)  # the final eval's (and confirmations')
  final_ev = None
  stopped_by = None
  last_save = t_lesson = time.time()

  prefetch, every = MapPrefetch(), map_stream_every(cfg)
  # this process's wall time outside the train calls: evaluations (and confirmations), saves
  spent = dict(eval_s=0.0, checkpoint_s=0.0)

  def ahead():  # the next block's envs are built in the background while this block trains
    if every and (block + 1) * every < cfg.train.num_timesteps:
      prefetch.start(cfg, lessons[lesson_idx], block + 1, tenv.unwrapped.sizes)

  def wait_later():  # the background's programs, before the first eval or another compile
    nonlocal later
    if later is not None:
      startup["compile"]["precompile_later"] = later.wait()
      later = None

  def timed_eval(phase, key, episodes):  # an evaluation of the current policy, timed
    t_ev = time.time()
    wait_later()
    with compile_cache.CompileTimes() as ct:
      r = _evaluate(env, agent, ts, key, episodes, sampled, batch=eval_batch)
    startup.setdefault(f"first_{phase}_s", time.time() - t_ev)  # the first of each kind
    startup["compile"].setdefault(f"first_{phase}", ct.totals())
    spent["eval_s"] += time.time() - t_ev
    return r

  # checkpoints and policies are written on a background thread (`ckpt.Writer`) from host
  # copies taken here: training goes on while orbax writes (0.6-0.9 s a save on a GPU host in
  # results/time_to_success_room_l1_gpu_s33_scaling.json, counted in the time to success)
  # (one process only: orbax's save waits for every process of a multi-host run, in step)
  writer = ckpt.Writer() if jax.process_count() == 1 else None
  if writer is not None:
    on_exit.callback(writer.close)

  saved = {}  # the step of the last checkpoint submitted, and whether its policy was

  def save(policy=False, in_line=False):
    """The current step's checkpoint (and policy), written in the background unless
    ``in_line``. A step already saved is not written again (a stop right after an eval would
    delete its complete checkpoint to rewrite the same one)."""
    nonlocal last_save
    t_save = time.time()
    step = _ckpt_step(ts, lesson_idx)
    w = None if in_line else writer
    if saved.get("step") != step:
      _save(ckpt_dir, ts, env_state, buffer_state, cfg, lesson_idx, prov,
            (time.time() - t_start, train_time, time.time() - t_lesson), w)
      saved.update(step=step, policy=False)
    if policy and not saved["policy"]:
      _save_policy(workdir, ts, cfg, lessons[lesson_idx], prov, env, w)
      saved["policy"] = True
    last_save = time.time()
    spent["checkpoint_s"] += last_save - t_save
    return ckpt.step_dir(ckpt_dir, step)

  while lesson_idx < len(lessons):
    lesson = lessons[lesson_idx]
    t_lesson, lesson_wall0 = time.time() - lesson_wall0, 0.0
    n_call = int(cfg.train.steps_per_call)
    per_call = n_call * cfg.sac.num_envs
    fill_prior = _fill_prior(cfg, restored=restored_from is not None and need_fill)
    if cfg.train.get("precompile", True) and lesson not in precompiled:
      # the early precompile's background ends first (the state's shapes changed after it):
      # two precompiles do not compile at once
      wait_later()
      # every program of the lesson's first calls compiles now, side by side (`precompile`)
      jobs = _startup_jobs(cfg, env, agent, ts, env_state, buffer_state, fill_prior, sampled)
      print(f"[compile] lesson {lesson}: compiling {', '.join(n for n, _ in jobs)} side by side "
            "(train.precompile) ...", flush=True)
      pc = precompiled[lesson] = precompile(jobs)
      if early and lesson == lessons[0]:  # the early one's programs were not the loop's
        startup["precompile_s"] += pc["wall_s"]
        startup["compile"]["precompile_again"] = pc
      startup.setdefault("precompile_s", pc["wall_s"])
      startup["compile"].setdefault("precompile", pc)
      _say_compiled(lesson, pc)
    next_eval = (int(ts.env_steps) // cfg.train.eval_every + 1) * cfg.train.eval_every
    gate = float(cfg.train.get("eval_gate", 0.0))
    since_eval = np.zeros(2)  # training episodes ended since the last eval due: [successes, all]
    bar = _Progress(cfg, int(ts.env_steps), budgets[lesson_idx], t_lesson)
    say = bar.write
    ahead()
    stopped_by = "num_timesteps"
    while int(ts.env_steps) < cfg.train.num_timesteps:
      if stop.signum is not None:  # after the last completed call (or eval, or refill)
        # the writes under way end first; the stop's own checkpoint is written in line, so it
        # is complete before the run says it stopped, even if an earlier write failed
        failed = None
        if writer is not None:
          try:
            writer.wait()
          except ckpt.CheckpointError as e:
            failed = e
            saved.clear()  # what failed may be this step's: write it again
        path = save(policy=True, in_line=True)
        if failed is not None:
          print(f"[checkpoint] {failed}", file=sys.stderr, flush=True)
        bar.close()
        log.close()
        raise Interrupted(stop.signum, int(ts.env_steps), lesson, path)
      t0 = time.time()
      with (compile_cache.CompileTimes() if compile_s is None else contextlib.nullcontext()) as ct:
        ts, env_state, buffer_state, m = agent.train_steps(ts, env_state, buffer_state, n_call,
                                                           fill_prior)
        m = jax.device_get(m)
      dt = time.time() - t0
      now = map_block_at(cfg, int(ts.env_steps))
      if now != block and int(ts.env_steps) < cfg.train.num_timesteps:  # fresh maps, starts
        block = now
        t_maps = time.time()
        env, tenv, agent, kept = refresh_maps(cfg, lesson, block, env, tenv, agent, prefetch)
        env_state = agent.reset_envs(jax.random.fold_in(ts.key, 7919 + block))
        blocks.append(map_block(cfg.env.maps, block))
        refreshes.append(dict(env_steps=int(ts.env_steps), maps=blocks[-1], kept_compiled=kept,
                              seconds=round(time.time() - t_maps, 2)))
        say(f"[maps] env step {int(ts.env_steps):,}: fresh maps {blocks[-1]} in "
            f"{time.time() - t_maps:.1f} s ("
            + ("same array sizes: the compiled steps are kept)" if kept else
               "larger arrays than the last batch's: the steps compile again)"))
        ahead()
      if compile_s is None:
        compile_s = startup["first_train_call_s"] = dt
        startup["compile"]["first_train_call"] = ct.totals()
      train_time += dt
      steps = int(ts.env_steps)
      eps = max(float(m["episodes"]), 1.0)
      train_m = {k: float(v) for k, v in m.items() if not k.endswith("_sum")}
      if not train_m.pop("learned_steps", 1):  # a call that only filled the replay: no losses
        train_m = {k: v for k, v in train_m.items()
                   if k in ("episodes", "nonfinite") or k.startswith("reward/")}
      train_m.update(sps=per_call / dt, episode_return=float(m["episode_return_sum"]) / eps,
                     episode_success=float(m["episode_success_sum"]) / eps,
                     episode_length=float(m["episode_length_sum"]) / eps)
      log.scalars("train", train_m, steps)
      ended = float(m["episodes"]) > 0
      log.train_row(dict(
          lesson=lesson, env_steps=steps, wall_time_s=round(time.time() - t_start, 2),
          train_time_s=round(train_time, 2), sps=round(train_m["sps"]), episodes=int(m["episodes"]),
          **{k: round(train_m[k], 4) if ended else None
             for k in ("episode_success", "episode_return")},
          **{k: float(f"{train_m[k]:.5g}") for k in ("critic_loss", "actor_loss", "alpha")
             if k in train_m}, nonfinite=int(m.get("nonfinite", 0))))
      bar.update(steps, per_call / dt, train_m["episode_success"], lesson)
      out_of_time = time.time() - t_lesson > budgets[lesson_idx]
      since_eval += (float(m["episode_success_sum"]), float(m["episodes"]))
      last = out_of_time or steps >= cfg.train.num_timesteps
      due = steps >= next_eval or last
      skip = due and not last and _gated(gate, since_eval)
      train_success = since_eval[0] / since_eval[1] if since_eval[1] else None
      if due:
        next_eval += cfg.train.eval_every
        since_eval[:] = 0  # the gate looks at one eval_every of training episodes
      if due and not skip:
        ev = timed_eval("eval", eval_key, cfg.train.eval_episodes)
        row = _eval_row(lesson, ts, ev, t_start, train_time, confirm=0)
        row["train_success"] = train_success
        history.append(row)
        log.eval_row(row)
        log.scalars("eval", {k: row[k] for k in ("success", "return", "length")}, steps)
        save(policy=True)
        say(f"[eval] lesson {lesson} env_steps {steps:,} success {ev['success']:.3f} "
            f"return {ev['return']:.1f} length {ev['length']:.0f} sps {per_call / dt:,.0f} "
            f"wall {row['wall_time_s']:.0f}s {bar.eta(steps, time.time())}")
        goal = cfg.curriculum.advance_at if len(lessons) > 1 else cfg.train.target_success
        stop_here = ev["success"] >= goal and (cfg.train.stop_at_target or len(lessons) > 1)
        if stop_here and cfg.train.confirm_at_target:
          fin = timed_eval("confirm", final_key, cfg.train.final_eval_episodes)
          row = _eval_row(lesson, ts, fin, t_start, train_time, confirm=1)
          history.append(row)
          log.eval_row(row)
          stop_here = fin["success"] >= goal
          say(f"[confirm] lesson {lesson} success {fin['success']:.3f} over {fin['episodes']} "
              f"episodes: {'target confirmed' if stop_here else 'below the target, training on'}")
          if stop_here and lesson_idx == len(lessons) - 1:
            final_ev = fin  # the final eval: same episodes, same parameters
        if stop_here:
          stopped_by = "target"
          break
        if out_of_time:
          stopped_by = "wall_time"
          say(_budget_note(cfg, lesson, steps, budgets[lesson_idx], len(lessons),
                           last=lesson_idx == len(lessons) - 1))
          break
      elif cfg.checkpoint.every_s and time.time() - last_save >= cfg.checkpoint.every_s:
        save()
    bar.close()
    lesson_idx += 1
    if lesson_idx < len(lessons):
      env, tenv, agent = build(cfg, lessons[lesson_idx], block)
      env_state = agent.reset_envs(jax.random.fold_in(ts.key, lesson_idx))
      t_lesson = time.time()
      save()
  t_ev = time.time()
  wait_later()  # a run that ends before its first eval
  ev = final_ev if final_ev is not None else _evaluate(
      env, agent, ts, final_key, cfg.train.final_eval_episodes, sampled, batch=eval_batch)
  spent["eval_s"] += time.time() - t_ev
  if writer is not None:  # every checkpoint and policy written (a failed write raises here)
    t_wait = time.time()
    writer.wait()
    spent["checkpoint_s"] += time.time() - t_wait
  wall = time.time() - t_start
  final = dict(
      name=cfg.name, **ev, env_steps=int(ts.env_steps), grad_steps=int(ts.grad_steps),
      wall_time_s=wall, train_time_s=train_time, compile_s=compile_s, startup=startup,
      **{k: round(v, 2) for k, v in spent.items()},
      first_success_at_target=_first_success(history, cfg, lessons[-1]),
      lesson=lessons[-1], seeds=[int(cfg.seed)], resumed_from_step=restored_from,
      stopped_by=stopped_by, config=json.loads(cfg.to_json_best_effort()), **prov)
  if blocks:  # the batches of maps trained on, in order (this process's)
    final["maps_trained_on"] = blocks
    final["map_refreshes"] = refreshes
  provenance.write_json(os.path.join(workdir, "eval.json"), final)
  _save_policy(workdir, ts, cfg, lessons[-1], prov, env)
  if cfg.train.publish:
    publish(workdir, final)
  log.close()
  return final


def _prepare_affordance(cfg, lessons, agent, ts, workdir, key):
  """f_psi before SAC starts: loaded from ``affordance.init_from``, or harvested and pre-trained
  here (saved to WORKDIR/affordance/, metrics in WORKDIR/affordance.json). The harvest runs in
  the training env of lesson ``affordance.harvest.lesson`` (0: the curriculum's last lesson, whose
  corridor has the bends that the net must learn), training starts included."""
  from relay_mjx.training import harvest as H
  aff, ac = agent.aux, cfg.affordance
  if ac.init_from:
    params, _ = H.load_net(_resolve(ac.init_from), ts.aux_params)
    print(f"[affordance] loaded the pre-trained net of {ac.init_from}", flush=True)
  else:
    t0 = time.time()
    lesson = int(ac.harvest.lesson) or lessons[-1]
    env = make_env(cfg.env_kind, config=lesson_config(cfg.env_kind, cfg.env, lesson))
    data, counts = H.harvest(env, aff, ac, jax.random.fold_in(key, 1), resolve=_resolve,
                             log=functools.partial(print, flush=True))
    t_harvest = time.time() - t0
    params, rep = H.pretrain(aff, jax.device_get(ts.aux_params), data, ac,
                             jax.random.fold_in(key, 2), log=functools.partial(print, flush=True))
    rep.update(name=cfg.name, harvest=counts, harvest_s=t_harvest, harvest_lesson=lesson,
               horizon=int(ac.horizon),
               margin=float(ac.margin), config=json.loads(cfg.to_json_best_effort()),
               **provenance.provenance())
    H.save_net(os.path.join(workdir, "affordance"), params, dict(name=cfg.name))
    provenance.write_json(os.path.join(workdir, "affordance.json"), rep)
  params = jax.tree.map(jnp.asarray, params)
  opt = aff.optimizer.init(params) if aff.trainable else {}
  return ts.replace(aux_params=params, aux_optimizer_state=opt)


def _gated(gate: float, since_eval) -> bool:
  """Whether ``train.eval_gate`` skips the eval now due: the training episodes that ended in the
  last ``eval_every`` env steps (``[successes, episodes]``) succeeded less often than ``gate``
  (none ended: skip)."""
  return gate > 0 and (since_eval[1] == 0 or since_eval[0] < gate * since_eval[1])


def _eval_row(lesson, ts, ev, t_start, train_time, confirm):
  return dict(lesson=lesson, env_steps=int(ts.env_steps), grad_steps=int(ts.grad_steps),
              wall_time_s=time.time() - t_start, train_time_s=train_time,
              success_ci95_low=ev["success_ci95"][0], success_ci95_high=ev["success_ci95"][1],
              confirm=confirm, **ev)


def _first_success(history, cfg, last_lesson):
  """The run's first (confirmed) success at ``train.target_success``: in its last lesson, over
  every process of the run (``history`` holds the evaluations of those before a resume)."""
  return _first_at_target([r for r in history if r["lesson"] == last_lesson],
                          cfg.train.target_success, bool(cfg.train.confirm_at_target))


def _first_at_target(history, target, confirmed):
  """The first eval at ``target`` (with ``confirmed``: the first confirmation at it). The
  caller passes the last lesson's evaluations: an earlier lesson's confirmation at the
  curriculum's ``advance_at`` is not the run's success."""
  for row in history:
    if row["success"] >= target and (row["confirm"] or not confirmed):
      return dict(env_steps=row["env_steps"], wall_time_s=row["wall_time_s"],
                  episodes=row["episodes"])
  return None


def _resolve(path: str) -> str:
  return path if os.path.isabs(path) or os.path.exists(path) else os.path.join(REPO, path)


def _payload(ts, env_state, buffer_state, cfg):
  p = {"ts": ts}
  if cfg.checkpoint.save_replay:
    p.update(env=env_state, buffer=buffer_state)
  return p


def _ckpt_step(ts, lesson_idx: int) -> int:
  """A checkpoint's step number: its env step and lesson (one lesson's end and the next's start
  share an env step)."""
  return int(ts.env_steps) * 10 + lesson_idx


def _write(writer, what: str, write: Callable[[Any], Any], payload) -> None:
  """``write(payload)`` now, or with ``writer`` (`ckpt.Writer`) in the background from a host
  copy of ``payload``, taken once the writer has room (at most ``writer.max_pending`` copies
  wait); ``what`` names the write in its error."""
  if writer is None:
    write(payload)
    return
  writer.room()
  writer.submit(what, write, ckpt.host_copy(payload))


def _save(ckpt_dir, ts, env_state, buffer_state, cfg, lesson_idx, prov, times, writer=None):
  """Checkpoints the current step (in the background with ``writer``: `_write`); ``times``:
  (run wall time, train time, lesson wall time)."""
  step = _ckpt_step(ts, lesson_idx)
  meta = dict(env_steps=int(ts.env_steps), grad_steps=int(ts.grad_steps), lesson_idx=lesson_idx,
              wall_time_s=times[0], train_time_s=times[1], lesson_wall_s=times[2],
              devices=buffer_state.data.shape[0], commit=prov["commit"], name=cfg.name)
  _write(writer, f"checkpoint {ckpt.step_dir(ckpt_dir, step)}",
         lambda p: ckpt.save(ckpt_dir, step, p, meta, cfg.checkpoint.keep),
         _payload(ts, env_state, buffer_state, cfg))


def _save_policy(workdir, ts, cfg, lesson, prov, env=None, writer=None):
  """Writes the policy of ``ts`` to WORKDIR/policy (in the background with ``writer``)."""
  meta = dict(name=cfg.name, env_kind=cfg.env_kind, lesson=lesson, env_steps=int(ts.env_steps),
              commit=prov["commit"], config=json.loads(cfg.to_json_best_effort()))
  if env is not None:  # what `load_policy` needs to rebuild the networks without an env
    meta.update(obs_size=int(env.observation_size), action_size=int(env.action_size),
                obs_layout={k: [s.start, s.stop] for k, s in env.obs_layout.items()})
  path = os.path.join(workdir, "policy")
  _write(writer, f"the policy {path}", lambda p: ckpt.save_policy(path, p, meta),
         policy_payload(ts))


def _fmt_s(s: float) -> str:
  s = max(int(s), 0)
  return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


class _Progress:
  """The progress bar (or, with ``train.progress_bar`` off, plain printed lines).

  Its ETA is the sooner of the end of ``train.num_timesteps`` at the rate measured since the
  first (compiling) call and the end of the lesson's wall-time budget, saying which it is.
  """

  def __init__(self, cfg, start: int, budget_s: float, t_lesson: float):
    self.total, self.budget_s, self.t_lesson = int(cfg.train.num_timesteps), budget_s, t_lesson
    self._rate_from = None  # (steps, time) after the first call
    self.bar = None
    if cfg.train.progress_bar:
      from tqdm.auto import tqdm
      self.bar = tqdm(total=self.total, initial=min(start, self.total), unit="step",
                      unit_scale=True, dynamic_ncols=True, desc=cfg.name,
                      bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} "
                                 "[{elapsed}{postfix}]")

  def eta(self, steps: int, now: float) -> str:
    if self._rate_from is None or now <= self._rate_from[1] or steps <= self._rate_from[0]:
      return "eta ?"
    rate = (steps - self._rate_from[0]) / (now - self._rate_from[1])
    to_end = max(self.total - steps, 0) / rate
    left = self.budget_s - (now - self.t_lesson)
    if left < to_end:
      return f"eta {_fmt_s(left)} (wall budget, near {steps + rate * max(left, 0):,.0f} steps)"
    return f"eta {_fmt_s(to_end)}"

  def update(self, steps: int, sps: float, success: float, lesson: int):
    now = time.time()
    if self._rate_from is None:
      self._rate_from = (steps, now)
    if self.bar is not None:
      self.bar.update(min(steps, self.total) - self.bar.n)  # the last call may overshoot
      self.bar.set_postfix_str(f"{self.eta(steps, now)}, {sps:,.0f} sps, succ {success:.2f}, "
                               f"lesson {lesson}")

  def write(self, text: str):
    if self.bar is not None:
      self.bar.write(text)
    else:
      print(text, flush=True)

  def close(self):
    if self.bar is not None:
      self.bar.close()
      self.bar = None


def _budget_note(cfg, lesson, steps, budget_s, n_lessons, last: bool = True) -> str:
  """What a lesson out of wall time says. Only the last lesson can be trained on by a resume:
  an earlier one moves on to the next lesson at once, which its checkpoint records."""
  key = "curriculum.budget_s" if tuple(cfg.curriculum.budget_s) else "train.max_wall_time_s"
  share = f" ({key} / {n_lessons} lessons)" if n_lessons > 1 and key.startswith("train") else ""
  head = (f"[budget] lesson {lesson}: its wall-time budget of {budget_s:.0f} s{share} is spent, "
          f"at env step {steps:,} of {int(cfg.train.num_timesteps):,}")
  if not last:
    return (f"{head}; moving on to the next lesson (a lesson is not revisited: for more time "
            f"in this one, start the run over with a larger {key})")
  if key.startswith("curriculum"):
    return (f"{head}; to train on, add --resume --set {key}=(...,SECONDS) (this lesson's "
            "entry, the last, more than now)")
  return f"{head}; to train on, add --resume --set {key}=SECONDS (more than now)"


class _StopRequest:
  """SIGINT / SIGTERM while training: the first asks the loop to checkpoint the current step and
  stop; a second exits at once. Handlers are installed in the main thread only (elsewhere a
  signal does what it did before)."""

  SIGNALS = (signal.SIGINT, signal.SIGTERM)

  def __init__(self):
    self.signum = None
    self._old = {}

  def __enter__(self):
    if threading.current_thread() is threading.main_thread():
      self._old = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
    return self

  def __exit__(self, *exc):
    for s, h in self._old.items():
      signal.signal(s, h)
    self._old = {}

  def _handle(self, signum, frame):
    name = signal.Signals(signum).name
    if self.signum is not None:
      sys.stderr.write(f"\n{name} again: exiting now, without a checkpoint\n")
      sys.stderr.flush()
      os._exit(128 + signum)
    self.signum = signum
    sys.stderr.write(f"\n{name}: checkpointing the current step, then stopping (press Ctrl-C "
                     "again to quit at once)\n")
    sys.stderr.flush()


def _run_files(workdir: str) -> list[str]:
  return sorted(n for n in os.listdir(workdir) if n in RUN_FILES or n.startswith(TB_PREFIX))


def _remove(workdir: str, names) -> None:
  for n in names:
    p = os.path.join(workdir, n)
    if os.path.isdir(p) and not os.path.islink(p):
      shutil.rmtree(p)
    else:
      os.remove(p)


def _prepare_workdir(workdir: str, resume: bool, overwrite: bool) -> bool:
  """Creates or checks ``workdir``; -> whether there is a checkpoint to resume from."""
  os.makedirs(workdir, exist_ok=True)
  present = sorted(os.listdir(workdir))
  if resume:
    if ckpt.complete_steps(os.path.join(workdir, "checkpoints")):
      return True
    stale = [n for n in _run_files(workdir) if n != "config.json"]
    _remove(workdir, stale)  # logs of an attempt that never checkpointed: not this run's
    print(f"[resume] no checkpoint under {os.path.join(workdir, 'checkpoints')}: starting fresh"
          + (f" (removed the earlier attempt's {', '.join(stale)})" if stale else ""), flush=True)
    return False
  if present and not overwrite:
    shown = ", ".join(present[:4]) + (", ..." if len(present) > 4 else "")
    raise RunError(f"{workdir} is not empty ({shown}): continue that run with --resume, start "
                   "it over with --overwrite (deletes its run files), or give another --workdir")
  if present:
    _remove(workdir, _run_files(workdir))
  return False


def _flat(d, prefix=""):
  out = {}
  for k, v in d.items():
    if isinstance(v, dict):
      out.update(_flat(v, f"{prefix}{k}."))
    else:
      out[prefix + k] = v
  return out


def _check_resume_config(cfg_path: str, cfg) -> None:
  """A resume may train longer (`RESUMABLE` keys); any other change names its keys."""
  if not os.path.exists(cfg_path):
    return
  with open(cfg_path, encoding="utf-8") as f:
    saved = _flat(json.load(f))
  now = _flat(json.loads(cfg.to_json_best_effort()))
  # options added to the code since the run was saved (env, sac, train, ...), at their
  # defaults, build what the run was built with: they are no change (the same rule as
  # evaluating an older policy)
  added = _flat(json.loads(C.train_config(cfg.name, cfg.env_kind, cfg.env.get("lesson"))
                           .to_json_best_effort()))
  missing = object()
  diff = [k for k in sorted(set(saved) | set(now))
          if k not in RESUMABLE and saved.get(k, missing) != now.get(k, missing)
          and not (k not in saved and k in added and now.get(k, missing) == added[k])]
  if diff:
    shown = "; ".join(f"{k}: saved {saved.get(k, '(none)')!r}, now {now.get(k, '(none)')!r}"
                      for k in diff[:5]) + ("; ..." if len(diff) > 5 else "")
    profile = {item.split("=", 1)[0] for item in C.cpu_profile_of(cfg)}
    hint = (" (the CPU profile sets some of these: resume with the run's --profile)"
            if profile & set(diff) else "")
    # a setting the profile gained or changed after the run was saved: the --set that restores
    # the run's (its saved value, or the default of an option added since)
    norm = lambda v: tuple(v) if isinstance(v, list) else v
    # a CPU-profile run: its saved settings are the profile's where no kind's profile or warm
    # start changes them (the learner's sizes, the steps per call, ...)
    kinds = {o.split("=", 1)[0] for items in C.CPU_PROFILE_BY_KIND.values() for o in items}
    cpu_run = all(norm(saved.get(k)) == C._parse_value(v) for k, v in
                  (o.split("=", 1) for o in C.CPU_PROFILE)
                  if k != "sac.hidden_sizes" and k not in kinds)
    off = {k: saved[k] if k in saved else added.get(k) for k in diff if k in profile}
    if off and cpu_run:  # (a run of another profile: its --profile, above)
      hint += " (the run predates " + ", ".join(off) + ": resume with " + " ".join(
          f"--set {k}={v}" for k, v in off.items()) + ")"
    raise RunError(f"--resume: the config differs from {cfg_path} in {len(diff)} key(s): {shown}. "
                   f"A resume may change only {', '.join(RESUMABLE)}; give the run's own --set "
                   f"values{hint}, or use a fresh --workdir")


def publish(workdir: str, final: dict[str, Any]) -> None:
  """Copies a finished run into results/: NAME.json, NAME_curve.{csv,png}, policies/NAME/."""
  name = final["name"]
  res = os.path.join(REPO, "results")
  provenance.write_json(os.path.join(res, f"{name}.json"), final)
  shutil.copyfile(os.path.join(workdir, "metrics.csv"), os.path.join(res, f"{name}_curve.csv"))
  dst = os.path.join(res, "policies", name)
  if os.path.exists(dst):
    shutil.rmtree(dst)
  shutil.copytree(os.path.join(workdir, "policy"), dst)
  aff = os.path.join(workdir, "affordance.json")
  if os.path.exists(aff):  # the pre-trained net's metrics (f_psi itself is in the policy)
    shutil.copyfile(aff, os.path.join(res, f"{name}_affordance.json"))
  try:
    from relay_mjx.render import plot_curve
    plot_curve(os.path.join(res, f"{name}_curve.csv"), os.path.join(res, f"{name}_curve.png"),
               title=name)
  except ImportError:
    pass
