"""Provenance: the command recorded is the command as typed."""

from __future__ import annotations

import sys
import types

from relay_mjx import provenance


def test_the_command_of_a_module_run_is_its_dash_m_line(monkeypatch):
  # python -m relay_mjx.relay --map maze: sys.argv[0] is the module's file, not what was typed
  main = types.ModuleType("__main__")
  main.__spec__ = types.SimpleNamespace(name="relay_mjx.relay.__main__")
  monkeypatch.setitem(sys.modules, "__main__", main)
  monkeypatch.setattr(sys, "argv", ["/somewhere/relay_mjx/relay/__main__.py", "--map", "maze"])
  assert provenance.provenance()["command"].split(" ", 1)[1] == "-m relay_mjx.relay --map maze"
  main.__spec__ = types.SimpleNamespace(name="relay_mjx.evaluate")
  assert provenance.this_command().endswith(" -m relay_mjx.evaluate --map maze")
  # a script: its path as typed
  main.__spec__ = None
  monkeypatch.setattr(sys, "argv", ["benchmarks/transfer.py", "--kind", "room"])
  assert provenance.this_command().split(" ", 1)[1] == "benchmarks/transfer.py --kind room"
  assert provenance.provenance("given")["command"] == "given"


def test_provenance_names_the_physics_versions_that_ran():
  # a mujoco release can change contacts: each result says which one produced it
  from importlib import metadata
  p = provenance.provenance("given")
  assert p["mujoco"] == metadata.version("mujoco")
  assert p["mujoco_mjx"] == metadata.version("mujoco-mjx")
