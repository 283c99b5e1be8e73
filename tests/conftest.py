"""Shared fixtures: every env is built and jitted once per session.

Compiling is what costs here (about 10 s per jitted env step on a 2-core CPU, against a few ms to
run one), so the suite is organised around compiling as little as possible:

- `EnvKit` holds one env and its jitted functions (batched reset and step, an unbatched step),
  wrapped with trace counters so that tests can assert that nothing retraces. Kits live in a
  session-wide `KitBank`, built lazily on first use, so a kit is built once however pytest
  orders or selects the tests that use it.
- `EnvKit.episode()` is one random-action episode per env, run once and shared by every test
  that reads it (contract, vmap-vs-loop, retrace).
- XLA's CPU backend compiles at optimisation level 0 (below).
- A persistent XLA compilation cache in a fresh temporary directory (unless the user set one),
  one for the whole session (both workers, their subprocesses, the notebook kernels), lets
  envs whose programs are identical share one compile: the three room lessons differ only
  in their start sampler, so their step functions lower to the same HLO. Being fresh per
  session, it never carries anything over from an earlier run.
"""

from __future__ import annotations

import collections
import dataclasses
import os
import shutil
import tempfile
from typing import Callable


def _default_xla_flag(flag: str, value: str) -> None:
  """Appends ``--flag=value`` to XLA_FLAGS unless the user's XLA_FLAGS already set that flag."""
  if flag not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --{flag}={value}".strip()


# XLA's CPU backend at optimisation level 0 (set before jax starts, inherited by the suite's
# subprocesses and notebook kernels): most of the suite's time is compiling large programs,
# which LLVM's optimiser dominates. Measured on a 2-core CPU, one process:
# tests/test_affordance.py::test_train_py_corridor_l2_end_to_end (a train.py subprocess) takes
# 48 s at level 0, 117 s at 1, 120 s at XLA's default (2); the whole suite 16 min 6 s at 0 and
# 17 min 58 s at the default. Compute-bound code runs slower at 0 (the standby baseline test
# does), so a test whose jitted work is compute-bound compiles it with
# ``compiler_options=RUN_FAST`` (below; `evaluate_policy`, `evaluate_relay` and `trace_relay`
# take them). The level changes no test's outcome; RELAY_MJX_TEST_XLA_OPT=N picks another
# level, =default XLA's own.
if os.environ.get("RELAY_MJX_TEST_XLA_OPT", "0") != "default":
  _default_xla_flag("xla_backend_optimization_level", os.environ.get("RELAY_MJX_TEST_XLA_OPT", "0"))
# XLA's CPU fusion emitters off (its older elemental emitter instead), for the same reason:
# they compile MJX's many small fusions more slowly. Measured on a 2-core CPU, one process: the
# corridor lesson-2 env step (batch 8) compiles in ~9 s instead of ~14 s at level 0 and runs as
# fast; tests/test_affordance.py::test_train_py_corridor_l2_end_to_end takes 158 s instead of
# 243 s. RELAY_MJX_TEST_FUSION_EMITTERS=1 keeps XLA's own choice (they are on by default).
if os.environ.get("RELAY_MJX_TEST_FUSION_EMITTERS", "0") != "1":
  _default_xla_flag("xla_cpu_use_fusion_emitters", "false")

import jax
import jax.numpy as jnp
import pytest

import relay_mjx
from relay_mjx.envs.base import State

# inert unless RELAY_MJX_COMPILE_PROFILE names a file (tests/compile_profile.py)
pytest_plugins = ["compile_profile"]

# XLA's default optimisation level, for a test's compute- or runtime-bound jitted work
RUN_FAST = {"xla_backend_optimization_level": 2}

BATCH = 8  # episodes per batched call
EPISODE_STEPS = 20  # env steps of the shared random-action episode
# name -> (kind, lesson); the ids the env tests are parametrized over
ENV_CASES = {
    "room-L1": ("room", 1),
    "room-L2": ("room", 2),
    "room-L3": ("room", 3),
    "corridor-L1": ("corridor", 1),
    "corridor-L2": ("corridor", 2),
}

_CACHE_DIR = None


def pytest_configure(config):
  global _CACHE_DIR
  if jax.config.jax_compilation_cache_dir or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
    return  # the user's own cache wins
  _CACHE_DIR = tempfile.mkdtemp(prefix="relay_mjx_xla_cache_")
  # in the environment too: the xdist workers (started after this hook, in pytest's controller
  # process), their subprocesses and the notebook kernels inherit it, so a program that one of
  # them compiled is not compiled again by another (jax reads these variables at import)
  os.environ.update(JAX_COMPILATION_CACHE_DIR=_CACHE_DIR,
                    JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
                    JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="-1")
  jax.config.update("jax_compilation_cache_dir", _CACHE_DIR)
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
  jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)


# The suite runs on two workers (``-n 2 --dist loadgroup`` in pyproject.toml), each test file
# one group (its module fixtures are built once), except the notebooks, one group each: they are
# independent and long. pytest-xdist hands the groups out in its own order (its default
# --loadscope-reorder: the groups of the most tests first), so this order holds only among
# groups of as many tests (the one-test notebooks: CACHE_USERS last). Handing them out in this
# order instead (loadscopereorder off) was measured slower: 885 s against 837 s on 2 cores.
LONGEST_FIRST = ("test_training.py", "test_notebooks.py", "test_envs.py", "test_affordance.py",
                 "test_standby.py", "test_benchmarks.py")
# Notebook 02's small mode trains at the smoke sizes of tests/test_training.py's train.py runs
# (relay_mjx.training.config.SMOKE): the same programs, which the first of those runs (started
# at once on the other worker) has put in the session's XLA cache by the time the other
# notebooks are done, so it runs after them and compiles none of its training programs.
CACHE_USERS = ("02_room_curriculum.ipynb",)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
  rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
  # stable: files stay contiguous; within the notebooks, CACHE_USERS go last
  items.sort(key=lambda it: (rank.get(it.path.name, len(rank)),
                             any(n in it.name for n in CACHE_USERS)))
  for item in items:
    group = item.name if item.path.name == "test_notebooks.py" else item.path.name
    item.add_marker(pytest.mark.xdist_group(group))


def pytest_unconfigure(config):
  if _CACHE_DIR is not None:
    shutil.rmtree(_CACHE_DIR, ignore_errors=True)


@dataclasses.dataclass
class Episode:
  """A random-action episode of ``BATCH`` envs: ``states[t]`` is the state before ``actions[t]``."""

  keys: jax.Array  # (B, 2) reset keys
  actions: jax.Array  # (T, B, action_size)
  states: list[State]  # T + 1 batched states
  traces_after_two: dict[str, int]  # trace counts after the first two reset/step calls


class EnvKit:
  """One env, its jitted functions and the number of times each was traced."""

  def __init__(self, name: str, kind: str, lesson: int):
    self.name = name
    self.env = relay_mjx.make_env(kind, lesson=lesson)
    self.traces: collections.Counter = collections.Counter()
    env = self.env
    self.reset = jax.jit(jax.vmap(self._counted("reset", env.reset)))  # (B, 2) keys
    self.step = jax.jit(jax.vmap(self._counted("step", env.step)))  # batched state, (B, 2)
    self.step_one = jax.jit(self._counted("step_one", env.step))  # one state, (2,)
    self._episode: Episode | None = None

  def _counted(self, name: str, fn: Callable) -> Callable:
    def traced(*args):
      self.traces[name] += 1  # runs only while jax traces, never when the compiled code runs
      return fn(*args)
    return traced

  def episode(self) -> Episode:
    if self._episode is None:
      seed = sum(map(ord, self.name))
      keys = jax.random.split(jax.random.PRNGKey(seed), BATCH)
      actions = jax.random.uniform(jax.random.PRNGKey(seed + 1),
                                   (EPISODE_STEPS, BATCH, self.env.action_size),
                                   minval=-1.0, maxval=1.0)
      states = [self.reset(keys)]
      states.append(self.step(states[0], actions[0]))
      # the second reset call compares the cached trace against fresh, differently-valued keys
      self.reset(jax.random.split(jax.random.PRNGKey(seed + 2), BATCH))
      traces_after_two = dict(self.traces)
      for t in range(1, EPISODE_STEPS):
        states.append(self.step(states[-1], actions[t]))
      jax.block_until_ready(states[-1])
      self._episode = Episode(keys, actions, states, traces_after_two)
    return self._episode


class KitBank:
  """Session-wide store of `EnvKit`s, each built on first request."""

  def __init__(self):
    self._kits: dict[str, EnvKit] = {}

  def __getitem__(self, name: str) -> EnvKit:
    if name not in self._kits:
      kind, lesson = ENV_CASES[name]
      self._kits[name] = EnvKit(name, kind, lesson)
    return self._kits[name]


@pytest.fixture(scope="session")
def kits() -> KitBank:
  return KitBank()


@pytest.fixture(params=list(ENV_CASES))
def kit(request, kits) -> EnvKit:
  """Each env case in turn (built once per session, however many tests use it)."""
  return kits[request.param]


@pytest.fixture
def room1(kits) -> EnvKit:
  return kits["room-L1"]

