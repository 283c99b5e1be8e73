"""The command-line tools' persistent compilation cache: where it goes, and that it is used."""

import os
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PROBE = """
import sys, jax, jax.numpy as jnp
from relay_mjx import compile_cache
if len(sys.argv) > 1:
  compile_cache.MIN_COMPILE_S = 0.0  # store even this tiny program
where = compile_cache.enable()
print(where)
if where and len(sys.argv) > 1:
  jax.jit(lambda x: jnp.sin(x) * 2.0)(jnp.arange(3.0)).block_until_ready()
  print(compile_cache.entries(where))
"""


def _probe(env_extra, *args):
  env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "RELAY_MJX_XLA"))}
  env.update(env_extra)
  out = subprocess.run([sys.executable, "-c", PROBE, *args], cwd=REPO, env=env,
                       capture_output=True, text=True, check=True).stdout.split()
  return out


def test_cache_dir_default_override_off_and_jax_own_wins(tmp_path):
  assert _probe({"XDG_CACHE_HOME": str(tmp_path)})[0] == str(tmp_path / "relay_mjx" / "xla")
  assert _probe({"RELAY_MJX_XLA_CACHE": str(tmp_path / "mine")})[0] == str(tmp_path / "mine")
  assert _probe({"RELAY_MJX_XLA_CACHE": "off"})[0] == "None"
  own = str(tmp_path / "jax_own")
  assert _probe({"JAX_COMPILATION_CACHE_DIR": own, "RELAY_MJX_XLA_CACHE": "off"})[0] == own


def test_a_compiled_program_is_stored(tmp_path):
  where, n = _probe({"RELAY_MJX_XLA_CACHE": str(tmp_path / "c")}, "store")
  assert where == str(tmp_path / "c") and int(n) > 0
