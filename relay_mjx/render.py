"""Top-down matplotlib pictures of maps, fields and episodes, learning-curve plots, and MuJoCo
frames of an episode (`mujoco.Renderer`; ``MUJOCO_GL=egl`` renders headless) saved as a GIF.

Importing this module changes no matplotlib backend (a notebook keeps its inline figures; with
no display, matplotlib picks a non-interactive backend by itself). Episodes are drawn from a
rollout computed batched and jitted (`relay_mjx.relay.run.trace_relay`), never stepped from
Python.
"""

from __future__ import annotations

import copy
import csv

import matplotlib.pyplot as plt
import numpy as np

ROBOT_COLORS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive",
                "tab:cyan", "tab:gray", "tab:red", "black")
SKILL_STYLE = {"room": "-", "corridor": "--", "standby": ":"}  # line style of a robot's path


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
  c = _read_curve(csv_path)
  steps, wall, succ = c["env_steps"], c["wall_time_s"], c["success"]
  lo, hi = c["success_ci95_low"], c["success_ci95_high"]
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


def _read_curve(csv_path: str) -> dict[str, np.ndarray]:
  with open(csv_path, encoding="utf-8") as f:
    rows = list(csv.DictReader(f))
  return {k: np.array([float(r[k]) for r in rows]) for k in (
      "env_steps", "wall_time_s", "success", "success_ci95_low", "success_ci95_high")}


def plot_learning_curves(panels, png_path: str | None = None):
  """Eval success vs env steps, one panel per skill, several runs per panel.

  ``panels``: a list of ``(title, [(label, csv_path), ...], reference)``; ``reference`` is the
  paper's figure drawn beside the curves: None, a band ``(lo, hi)`` or a list of
  ``(value, label)`` lines. Returns the figure (saved to ``png_path`` if given, then closed)."""
  fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.3), squeeze=False)
  for ax, (title, runs, ref) in zip(axes[0], panels):
    if isinstance(ref, tuple):
      ax.axhspan(*ref, color="0.85", zorder=0, label=f"paper ({ref[0]:g}-{ref[1]:g})")
    for value, label in (ref if isinstance(ref, list) else []):
      ax.axhline(value, color="k", lw=0.8, ls="--")
      ax.annotate(label, (0.02, value), xycoords=("axes fraction", "data"), fontsize=7,
                  va="bottom")
    for label, path in runs:
      c = _read_curve(path)
      x = c["env_steps"] / 1e6
      ax.plot(x, c["success"], "-o", ms=2.5 if len(x) > 1 else 6, label=label)
      ax.fill_between(x, c["success_ci95_low"], c["success_ci95_high"], alpha=0.2)
    ax.set_xlim(left=0)
    ax.set_xlabel("env steps (millions)")
    ax.set_ylabel("eval success")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    _grid_and_legend(ax, "lower right")
  return _saved(fig, png_path)


def _grid_and_legend(ax, where: str):
  ax.grid(alpha=0.3)
  ax.legend(fontsize=7, loc=where)


def _saved(fig, png_path: str | None):
  """``fig`` laid out, saved to ``png_path`` (then closed) if given; returned."""
  fig.tight_layout()
  if png_path:
    fig.savefig(png_path, dpi=110)
    plt.close(fig)
  return fig


def plot_scaling(rows, budget_s: float, title: str, png_path: str | None = None):
  """Time to a confirmed success against the number of parallel envs: ``rows`` are
  ``(num_envs, median seconds or None, seeds reached, seeds run, how its unreached points
  ended, the unreached seeds' median last wall time without a confirmed success or None)``. A
  setting no seed reached is an x at that time (its time to success is at least that), or at
  ``budget_s`` (the training budget) where it is unknown, labelled with how its runs ended.
  ``title`` is wrapped to the figure's width. Returns the figure (saved to ``png_path`` if
  given, then closed)."""
  import textwrap
  rows = sorted(rows, key=lambda r: r[0])
  lines = [w for part in title.split("\n") for w in textwrap.wrap(part, 64) or [""]]
  fig, ax = plt.subplots(figsize=(5.0, 3.0 + 0.17 * len(lines)))
  hit = [(r[0], r[1]) for r in rows if r[1] is not None]
  if hit:
    ax.plot(*zip(*hit), "-o", label="median time to success (seeds that reached it)")

  def missed_at(r):
    return r[5] if r[5] is not None else budget_s
  miss = [r for r in rows if r[1] is None]
  if miss:
    known = all(r[5] is not None for r in miss)
    ax.plot([r[0] for r in miss], [missed_at(r) for r in miss], "x", ms=9, color="C3",
            label="not reached: at least this long" if known
            else f"not reached (drawn at the {budget_s:.0f} s training budget where unknown)")
  for r in rows:
    n, t, reached, run, ended, _ = r
    note = f"{reached}/{run} seeds" + ("" if t is not None else f" ({ended})")
    ax.annotate(note, (n, t if t is not None else missed_at(r)), fontsize=7,
                xytext=(4, 4), textcoords="offset points")
  ax.set_xscale("log", base=2)
  ax.set_xticks([r[0] for r in rows], [f"{r[0]:,}" for r in rows])
  ax.set_xlim(rows[0][0] / 1.5, rows[-1][0] * 2.5)  # room for the last point's label
  ax.set_xlabel("parallel envs (sac.num_envs)")
  ax.set_ylabel("time to a confirmed success (s)")
  ax.set_ylim(bottom=0, top=1.2 * max([t for _, t in hit] + [missed_at(r) for r in miss]
                                      or [budget_s]))
  ax.set_title("\n".join(lines), fontsize=8)
  _grid_and_legend(ax, "lower left")
  return _saved(fig, png_path)


def _drawn_steps(trace: dict, episode: int) -> int:
  """Steps of ``episode`` worth drawing: up to and including the delivering step."""
  done = trace["delivered"][episode]
  return int((~np.concatenate([[False], done[:-1]])).sum())


def relay_segments(trace: dict, route, episode: int = 0):
  """Per robot, the runs of consecutive steps it spent in one skill: a list of
  (robot, skill, (n, 2) xy) with skill "room", "corridor", "standby" or "hold"; and the
  handovers: a list of (step, xy of the parcel, leg it entered)."""
  from relay_mjx.relay import coordinator as C
  leg, roles = trace["leg"][episode], trace["roles"][episode]
  xy = trace["robots_xy"][episode]
  n = _drawn_steps(trace, episode)
  skills = np.array([[route.legs[k].skill if r == C.ACTIVE else
                      "standby" if r == C.STANDBY else "hold" for r in roles[t]]
                     for t, k in enumerate(leg)])
  segs = []
  for i in range(xy.shape[1]):
    t = 0
    while t < n:
      u = t
      while u + 1 < n and skills[u + 1, i] == skills[t, i]:
        u += 1
      segs.append((i, str(skills[t, i]), xy[t:min(u + 2, n), i]))
      t = u + 1
  change = np.nonzero(np.diff(leg[:n]))[0] + 1
  hand = [(int(t), trace["parcel_xy"][episode][t], int(leg[t])) for t in change]
  return segs, hand


def plot_relay(layout, trace: dict, route, episode: int = 0, ax=None, title=None):
  """One relay episode from above: the parcel's path, each robot's path coloured by robot and
  styled by skill (room solid, corridor dashed, standby dotted, holding faint), handovers as
  crosses numbered by the leg they start."""
  ax = plot_layout(layout, ax, title=title)
  segs, hand = relay_segments(trace, route, episode)
  p = trace["parcel_xy"][episode]
  n = _drawn_steps(trace, episode)
  ax.plot(p[:n, 0], p[:n, 1], "-", color="orange", lw=3, alpha=0.8, label="parcel")
  seen = set()
  for i, skill, xy in segs:
    lab = None
    if skill not in seen:
      seen.add(skill)
      lab = skill
    c = ROBOT_COLORS[i % len(ROBOT_COLORS)]
    if skill == "hold":
      ax.plot(xy[:, 0], xy[:, 1], "-", color=c, lw=0.8, alpha=0.35)
    else:
      ax.plot(xy[:, 0], xy[:, 1], SKILL_STYLE[skill], color=c, lw=1.6,
              label=f"{skill} (line style)" if lab else None)
  for t, xy, k in hand:
    ax.plot(*xy, "x", color="red", ms=10, mew=2.5)
    ax.annotate(f"leg {k}, t={t}", xy, xytext=(4, 4), textcoords="offset points", fontsize=7,
                color="red")
  for i in range(trace["robots_xy"].shape[2]):
    ax.plot([], [], "o", color=ROBOT_COLORS[i % len(ROBOT_COLORS)], label=f"robot {i}")
  ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.7)
  return ax


def render_frames(scene, qpos: np.ndarray, every: int = 4, height: int = 240,
                  width: int | None = None) -> list[np.ndarray]:
  """Top-down RGB frames (``mujoco.Renderer``) of the scene at ``qpos[::every]`` ((T, nq))."""
  import mujoco
  m = copy.deepcopy(scene.mj_model)
  m.vis.headlight.ambient[:] = 0.5
  m.vis.headlight.diffuse[:] = 0.6
  for i, (ax, _) in enumerate(scene.robot_qpos):  # robots in the pictures' colours
    body = int(m.jnt_bodyid[np.nonzero(m.jnt_qposadr == ax)[0][0]])
    rgba = matplotlib_rgba(ROBOT_COLORS[i % len(ROBOT_COLORS)])
    m.geom_rgba[m.geom_bodyid == body] = rgba
  d = mujoco.MjData(m)
  lo, hi = _floor_extent(m)
  width = width or int(round(height * (hi[0] - lo[0]) / max(hi[1] - lo[1], 1e-6)))
  width = max(16, min(width, 4 * height))
  m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), width)
  m.vis.global_.offheight = max(int(m.vis.global_.offheight), height)
  cam = mujoco.MjvCamera()
  cam.type = mujoco.mjtCamera.mjCAMERA_FREE
  cam.lookat[:] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0]
  cam.elevation, cam.azimuth = -90.0, 90.0
  cam.distance = float(max(hi[1] - lo[1], (hi[0] - lo[0]) * height / width)) * 1.25
  frames = []
  with mujoco.Renderer(m, height, width) as r:
    for q in qpos[::every]:
      d.qpos[:] = q
      mujoco.mj_forward(m, d)
      r.update_scene(d, camera=cam)
      frames.append(r.render().copy())
  return frames


def matplotlib_rgba(color) -> np.ndarray:
  from matplotlib.colors import to_rgba
  return np.asarray(to_rgba(color), np.float32)


def _floor_extent(m):
  """(lo, hi) xy of the static (wall) geoms: the map's extent."""
  static = m.geom_bodyid == 0
  c, s = m.geom_pos[static, :2], m.geom_size[static, :2]
  return (c - s).min(0), (c + s).max(0)


def save_gif(frames: list[np.ndarray], path: str, fps: int = 10) -> str:
  """Frames -> an animated GIF (Pillow, which matplotlib already needs)."""
  from PIL import Image
  imgs = [Image.fromarray(f) for f in frames]
  imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0,
               optimize=True)
  return path
