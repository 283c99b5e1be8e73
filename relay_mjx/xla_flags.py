"""The XLA flags the training tools run with on a GPU, unless the user's ``XLA_FLAGS`` says
otherwise.

`apply_defaults` appends each flag of `DEFAULTS` whose name ``XLA_FLAGS`` does not already set
(the user's own value of a flag always wins), and does nothing when
``RELAY_MJX_XLA_DEFAULTS=off``. jax reads ``XLA_FLAGS`` when its backend starts, so it must run
before the first computation (train.py, ``python -m relay_mjx.evaluate``, ``python -m
relay_mjx.relay`` and benchmarks/time_to_success.py call it first thing);
the flags then reach the result files' provenance (``xla_flags``) and the reproduce lines of the
README. The CPU backend ignores ``--xla_gpu_*`` flags.

Why these: `benchmarks/compile_flags.py` ran room_l3's train step (256x256 networks) and
room_l1_fast's (64x64) under four flag sets on one H200, each in a fresh process with no compile
cache (results/compile_flags_room_l3_gpu_autotune.json,
results/compile_flags_room_l1_fast_gpu_autotune.json; README, "XLA flags"):

- ``--xla_gpu_enable_triton_gemm=false`` sends the matmuls to cuBLAS instead of Triton kernels
  that XLA generates and compiles per fusion: the train step compiles several seconds faster.
- GEMM autotuning stays on (XLA's default). The timed runs before this turned it off
  (``--xla_gpu_autotune_level=0``) to save compile time; on these steps it saved none, and
  room_l3's train calls ran slower without it.

perf.json's ``xla_flag_sets`` adds each set's compile to the calls of the task's headline run
(``compile_plus_calls_s``). This default comes near the least on both configs
and well under ``--xla_gpu_autotune_level=0`` on room_l3. Each figure is one process on
one host: compiles of one step on one card type have ranged 14-27 s between hosts.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping

ENV = "RELAY_MJX_XLA_DEFAULTS"
DEFAULTS = ("--xla_gpu_enable_triton_gemm=false",)


def _name(flag: str) -> str:
  return flag.split("=", 1)[0].strip()


def with_defaults(flags: str, defaults: tuple[str, ...] | None = None) -> str:
  """``flags`` (an ``XLA_FLAGS`` value) plus each of ``defaults`` (`DEFAULTS`) whose name it
  does not set."""
  defaults = DEFAULTS if defaults is None else defaults
  have = {_name(f) for f in flags.split()}
  extra = [d for d in defaults if _name(d) not in have]
  return " ".join([flags.strip(), *extra]).strip()


def apply_defaults(environ: MutableMapping[str, str] | None = None) -> list[str]:
  """Adds `DEFAULTS` to ``environ["XLA_FLAGS"]`` (``os.environ`` by default) as
  `with_defaults` does, unless ``environ[ENV]`` is ``off``; -> the flags it added."""
  environ = os.environ if environ is None else environ
  setting = environ.get(ENV, "").strip().lower()
  if setting == "off":
    return []
  if setting not in ("", "on"):
    raise SystemExit(f"{ENV}={environ[ENV]!r}: must be 'on' (the default) or 'off'")
  before = environ.get("XLA_FLAGS", "")
  after = with_defaults(before)
  if after != before.strip():
    environ["XLA_FLAGS"] = after
  return after.split()[len(before.split()):]
