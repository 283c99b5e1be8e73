"""JAX's persistent compilation cache for the command-line tools (train.py, evaluate, relay).

Compiling is a large part of a short run (about a minute of a CPU room run, and of a GPU one's
first minutes): with the cache, a second run of the same config (same shapes, same jax and
backend) loads its compiled programs from disk instead. `enable` points jax at
``$RELAY_MJX_XLA_CACHE`` (default ``~/.cache/relay_mjx/xla``; ``off`` disables it) unless jax's
own cache directory was already set (``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``), which
wins. Programs that compile in under a second are not stored.
"""

from __future__ import annotations

import os

ENV = "RELAY_MJX_XLA_CACHE"
MIN_COMPILE_S = 1.0


def default_dir() -> str:
  base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
  return os.path.join(base, "relay_mjx", "xla")


def enable() -> str | None:
  """Turns the cache on (see the module docstring); returns its directory, or None if off."""
  import jax
  own = jax.config.jax_compilation_cache_dir
  if own:
    return own
  where = os.environ.get(ENV, "").strip()
  if where.lower() == "off":
    return None
  where = where or default_dir()
  try:
    os.makedirs(where, exist_ok=True)
  except OSError as e:  # a read-only home: run without the cache, say so once
    print(f"[cache] no compilation cache ({where}: {e.strerror}); set {ENV}=DIR or off")
    return None
  jax.config.update("jax_compilation_cache_dir", where)
  jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
  return where


def entries(where: str | None) -> int:
  """Number of files in the cache directory (0 if none): before/after counts in a result."""
  if not where or not os.path.isdir(where):
    return 0
  return sum(len(files) for _, _, files in os.walk(where))
