"""Where the shipped files live (maps/*.txt, configs/*.py), however the package is installed.

A source checkout (and an editable install) reads the repository's top-level ``maps/`` and
``configs/``; a built wheel carries copies of both as package data under ``relay_mjx/_shipped/``
(setup.py's ``build_py`` puts them there), read through `importlib.resources`.
"""

from __future__ import annotations

import importlib.resources
import os

# the repository root of a source checkout (or, for an installed wheel, a folder without it)
REPO = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), os.pardir))
KINDS = ("maps", "configs")


def in_source_tree() -> bool:
  return os.path.exists(os.path.join(REPO, "pyproject.toml")) and os.path.isdir(
      os.path.join(REPO, "maps"))


def shipped_dir(kind: str) -> str:
  """The folder of the shipped ``kind`` ('maps' or 'configs')."""
  if kind not in KINDS:
    raise ValueError(f"unknown kind of shipped file {kind!r} (known: {', '.join(KINDS)})")
  if in_source_tree():
    return os.path.join(REPO, kind)
  return str(importlib.resources.files("relay_mjx").joinpath("_shipped", kind))
