"""Sets of maps for a batch of maps (``env.maps``): generated seeds, a folder, or a list.

``load_maps(spec)`` reads:

- ``"gen:A-B"``: the maps `relay_mjx.maps.generate.generate` makes from seeds A to B (inclusive)
  with its default spec. Seeds of `HELDOUT_SEEDS` are refused: they are kept for evaluation
  (``python -m relay_mjx.evaluate --maps DIR`` on maps written by the generator's CLI).
- a folder: every ``*.txt`` map in it, by name;
- a comma-separated list of shipped map names or map files.
"""

from __future__ import annotations

import os
import re

from relay_mjx.maps.layout import Layout, load_map

_GEN = re.compile(r"^gen:(\d+)-(\d+)$")
MAX_MAPS = 4096  # a batch holds every map's fields at once; more is a typo, not a plan


def generated_seeds(spec: str) -> range | None:
  """The seeds of a ``gen:A-B`` spec (None for any other spec)."""
  m = _GEN.match(spec.strip())
  if m is None:
    if spec.strip().startswith("gen:"):
      raise ValueError(f"maps spec {spec!r}: expected gen:FIRST-LAST (seeds, inclusive)")
    return None
  a, b = int(m.group(1)), int(m.group(2))
  if b < a:
    raise ValueError(f"maps spec {spec!r}: the last seed is below the first")
  return range(a, b + 1)


def map_block(spec: str, k: int) -> str:
  """Block ``k`` of a stream of generated maps: ``gen:A-B`` moved on by k times its size (k=0:
  the spec itself), stepping past the held-out seeds, so that no block holds a held-out seed or
  a seed of another block. A spec that is not ``gen:`` is its own every block."""
  from relay_mjx.maps.generate import HELDOUT_SEEDS
  seeds = generated_seeds(spec)
  if seeds is None or k == 0:
    return spec
  n = len(seeds)
  start = seeds.start + k * n
  if start + n > HELDOUT_SEEDS.start and seeds.start < HELDOUT_SEEDS.stop:
    start += len(HELDOUT_SEEDS) + n  # past the held-out range, clear of the block before it
  return f"gen:{start}-{start + n - 1}"


def load_maps(spec: str) -> list[Layout]:
  """The maps of ``spec`` (see the module docstring); a clear error for a bad one."""
  from relay_mjx.maps.generate import HELDOUT_SEEDS, generate
  spec = str(spec).strip()
  if not spec:
    raise ValueError("empty maps spec: give gen:FIRST-LAST, a folder of maps, or map names")
  seeds = generated_seeds(spec)
  if seeds is not None:
    held = [s for s in seeds if s in HELDOUT_SEEDS]
    if held:
      raise ValueError(f"maps spec {spec!r}: seeds {held[0]}-{held[-1]} are held out for "
                       f"evaluation ({HELDOUT_SEEDS.start}-{HELDOUT_SEEDS.stop - 1}); train on "
                       "other seeds")
    names = list(seeds)
    if len(names) > MAX_MAPS:
      raise ValueError(f"maps spec {spec!r}: {len(names)} maps, at most {MAX_MAPS}")
    return [generate(s) for s in names]
  if os.path.isdir(spec):
    files = sorted(f for f in os.listdir(spec) if f.endswith(".txt"))
    if not files:
      raise FileNotFoundError(f"{spec}: no *.txt maps in this folder")
    return [load_map(os.path.join(spec, f)) for f in files]
  return [load_map(s.strip()) for s in spec.split(",") if s.strip()]
