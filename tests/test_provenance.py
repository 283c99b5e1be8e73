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


def test_provenance_names_the_host_cpu_that_compiled(monkeypatch, tmp_path):
  # compile times follow the host's CPUs, not the accelerator: each result says which host
  import os
  p = provenance.provenance("given")
  assert p["host_cpu"].endswith(f", {os.cpu_count()} cores") and len(p["host_cpu"]) > 8
  fake = tmp_path / "cpuinfo"
  fake.write_text("processor\t: 0\nmodel name\t: Some CPU @ 2.0GHz\n")
  real_open = open
  monkeypatch.setattr("builtins.open", lambda path, *a, **k: real_open(
      fake if path == "/proc/cpuinfo" else path, *a, **k))
  assert provenance.host_cpu() == f"Some CPU @ 2.0GHz, {os.cpu_count()} cores"
