"""relay_mjx.xla_flags: the GPU flag defaults the command-line tools add to XLA_FLAGS."""

import os
import subprocess
import sys

import pytest

from relay_mjx import xla_flags

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_defaults_join_the_users_flags_and_never_override_them():
  env = {}
  assert xla_flags.apply_defaults(env) == list(xla_flags.DEFAULTS)
  assert env["XLA_FLAGS"] == " ".join(xla_flags.DEFAULTS)
  assert xla_flags.apply_defaults(env) == [] and env["XLA_FLAGS"] == " ".join(xla_flags.DEFAULTS)
  env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
  xla_flags.apply_defaults(env)
  assert env["XLA_FLAGS"].split() == ["--xla_force_host_platform_device_count=2",
                                      *xla_flags.DEFAULTS]
  # the user's own value of a default flag wins, whatever it is
  mine = "--xla_gpu_enable_triton_gemm=true --xla_gpu_autotune_level=0"
  env = {"XLA_FLAGS": mine}
  assert xla_flags.apply_defaults(env) == [] and env["XLA_FLAGS"] == mine
  assert xla_flags.with_defaults("", ("--a=1", "--b")) == "--a=1 --b"
  assert xla_flags.with_defaults("--b=0", ("--a=1", "--b")) == "--b=0 --a=1"
  # off: nothing added; a value that is neither on nor off is refused, naming the variable
  env = {xla_flags.ENV: "off"}
  assert xla_flags.apply_defaults(env) == [] and "XLA_FLAGS" not in env
  with pytest.raises(SystemExit) as e:
    xla_flags.apply_defaults({xla_flags.ENV: "maybe"})
  assert xla_flags.ENV in str(e.value) and "'off'" in str(e.value)


def test_defaults_reach_jax_after_the_package_is_imported():
  """jax reads XLA_FLAGS when its backend starts: importing relay_mjx (and jax) must not start
  it, or the defaults the tools add after their imports would be silently ignored. A CPU flag
  stands in for the GPU ones here."""
  code = ("import relay_mjx, relay_mjx.training.loop, relay_mjx.xla_flags as X\n"
          "X.DEFAULTS = ('--xla_force_host_platform_device_count=3',)\n"
          "X.apply_defaults()\n"
          "import jax\n"
          "print(jax.device_count())\n")
  env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", xla_flags.ENV)}
  env["JAX_PLATFORMS"] = "cpu"
  p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                     text=True, timeout=300)
  assert p.returncode == 0, p.stderr[-2000:]
  assert p.stdout.split()[-1] == "3", p.stdout


def test_train_adds_the_defaults_before_it_starts(monkeypatch, tmp_path):
  import train
  seen = []
  monkeypatch.setattr(xla_flags, "apply_defaults", lambda *a: seen.append(1) or [])
  # a bad override: refused once the config loads, after the defaults
  assert train.main(["--config", "room_l1", "--set", "sac.no_such_key=1",
                     "--workdir", str(tmp_path / "run")]) != 0
  assert seen == [1]
