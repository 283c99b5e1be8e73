"""Sets of maps for a batch of maps (``env.maps``): generated seeds, a folder, or a list.

``load_maps(spec)`` reads:

- ``"gen:A-B"``: the maps `relay_mjx.maps.generate.generate` makes from seeds A to B (inclusive)
  with its default spec. Seeds of `HELDOUT_SEEDS` are refused: they are kept for evaluation
  (``python -m relay_mjx.evaluate --maps DIR`` on maps written by the generator's CLI).
- a folder: every ``*.txt`` map in it, by name;
- a comma-separated list of shipped map names or map files;
- several of these joined by ``+``, each optionally weighted ``*N`` (its maps N times over, so
  that resets, which draw uniformly over the batch's entries, draw them N times as often):
  ``"gen:0-223+maze*16+corridor*16"`` trains on a stream of generated maps and keeps the shipped
  ones in every block. At most one part is ``gen:``; only that part moves from block to block.
"""

from __future__ import annotations

import os
import re

from relay_mjx.maps.layout import Layout, load_map

_GEN = re.compile(r"^gen:(\d+)-(\d+)$")
_WEIGHT = re.compile(r"^(.*?)\s*\*\s*(\d+)$")
MAX_MAPS = 4096  # a batch holds every map's fields at once; more is a typo, not a plan


def _parts(spec: str) -> list[tuple[str, int]]:
  """``spec``'s ``+``-joined parts as (part, weight)."""
  out = []
  for part in str(spec).split("+"):
    part = part.strip()
    if not part:
      raise ValueError(f"maps spec {spec!r}: an empty part (two '+' in a row, or one at an end)")
    m = _WEIGHT.match(part)
    w = 1
    if m:
      part, w = m.group(1).strip(), int(m.group(2))
      if w < 1 or not part:
        raise ValueError(f"maps spec {spec!r}: a weight is a part's maps N >= 1 times over "
                         "(PART*N)")
    out.append((part, w))
  return out


def _join(parts: list[tuple[str, int]]) -> str:
  return "+".join(p if w == 1 else f"{p}*{w}" for p, w in parts)


def _gen_part(spec: str) -> range | None:
  m = _GEN.match(spec.strip())
  if m is None:
    if spec.strip().startswith("gen:"):
      raise ValueError(f"maps spec {spec!r}: expected gen:FIRST-LAST (seeds, inclusive)")
    return None
  a, b = int(m.group(1)), int(m.group(2))
  if b < a:
    raise ValueError(f"maps spec {spec!r}: the last seed is below the first")
  return range(a, b + 1)


def generated_seeds(spec: str) -> range | None:
  """The seeds of a spec's ``gen:A-B`` part (None when it has none)."""
  found = [r for r in (_gen_part(p) for p, _ in _parts(spec)) if r is not None]
  if len(found) > 1:
    raise ValueError(f"maps spec {spec!r}: at most one gen: part (join seed ranges into one)")
  return found[0] if found else None


def map_block(spec: str, k: int) -> str:
  """Block ``k`` of a stream of generated maps: ``gen:A-B`` moved on by k times its size (k=0:
  the spec itself), stepping past the held-out seeds, so that no block holds a held-out seed or
  a seed of another block. A spec with no ``gen:`` part is its own every block; in a spec of
  several parts only the ``gen:`` part moves."""
  from relay_mjx.maps.generate import HELDOUT_SEEDS
  seeds = generated_seeds(spec)
  if seeds is None or k == 0:
    return spec
  n = len(seeds)
  start = seeds.start + k * n
  if start + n > HELDOUT_SEEDS.start and seeds.start < HELDOUT_SEEDS.stop:
    start += len(HELDOUT_SEEDS) + n  # past the held-out range, clear of the block before it
  moved = f"gen:{start}-{start + n - 1}"
  return _join([(moved if _gen_part(p) is not None else p, w) for p, w in _parts(spec)])


def load_maps(spec: str) -> list[Layout]:
  """The maps of ``spec`` (see the module docstring); a clear error for a bad one."""
  spec = str(spec).strip()
  if not spec:
    raise ValueError("empty maps spec: give gen:FIRST-LAST, a folder of maps, or map names")
  generated_seeds(spec)  # at most one gen: part
  out: list[Layout] = []
  for part, w in _parts(spec):
    out += _load_part(part, spec) * w
  if len(out) > MAX_MAPS:
    raise ValueError(f"maps spec {spec!r}: {len(out)} maps, at most {MAX_MAPS}")
  return out


def _load_part(spec: str, whole: str) -> list[Layout]:
  from relay_mjx.maps.generate import HELDOUT_SEEDS, generate
  seeds = _gen_part(spec)
  if seeds is not None:
    held = [s for s in seeds if s in HELDOUT_SEEDS]
    if held:
      raise ValueError(f"maps spec {whole!r}: seeds {held[0]}-{held[-1]} are held out for "
                       f"evaluation ({HELDOUT_SEEDS.start}-{HELDOUT_SEEDS.stop - 1}); train on "
                       "other seeds")
    if len(seeds) > MAX_MAPS:
      raise ValueError(f"maps spec {whole!r}: {len(seeds)} maps, at most {MAX_MAPS}")
    return [generate(s) for s in seeds]
  if os.path.isdir(spec):
    files = sorted(f for f in os.listdir(spec) if f.endswith(".txt"))
    if not files:
      raise FileNotFoundError(f"{spec}: no *.txt maps in this folder")
    return [load_map(os.path.join(spec, f)) for f in files]
  return [load_map(s.strip()) for s in spec.split(",") if s.strip()]
