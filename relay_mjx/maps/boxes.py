"""Wall cells merged into few axis-aligned boxes for the MJCF scene."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from relay_mjx.maps.layout import Layout


def merge_rectangles(mask: np.ndarray, max_cells: int = 0) -> list[tuple[int, int, int, int]]:
  """Greedy cover of ``mask`` by disjoint rectangles ``(row, col, height, width)``.

  Scans row-major; each uncovered cell grows right as far as it can, then down while the whole
  run stays inside the mask. Not minimal, but exact (covers every True cell, nothing else) and
  within a small factor of the minimum on grid maps. ``max_cells > 0`` caps both sides.
  """
  cap = max_cells if max_cells > 0 else 1 << 30
  mask = np.asarray(mask, bool)
  covered = np.zeros_like(mask)
  h, w = mask.shape
  rects = []
  for r in range(h):
    for c in range(w):
      if not mask[r, c] or covered[r, c]:
        continue
      c1 = c
      while c1 + 1 < w and c1 + 1 - c < cap and mask[r, c1 + 1] and not covered[r, c1 + 1]:
        c1 += 1
      r1 = r
      while (r1 + 1 < h and r1 + 1 - r < cap and mask[r1 + 1, c:c1 + 1].all()
             and not covered[r1 + 1, c:c1 + 1].any()):
        r1 += 1
      covered[r:r1 + 1, c:c1 + 1] = True
      rects.append((r, c, r1 - r + 1, c1 - c + 1))
  return rects


def wall_boxes(layout: Layout, margin_cells: int = 1, max_cells: int = 0) -> np.ndarray:
  """(n, 4) wall boxes ``(cx, cy, half_x, half_y)`` in world metres.

  The grid is padded by ``margin_cells`` of wall (everything outside is wall). Wall cells are
  merged greedily over the whole wall mask, then only boxes that touch a cell next to floor are
  kept: deep wall blocks can never be touched, and every box costs collision work each step.

  ``max_cells > 0`` instead merges only the wall cells next to floor, in pieces of at most
  ``max_cells`` cells a side. More boxes, but each with a small bounding sphere, which is what
  MJX's ``max_geom_pairs`` broadphase ranks pairs by (see sim.scene).
  """
  m = margin_cells
  walls = np.pad(layout.walls, m, constant_values=True)
  floor = ~walls
  near_floor = walls & ndimage.binary_dilation(floor, structure=np.ones((3, 3)))
  h = walls.shape[0]
  cell = layout.cell
  out = []
  rects = merge_rectangles(near_floor, max_cells) if max_cells > 0 else merge_rectangles(walls)
  for r, c, nh, nw in rects:
    if not near_floor[r:r + nh, c:c + nw].any():
      continue
    # padded (r, c) -> world: column c-m starts at x=(c-m)*cell; row r-m's top is y=(H-(r-m))*cell
    x0 = (c - m) * cell
    y_top = (h - m - (r - m)) * cell - m * cell
    out.append((x0 + 0.5 * nw * cell, y_top - 0.5 * nh * cell, 0.5 * nw * cell, 0.5 * nh * cell))
  return np.asarray(out, dtype=np.float64).reshape(-1, 4)
