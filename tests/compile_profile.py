"""Opt-in pytest plugin: where each test's time goes in jax (tracing, lowering to MLIR, XLA
compiles, persistent-cache hits and misses), from `jax.monitoring`'s events.

    RELAY_MJX_COMPILE_PROFILE=results/logs/compile_profile.json python -m pytest

(tests/conftest.py loads it; without the variable it does nothing.) Each worker appends one
JSON line per test to ``<path>.<worker>``; when the run ends the controller merges them into
``<path>`` (with the run's provenance): per test and per file, the seconds of each event and the
counts of cache hits and misses. Subprocesses and notebook kernels are not seen (their time
shows as the waiting test's wall time only).
"""

from __future__ import annotations

import collections
import glob
import json
import os
import time

import pytest

from relay_mjx.provenance import provenance, write_json

_ENV = "RELAY_MJX_COMPILE_PROFILE"
# this file's names for what `relay_mjx.compile_cache.CompileTimes` collects
_NAMES = {"trace_s": "trace_s", "lower_s": "lower_s", "backend_compile_s": "compile_s",
          "cache_load_s": "cache_read_s", "cache_hits": "cache_hits",
          "cache_misses": "cache_misses"}


def _path() -> str | None:
  return os.environ.get(_ENV)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
  if not _path():
    yield
    return
  from relay_mjx.compile_cache import CompileTimes
  t = time.time()
  with CompileTimes() as ct:  # jax's compile events while the test runs
    yield
  row = dict(test=item.nodeid, wall_s=round(time.time() - t, 2))
  got = {**ct.seconds, **ct.counts}
  row.update({_NAMES[k]: round(v, 3) for k, v in got.items() if v})
  worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
  with open(f"{_path()}.{worker}", "a", encoding="utf-8") as f:
    f.write(json.dumps(dict(row, worker=worker)) + "\n")


def pytest_unconfigure(config):
  path = _path()
  if not path or "PYTEST_XDIST_WORKER" in os.environ:
    return  # the controller (or a run without workers) merges
  rows = []
  parts = glob.glob(glob.escape(path) + ".gw*") + glob.glob(glob.escape(path) + ".main")
  for part in sorted(parts):  # the workers' files (gw0, gw1, ...; main without xdist)
    with open(part, encoding="utf-8") as f:
      rows += [json.loads(line) for line in f if line.strip()]
    os.remove(part)
  files: dict = {}
  for r in rows:
    agg = files.setdefault(r["test"].split("::")[0], collections.Counter())
    agg.update({k: v for k, v in r.items() if isinstance(v, (int, float))})
  out = dict(name="compile_profile", tests=sorted(rows, key=lambda r: -r["wall_s"]),
             files={k: {n: round(v, 2) for n, v in c.items()} for k, c in
                    sorted(files.items(), key=lambda kv: -kv[1]["wall_s"])},
             note="seconds in this pytest process tree's workers only: subprocesses and "
                  "notebook kernels show as wall_s of the test that waits for them")
  command = " ".join(["python -m pytest", *config.invocation_params.args])
  write_json(path, dict(out, **provenance(command=command)))
