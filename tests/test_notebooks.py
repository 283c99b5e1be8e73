"""The notebooks run top to bottom at small sizes (their cells assert what they show)."""

import os
import pathlib
import re

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted(pathlib.Path(__file__).resolve().parents[1].joinpath("notebooks").glob("*.ipynb"))


# Notebooks whose time goes into running long rollouts rather than compiling them: their
# kernels compile at XLA's default level, not the suite's 0 (tests/conftest.py). Measured on a
# 2-core CPU, one notebook at a time: 04_relay 105 s at 0, 69 s at the default; 05_your_map
# 154 s, 127 s; 03_affordance 240 s, 106 s (fitting f_psi's convolutions: 132 s at 0, 16 s at
# the default). 01_quickstart (122 s, 129 s) and 02_room_curriculum (167 s, 197 s, without the
# cache it shares with tests/test_training.py) stay at 0.
RUNTIME_BOUND = ("03_affordance.ipynb", "04_relay.ipynb", "05_your_map.ipynb")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_executes(path, monkeypatch):
  monkeypatch.setenv("RELAY_MJX_SMALL", "1")
  monkeypatch.setenv("MPLBACKEND", "Agg")
  if path.name in RUNTIME_BOUND:
    flags = re.sub(r"--xla_backend_optimization_level=\S+", "", os.environ.get("XLA_FLAGS", ""))
    monkeypatch.setenv("XLA_FLAGS", flags.strip())
  nb = nbformat.read(path, as_version=4)
  NotebookClient(nb, timeout=600, kernel_name="python3",
                 resources={"metadata": {"path": str(path.parent)}}).execute()
  errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
            if o.get("output_type") == "error"]
  assert not errors


def test_there_are_notebooks():
  assert NOTEBOOKS, "notebooks/ holds no notebook"
