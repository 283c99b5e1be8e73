"""Dijkstra distance fields (numpy/scipy, once per map and goal) and their jnp lookup.

A field holds, at every cell centre, the 8-connected shortest-path length (metres) from that cell
to the nearest goal cell through the free grid, where free means at least ``clearance`` metres
from every wall (walls inflated by the parcel's clearance). Diagonal moves may not cut a corner.

Cells off the free graph still get finite values, so that bilinear lookups and their gradients
stay finite and point somewhere sensible:

- a wall or inflated cell next to reachable space: the value of its nearest reachable cell plus
  ``slope`` times the distance to it (a ramp that sends the gradient back into free space);
- floor that no path connects to the goal: ``UNREACHABLE`` (large and finite).

Lookups (`lookup`, `direction`) are pure jnp and differentiable: the move direction is
``-jax.grad`` of the bilinear lookup.
"""

from __future__ import annotations

import numpy as np
import jax
import jax.numpy as jnp
from flax import struct
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from relay_mjx.maps.layout import Layout

UNREACHABLE = 1.0e3  # metres; finite so that lookups and gradients stay finite
_STEPS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def free_mask(layout: Layout, clearance: float) -> np.ndarray:
  """(H, W) bool: floor cells at least ``clearance`` metres from every wall."""
  # `clearance()` is 0 on wall cells, so without `~walls` a clearance of 0 made walls free and
  # paths ran through them.
  return ~layout.walls & (layout.clearance() >= clearance - 1e-9)


def grid_graph(free: np.ndarray, cell: float):
  """The 8-connected graph over ``free`` cells as a scipy sparse matrix (edge lengths in metres).

  Node index = row * W + col. A diagonal edge needs both orthogonal neighbours free (no corner
  cutting through a wall).
  """
  h, w = free.shape
  rows, cols, lens = [], [], []
  idx = np.arange(h * w).reshape(h, w)
  for dr, dc in _STEPS:
    src = free.copy()
    # shift masks: destination (r+dr, c+dc) must be inside and free
    dst_ok = np.zeros_like(free)
    r0, r1 = max(0, -dr), min(h, h - dr)
    c0, c1 = max(0, -dc), min(w, w - dc)
    dst_ok[r0:r1, c0:c1] = free[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
    ok = src & dst_ok
    if dr and dc:  # diagonal: both orthogonal neighbours free
      orth_r = np.zeros_like(free)
      orth_r[r0:r1, :] = free[r0 + dr:r1 + dr, :]
      orth_c = np.zeros_like(free)
      orth_c[:, c0:c1] = free[:, c0 + dc:c1 + dc]
      ok &= orth_r & orth_c
    r, c = np.nonzero(ok)
    rows.append(idx[r, c])
    cols.append(idx[r + dr, c + dc])
    lens.append(np.full(r.shape, cell * (np.sqrt(2.0) if dr and dc else 1.0)))
  rows, cols, lens = map(np.concatenate, (rows, cols, lens))
  return coo_matrix((lens, (rows, cols)), shape=(h * w, h * w)).tocsr()


def grid_distance(layout: Layout, goal_cells: np.ndarray, clearance: float) -> np.ndarray:
  """(H, W) shortest-path length to the nearest goal cell; ``inf`` where unreachable or not free.

  Goal cells count as free even where they lack clearance (a handover zone may touch a wall).
  """
  goal_cells = np.asarray(goal_cells, dtype=int).reshape(-1, 2)
  if goal_cells.size == 0:
    raise ValueError("grid_distance needs at least one goal cell")
  free = free_mask(layout, clearance)
  free[goal_cells[:, 0], goal_cells[:, 1]] = ~layout.walls[goal_cells[:, 0], goal_cells[:, 1]]
  h, w = free.shape
  graph = grid_graph(free, layout.cell)
  src = goal_cells[:, 0] * w + goal_cells[:, 1]
  d = dijkstra(graph, directed=False, indices=src, min_only=True).reshape(h, w)
  d[~free] = np.inf
  return d


def extend_field(layout: Layout, d: np.ndarray, slope: float = 2.0) -> np.ndarray:
  """Fills the non-finite cells of a distance grid as described in the module docstring."""
  reach = np.isfinite(d)
  if not reach.any():
    raise ValueError(f"{layout.source}: the goal reaches no free cell")
  dist, (ir, ic) = ndimage.distance_transform_edt(~reach, return_indices=True)
  out = np.where(reach, d, d[ir, ic] + slope * dist * layout.cell)
  # floor components that hold no reachable cell are unreachable, not a ramp
  lab, _ = ndimage.label(~layout.walls, structure=np.ones((3, 3)))
  connected = np.unique(lab[reach])
  dead = (~layout.walls) & ~np.isin(lab, connected)
  return np.where(dead, UNREACHABLE, np.minimum(out, UNREACHABLE)).astype(np.float32)


def distance_field(layout: Layout, goal_cells: np.ndarray, clearance: float,
                   slope: float = 2.0) -> np.ndarray:
  """(H, W) float32 finite distance field to ``goal_cells`` (see module docstring)."""
  return extend_field(layout, grid_distance(layout, goal_cells, clearance), slope)


@struct.dataclass
class MapFields:
  """Everything per-map that the envs look up at run time, as jax arrays (data, not code)."""

  dist: jax.Array  # (G, H, W) float32 distance fields, one per goal (metres)
  clearance: jax.Array  # (H, W) float32 distance from cell centre to the nearest wall (metres)
  occupancy: jax.Array  # (H, W) float32, 1 on wall cells
  cell: jax.Array  # () float32 cell size (metres)


def make_fields(layout: Layout, goals: list[np.ndarray], clearance: float,
                slope: float = 2.0) -> MapFields:
  """Precomputes the fields of ``layout`` for each goal (an (n, 2) array of goal cells)."""
  dist = np.stack([distance_field(layout, g, clearance, slope) for g in goals])
  return MapFields(
      dist=jnp.asarray(dist),
      clearance=jnp.asarray(_signed_clearance(layout), jnp.float32),
      occupancy=jnp.asarray(layout.walls, jnp.float32),
      cell=jnp.asarray(layout.cell, jnp.float32))


def _signed_clearance(layout: Layout) -> np.ndarray:
  """Distance to the nearest wall boundary on floor cells, minus the depth into the wall on walls.

  Signed so that the bilinear lookup is continuous across a wall face and its gradient points
  out of walls.
  """
  out = layout.clearance()
  padded_walls = np.pad(layout.walls, 1, constant_values=True)
  depth = ndimage.distance_transform_edt(padded_walls)[1:-1, 1:-1] * layout.cell
  return np.where(layout.walls, -(depth - 0.5 * layout.cell), out)


def lookup(grid: jax.Array, cell: jax.Array, xy: jax.Array, idx: tuple = ()) -> jax.Array:
  """Bilinear interpolation of a cell-centred ``grid`` (H, W) at world points ``xy`` (..., 2).

  ``idx`` indexes leading axes of a stacked grid (``grid[idx]`` is (H, W), e.g. ``(map, goal)``
  into a (M, G, H, W) map batch); it is applied in the same gather as the four corners, so a
  batch of maps is never sliced into per-env copies. Points outside the grid take the value at
  the nearest edge (the clamp makes the gradient zero there, never NaN).
  """
  h, w = grid.shape[-2:]
  if h < 2 or w < 2:
    lead = [(0, 0)] * (grid.ndim - 2)
    grid = jnp.pad(grid, lead + [(0, max(0, 2 - h)), (0, max(0, 2 - w))], mode="edge")
    h, w = grid.shape[-2:]
  u = jnp.clip(xy[..., 0] / cell - 0.5, 0.0, w - 1.0)
  v = jnp.clip((h - 0.5) - xy[..., 1] / cell, 0.0, h - 1.0)
  c0 = jnp.clip(jnp.floor(u), 0, w - 2).astype(jnp.int32)
  r0 = jnp.clip(jnp.floor(v), 0, h - 2).astype(jnp.int32)
  fu, fv = u - c0, v - r0
  idx = tuple(idx)
  g00, g01 = grid[idx + (r0, c0)], grid[idx + (r0, c0 + 1)]
  g10, g11 = grid[idx + (r0 + 1, c0)], grid[idx + (r0 + 1, c0 + 1)]
  return (g00 * (1 - fu) * (1 - fv) + g01 * fu * (1 - fv) + g10 * (1 - fu) * fv + g11 * fu * fv)


def gradient(grid: jax.Array, cell: jax.Array, xy: jax.Array, idx: tuple = ()) -> jax.Array:
  """d lookup / d xy at points ``xy`` (..., 2), via ``jax.grad`` (``idx`` as in `lookup`)."""
  flat = xy.reshape(-1, 2)
  g = jax.vmap(jax.grad(lambda p: lookup(grid, cell, p, idx)))(flat)
  return g.reshape(xy.shape)


def direction(grid: jax.Array, cell: jax.Array, xy: jax.Array, eps: float = 1e-6,
              idx: tuple = ()) -> jax.Array:
  """Unit move direction ``-grad`` (zero where the field is flat), shape (..., 2)."""
  g = -gradient(grid, cell, xy, idx)
  n2 = jnp.sum(g * g, -1, keepdims=True)
  safe = jnp.where(n2 > eps * eps, n2, 1.0)
  return jnp.where(n2 > eps * eps, g / jnp.sqrt(safe), 0.0)


def descent_path(dist: np.ndarray, layout, start_xy) -> np.ndarray:
  """(n, 2) cell centres of the steepest descent of field ``dist`` (H, W) over 8-connected
  cells from the cell holding ``start_xy``, to where it stops falling (the goal)."""
  h, w = dist.shape
  path = [tuple(layout.xy_to_cell(start_xy))]
  for _ in range(h * w):
    r, c = path[-1]
    nb = [(r + i, c + j) for i in (-1, 0, 1) for j in (-1, 0, 1)
          if (i or j) and 0 <= r + i < h and 0 <= c + j < w]
    best = min(nb, key=lambda q: dist[q])
    if dist[best] >= dist[r, c]:
      break
    path.append(best)
  return layout.cell_center(np.asarray(path))
