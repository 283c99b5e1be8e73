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
_acc: collections.Counter = collections.Counter()
_EVENTS = {"jaxpr_trace_duration": "trace_s", "jaxpr_to_mlir_module_duration": "lower_s",
           "backend_compile_duration": "compile_s", "cache_retrieval_time_sec": "cache_read_s",
           "cache_hits": "cache_hits", "cache_misses": "cache_misses"}


def _duration(event, duration, **_):
  name = _EVENTS.get(event.rsplit("/", 1)[-1])
  if name:
    _acc[name] += duration


def _count(event, **_):
  name = _EVENTS.get(event.rsplit("/", 1)[-1])
  if name:
    _acc[name] += 1


def _path() -> str | None:
  return os.environ.get(_ENV)


def pytest_configure(config):
  if not _path():
    return
  import jax.monitoring
  jax.monitoring.register_event_duration_secs_listener(_duration)
  jax.monitoring.register_event_listener(_count)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
  if not _path():
    yield
    return
  before, t = dict(_acc), time.time()
  yield
  row = dict(test=item.nodeid, wall_s=round(time.time() - t, 2))
  row.update({k: round(v - before.get(k, 0), 3) for k, v in _acc.items()
              if v - before.get(k, 0)})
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
