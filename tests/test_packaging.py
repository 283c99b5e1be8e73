"""The package as a user installs it: importing it prints nothing, and a built wheel (no source
tree beside it) finds the shipped maps and configs."""

from __future__ import annotations

import glob
import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "setup.py", "README.md", "relay_mjx", "maps", "configs")


def _env(**extra):
  env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
  env.update(extra)
  return env


def test_import_prints_nothing():
  p = subprocess.run([sys.executable, "-c", "import relay_mjx"], capture_output=True, text=True,
                     cwd=REPO, env=_env(PYTHONPATH=str(REPO)), timeout=300)
  assert p.returncode == 0, p.stderr
  assert p.stdout == "" and p.stderr == "", (p.stdout, p.stderr)


CHECK = """
import os, sys
import relay_mjx
from relay_mjx.training import config
here = os.path.dirname(relay_mjx.__file__)
assert here.startswith(sys.argv[1]), (here, sys.argv[1])  # the installed copy, not the source
lay = relay_mjx.load_map("maze")
cfg = config.load("room_l1")
print(lay.walls.shape, cfg.name, ",".join(config.available()), relay_mjx.load_map("room").source)
"""


@pytest.mark.timeout(600)
def test_a_built_wheel_finds_its_maps_and_configs(tmp_path):
  """Builds a wheel from a copy of the sources, installs it with --target, and runs it from
  elsewhere with only the target on the path (the dependencies come from site-packages)."""
  src = tmp_path / "src"
  src.mkdir()
  for name in SOURCES:
    (shutil.copytree if (REPO / name).is_dir() else shutil.copy2)(
        REPO / name, src / name, **({"ignore": shutil.ignore_patterns("__pycache__", "_shipped")}
                                    if (REPO / name).is_dir() else {}))
  # without build isolation when the build backend is here (fast, offline); else pip fetches it
  local = (importlib.util.find_spec("setuptools") is not None
           and importlib.util.find_spec("wheel") is not None)
  build = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path / "dist"),
           str(src)] + (["--no-build-isolation"] if local else [])
  p = subprocess.run(build, capture_output=True, text=True, cwd=tmp_path, env=_env())
  assert p.returncode == 0, p.stdout + p.stderr
  wheels = glob.glob(str(tmp_path / "dist" / "relay_mjx-*.whl"))
  assert len(wheels) == 1, wheels
  target = tmp_path / "target"
  p = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                      str(target), wheels[0]], capture_output=True, text=True, env=_env())
  assert p.returncode == 0, p.stdout + p.stderr
  assert sorted(os.listdir(target / "relay_mjx" / "_shipped" / "maps")) == sorted(
      p.name for p in (REPO / "maps").glob("*.txt"))  # the shipped maps (not maps/heldout/)
  run_dir = tmp_path / "elsewhere"
  run_dir.mkdir()
  p = subprocess.run([sys.executable, "-c", CHECK, str(target)], capture_output=True, text=True,
                     cwd=run_dir, env=_env(PYTHONPATH=str(target)), timeout=300)
  assert p.returncode == 0, p.stdout + p.stderr
  *_, name, names, room = p.stdout.split()
  assert name == "room_l1", p.stdout
  assert names.split(",") == sorted(f[:-3] for f in os.listdir(REPO / "configs")
                                    if f.endswith(".py")), p.stdout
  assert room == str(target / "relay_mjx" / "_shipped" / "maps" / "room.txt"), p.stdout
