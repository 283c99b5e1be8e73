"""Top-down matplotlib pictures of maps, fields and episodes, and learning-curve plots."""

from __future__ import annotations

import csv

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_layout(layout, ax=None, field=None, title=None):
  """The map (walls dark, corridors tinted, zones hatched), optionally over a distance field."""
  ax = ax or plt.gca()
  h, w = layout.shape
  ext = (0, w * layout.cell, 0, h * layout.cell)
  if field is not None:
    f = np.where(np.asarray(field) >= 1e3, np.nan, np.asarray(field))
    ax.imshow(f, extent=ext, origin="upper", cmap="viridis", alpha=0.9)
  img = np.ones((h, w, 4))
  img[..., 3] = 0
  img[layout.walls] = (0.2, 0.2, 0.25, 1)
  img[(layout.region == 2) & ~layout.walls & (field is None)] = (0.85, 0.9, 1.0, 1)
  img[layout.handover_zone >= 0] = (0.6, 0.9, 0.6, 1 if field is None else 0.5)
  ax.imshow(img, extent=ext, origin="upper")
  if layout.parcel_start is not None:
    ax.plot(*layout.parcel_start, "s", color="orange", ms=8, label="P")
  if layout.target is not None:
    ax.plot(*layout.target, "*", color="red", ms=12, label="T")
  for i, xy in layout.robot_starts.items():
    ax.plot(*xy, "o", color="tab:blue", ms=6)
    ax.annotate(str(i), xy, color="white", ha="center", va="center", fontsize=6)
  ax.set_aspect("equal")
  if title:
    ax.set_title(title)
  return ax


def plot_trajectory(ax, parcel_xy, robot_xy, **kw):
  ax.plot(parcel_xy[:, 0], parcel_xy[:, 1], "-", color="orange", lw=2, **kw)
  ax.plot(robot_xy[:, 0], robot_xy[:, 1], "--", color="tab:blue", lw=1)
  return ax


def plot_curve(csv_path: str, png_path: str, title: str = "") -> str:
  """Success vs env steps and vs wall time from a metrics.csv (like the paper's Fig. 2)."""
  with open(csv_path, encoding="utf-8") as f:
    rows = list(csv.DictReader(f))
  steps = np.array([float(r["env_steps"]) for r in rows])
  wall = np.array([float(r["wall_time_s"]) for r in rows])
  succ = np.array([float(r["success"]) for r in rows])
  lo = np.array([float(r["success_ci95_low"]) for r in rows])
  hi = np.array([float(r["success_ci95_high"]) for r in rows])
  fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
  for ax, x, label in ((axes[0], steps, "env steps"), (axes[1], wall, "wall time (s)")):
    ax.plot(x, succ, "-o", ms=3)
    ax.fill_between(x, lo, hi, alpha=0.25)
    ax.set_xlabel(label)
    ax.set_ylabel("eval success")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
  fig.suptitle(title)
  fig.tight_layout()
  fig.savefig(png_path, dpi=110)
  plt.close(fig)
  return png_path
