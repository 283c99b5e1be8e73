"""Checkpoints with orbax: the whole training state, atomically, the last N kept.

Layout of a run's ``checkpoints/`` folder::

    step_000000123456/          one complete checkpoint (orbax StandardCheckpointer)
      state/                    TrainingState (+ env state and replay buffer when saved)
      relay_mjx.json            the commit marker: written last, after orbax has finished
    policy/                     the newest policy alone (normalizer + policy params [+ aux])

A checkpoint counts only when its marker exists and names it, so a directory left by a process
killed mid-write (the GPU machine cuts calls at 10 minutes) is never loaded. Restoring a marked
checkpoint that turns out to be corrupt raises `CheckpointError` naming it, and `restore_latest`
then falls back to the next older one, saying in one warning which it fell back from and to.
What orbax logs meanwhile (hundreds of lines of asyncio tracebacks for one corrupt checkpoint)
is kept out of the terminal by `quiet_orbax`.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import sys
import threading
import warnings
from typing import Any, Callable

import jax
import numpy as np
import orbax.checkpoint as ocp

MARKER = "relay_mjx.json"


class CheckpointError(RuntimeError):
  pass


def step_dir(root: str, step: int) -> str:
  """The folder of checkpoint ``step`` under ``root``."""
  return os.path.join(root, f"step_{int(step):012d}")


# the loggers orbax's restore and save talk through (absl's is where orbax's own logging goes)
NOISY_LOGGERS = ("absl", "orbax", "asyncio", "etils", "tensorstore")
_log = logging.getLogger("relay_mjx.checkpoint")


def _short(e: BaseException, n: int = 160) -> str:
  """``Type: first line of the message``, at most ``n`` characters, cut at a word."""
  text = (str(e).strip().splitlines() or [""])[0]
  if len(text) > n:
    text = text[:n].rsplit(" ", 1)[0] + " ..."
  return f"{type(e).__name__}: {text}" if text else type(e).__name__


@contextlib.contextmanager
def quiet_orbax(log_file: str | None = None):
  """Sends what orbax, absl and asyncio log, and the exceptions their threads and dropped
  coroutines report, to ``log_file`` (appended; None: nowhere) instead of the terminal."""
  handler = (logging.FileHandler(log_file, encoding="utf-8") if log_file
             else logging.NullHandler())
  handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
  saved = []
  for name in NOISY_LOGGERS + ("relay_mjx",):
    lg = logging.getLogger(name)
    saved.append((lg, lg.propagate, lg.level))
    lg.addHandler(handler)
    lg.propagate = False
    if name == "relay_mjx":
      lg.setLevel(logging.DEBUG)
  old_unraisable, old_thread = sys.unraisablehook, threading.excepthook

  def unraisable(u):
    logging.getLogger("asyncio").error("unraisable in %r: %s", u.object, u.exc_value,
                                       exc_info=(u.exc_type, u.exc_value, u.exc_traceback))

  def thread_exc(a):
    logging.getLogger("asyncio").error("exception in thread %s", getattr(a.thread, "name", "?"),
                                       exc_info=(a.exc_type, a.exc_value, a.exc_traceback))
  sys.unraisablehook, threading.excepthook = unraisable, thread_exc
  try:
    yield
  finally:
    sys.unraisablehook, threading.excepthook = old_unraisable, old_thread
    for lg, propagate, level in saved:
      lg.removeHandler(handler)
      lg.propagate = propagate
      lg.setLevel(level)
    handler.close()


def complete_steps(root: str) -> list[int]:
  """Steps of the complete (marked) checkpoints under ``root``, oldest first."""
  if not os.path.isdir(root):
    return []
  out = []
  for name in os.listdir(root):
    if not name.startswith("step_") or not name[5:].isdigit():
      continue
    marker = os.path.join(root, name, MARKER)
    try:
      with open(marker, encoding="utf-8") as f:
        meta = json.load(f)
    except (OSError, ValueError):
      continue  # unmarked or half-written: not a checkpoint
    if meta.get("step") == int(name[5:]):
      out.append(int(name[5:]))
  return sorted(out)


def _to_numpy(tree):
  def one(x):
    if isinstance(x, jax.Array) and not x.is_fully_addressable:
      if x.is_fully_replicated:  # replicated over hosts: this host's copy is the value
        return np.asarray(x.addressable_data(0))
      raise CheckpointError("an array split over several hosts cannot be saved from one host "
                            "(checkpoint.save_replay is single-host only)")
    return np.asarray(jax.device_get(x))
  return jax.tree.map(one, tree)


def _shape_dtype(x) -> tuple[tuple[int, ...], np.dtype]:
  """Shape and dtype of a target leaf: an array, a ShapeDtypeStruct or a python scalar."""
  return np.shape(x), np.dtype(x.dtype if hasattr(x, "dtype") else np.asarray(x).dtype)


def _abstract(target):
  """Shapes and dtypes orbax restores into (arrays or ShapeDtypeStructs; zero-size -> (1,)).

  Each leaf is placed on this process's first device. Without a sharding, orbax takes the one
  saved with the array and fails on another machine ("Topology mismatch": a policy trained on
  a GPU, evaluated or resumed on a CPU); the caller places the restored tree where it needs it.
  """
  here = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
  def one(x):
    shape, dtype = _shape_dtype(x)
    return jax.ShapeDtypeStruct((1,) if int(np.prod(shape)) == 0 else shape, dtype,
                                sharding=here)
  return jax.tree.map(one, target)


# Orbax refuses zero-size arrays ("Cannot save arrays with zero size"), and an MJX env state is
# full of them (mjx.Data.act, mocap_pos, sensordata, ... on a model without such elements), so
# saving with ``checkpoint.save_replay`` failed outright. Each zero-size leaf is stored as a
# one-element placeholder and rebuilt from the restore target, whose shape and dtype it shares.
def _storable(tree):
  return jax.tree.map(lambda x: np.zeros((1,), x.dtype) if x.size == 0 else x, _to_numpy(tree))


def _unplaceholder(restored, target):
  # numpy out, every leaf: orbax hands some leaves back as committed jax arrays (those whose
  # target was a python scalar, like the normalizer's UInt64 count); committed inputs lower to
  # another program, so a resumed run recompiled train_steps on its first call.
  def one(r, t):
    shape, dtype = _shape_dtype(t)
    return np.zeros(shape, dtype) if int(np.prod(shape)) == 0 else np.asarray(r)
  return jax.tree.map(one, restored, target)


def save(root: str, step: int, payload: dict[str, Any], meta: dict[str, Any], keep: int) -> str:
  """Saves ``payload`` (a dict of pytrees) as checkpoint ``step``; keeps the newest ``keep``."""
  os.makedirs(root, exist_ok=True)
  path = step_dir(root, step)
  if os.path.exists(path):  # an unmarked leftover of a killed run at the same step
    shutil.rmtree(path)
  ckptr = ocp.StandardCheckpointer()
  ckptr.save(os.path.abspath(os.path.join(path, "state")), _storable(payload))
  ckptr.wait_until_finished()
  tmp = os.path.join(path, MARKER + ".tmp")
  with open(tmp, "w", encoding="utf-8") as f:
    json.dump(dict(meta, step=int(step), keys=sorted(payload)), f, indent=2, default=str)
  os.replace(tmp, os.path.join(path, MARKER))
  for old in complete_steps(root)[:-keep] if keep > 0 else []:
    shutil.rmtree(step_dir(root, old), ignore_errors=True)
  return path


def host_copy(tree):
  """``tree`` as host (numpy) arrays: what a background write (`Writer`) may hold while the
  next train calls reuse, or donate, the device buffers. (On a CPU an array can share its
  device buffer; XLA then leaves that buffer alone rather than donate it.)"""
  return _to_numpy(tree)


class Writer:
  """Checkpoint writes on one background thread, in the order submitted, while training goes
  on. The caller hands over host copies (`host_copy`), taken after `room`: at most
  ``max_pending`` writes wait or run at a time, so that copies of a large state (a saved replay)
  cannot pile up in host memory when the disk is slower than the saves come. A write's error
  is raised, as a `CheckpointError` naming it, by the next `room` or `submit`, or by `wait`.
  `close` waits for what is under way; a write cut short by the process's end is never a
  checkpoint (its marker is written last, `save`)."""

  def __init__(self, max_pending: int = 2):
    from concurrent.futures import ThreadPoolExecutor
    self._pool = ThreadPoolExecutor(1, thread_name_prefix="relay_mjx-checkpoint")
    self._pending: list = []
    self.max_pending = int(max_pending)

  def room(self) -> None:
    """Blocks until fewer than ``max_pending`` writes are pending (call it before taking the
    next host copy); raises a write that failed."""
    self._check(only_done=True)
    while len(self._pending) >= self.max_pending:
      self._pending[0][1].exception()  # blocks until the oldest has finished
      self._check(only_done=True)

  def submit(self, what: str, fn: Callable[..., Any], *args) -> None:
    """Runs ``fn(*args)`` after the writes before it; ``what`` names it in an error."""
    self.room()
    self._pending.append((what, self._pool.submit(fn, *args)))

  def wait(self) -> None:
    """Blocks until every submitted write has finished; raises the first that failed."""
    self._check(only_done=False)

  def _check(self, only_done: bool) -> None:
    keep, failed = [], None
    for what, f in self._pending:
      if only_done and not f.done():
        keep.append((what, f))
        continue
      e = f.exception()
      if e is not None and failed is None:
        failed = (what, e)
    self._pending = keep
    if failed is not None:
      what, e = failed
      raise CheckpointError(f"writing {what} failed ({_short(e)})") from e

  def close(self) -> None:
    """Waits for the writes under way and ends the thread. A failed write is said on stderr
    (and logged), not raised: ``close`` runs while a run unwinds from another error, which
    must not be masked; `wait` is what raises."""
    try:
      self.wait()
    except CheckpointError as e:
      _log.error("%s", e)
      print(f"[checkpoint] {e}", file=sys.stderr, flush=True)
    finally:
      self._pool.shutdown(wait=True)


def read_meta(root: str, step: int) -> dict[str, Any]:
  with open(os.path.join(step_dir(root, step), MARKER), encoding="utf-8") as f:
    return json.load(f)


def restore(root: str, step: int, target: dict[str, Any]) -> dict[str, Any]:
  """Restores checkpoint ``step`` into the structure (and dtypes/shapes) of ``target``."""
  path = os.path.abspath(os.path.join(step_dir(root, step), "state"))
  abstract = _abstract(target)
  try:
    out = ocp.StandardCheckpointer().restore(path, abstract)
  except Exception as e:  # orbax raises many kinds; all mean "this checkpoint is unusable"
    _log.debug("restoring %s failed", path, exc_info=True)
    raise CheckpointError(f"checkpoint {step_dir(root, step)} is corrupt or does not match "
                          f"this run's config ({_short(e)})") from e
  return _unplaceholder(out, target)


def restore_latest(root: str, target: dict[str, Any] | Callable[[dict[str, Any]], dict[str, Any]]
                   ) -> tuple[int, dict[str, Any]] | None:
  """The newest complete checkpoint that restores, or None when there is none.

  ``target``: the structure to restore into, or a function of a checkpoint's marker metadata
  returning it (when shapes depend on how the checkpoint was written, e.g. its device count).
  """
  steps = complete_steps(root)
  failed: list[CheckpointError] = []
  for step in reversed(steps):
    try:
      t = target(read_meta(root, step)) if callable(target) else target
      got = step, restore(root, step, t)
    except CheckpointError as e:
      failed.append(e)
      continue
    if failed:  # one line: what failed first, and what it fell back to
      warnings.warn(f"{failed[0]}; fell back to the older {step_dir(root, step)}"
                    + (f" ({len(failed) - 1} more failed in between)" if len(failed) > 1 else ""),
                    stacklevel=2)
    return got
  if steps:
    raise CheckpointError(f"no checkpoint under {root} could be restored (tried "
                          f"{len(steps)}, newest first: {failed[0]})")
  return None


def save_policy(path: str, params: Any, meta: dict[str, Any]) -> str:
  """The small policy checkpoint evaluation loads: replaced atomically (write + rename)."""
  path = os.path.abspath(path)
  tmp = path + ".tmp"
  if os.path.exists(tmp):
    shutil.rmtree(tmp)
  ckptr = ocp.StandardCheckpointer()
  ckptr.save(os.path.join(tmp, "params"), _storable(params))
  ckptr.wait_until_finished()
  with open(os.path.join(tmp, MARKER), "w", encoding="utf-8") as f:
    json.dump(meta, f, indent=2, default=str)
  old = path + ".old"
  if os.path.exists(path):
    os.replace(path, old)
  os.replace(tmp, path)
  shutil.rmtree(old, ignore_errors=True)
  return path


def load_policy(path: str, target: Any) -> tuple[Any, dict[str, Any]]:
  """-> (params, meta) of a policy checkpoint written by `save_policy`."""
  marker = os.path.join(path, MARKER)
  if not os.path.exists(marker):
    raise CheckpointError(f"{path} is not a complete policy checkpoint (no {MARKER})")
  with open(marker, encoding="utf-8") as f:
    meta = json.load(f)
  abstract = _abstract(target)
  try:
    params = ocp.StandardCheckpointer().restore(os.path.join(os.path.abspath(path), "params"),
                                                abstract)
    params = _unplaceholder(params, target)
  except Exception as e:
    _log.debug("loading the policy %s failed", path, exc_info=True)
    raise CheckpointError(f"policy checkpoint {path} is corrupt or does not match "
                          f"({_short(e)})") from e
  return params, meta
