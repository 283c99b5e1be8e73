"""The affordance map A_t along a corridor: f_psi at the candidate push points of a few parcel poses.

  python benchmarks/affordance_map.py [--run results/policies/corridor_l2] [--lesson 2]
      [--poses 8] [--out results/affordance_map]

Parcel poses are spaced along the corridor's distance field (from the start zone to the goal
zone), each with the robot at the field's push point behind it; the picture shows the walls, each
parcel and its M candidates coloured by P(Effective Contact); the JSON beside it holds the
values, with provenance.
"""

from __future__ import annotations

import argparse
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from relay_mjx import provenance  # noqa: E402
from relay_mjx.agents.policy import load_policy  # noqa: E402
from relay_mjx.envs import lesson_config, make_env  # noqa: E402


def poses_along_corridor(env, n: int, seed: int = 0):
  """``n`` parcel positions evenly spaced along the corridor's start-to-goal path (the descent of
  the goal's field from the start zone, `CorridorEnv.start_path`), random yaws."""
  path = env.start_path()
  pick = np.linspace(0, len(path) - 1, n).round().astype(int)
  rng = np.random.default_rng(seed)
  return path[pick], rng.uniform(-0.4, 0.4, n)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--run", default="results/policies/corridor_l2")
  p.add_argument("--lesson", type=int, default=2)
  p.add_argument("--poses", type=int, default=8)
  p.add_argument("--out", default="results/affordance_map")
  a = p.parse_args(argv)
  pol = load_policy(a.run)
  cfg = pol.config
  env = make_env(cfg.env_kind, config=lesson_config(cfg.env_kind, cfg.env, a.lesson))
  xy, yaw = poses_along_corridor(env, a.poses)
  spec = env.spec
  # the observation with the robot behind the parcel, and the candidates in world xy (the
  # observation's vectors are in the env's frame) in the env's order, the affordance map's
  observe = jax.jit(env.push_ready_view)
  got = [observe(jnp.asarray(q, jnp.float32), jnp.float32(y)) for q, y in zip(xy, yaw)]
  obs = jnp.stack([g[0] for g in got])
  robot = np.stack([np.asarray(g[1]) for g in got])
  cand = np.stack([np.asarray(g[2]) for g in got])
  amap = np.asarray(jax.jit(pol.affordance_map)(obs)[0])

  import matplotlib
  from matplotlib.figure import Figure
  from matplotlib.patches import Polygon
  del matplotlib
  fig = Figure(figsize=(8, 6))
  ax = fig.subplots()
  lay = env.layout
  h, w = lay.shape
  ax.imshow(lay.walls, cmap="Greys", origin="upper", extent=(0, w * lay.cell, 0, h * lay.cell),
            alpha=0.6)
  half = spec.parcel_half
  corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
  for q, y in zip(xy, yaw):
    c, s = np.cos(y), np.sin(y)
    ax.add_patch(Polygon(q + corners @ np.array([[c, s], [-s, c]]), closed=True, fill=False,
                         ec="tab:brown", lw=1.2))
  sc = ax.scatter(cand[..., 0].ravel(), cand[..., 1].ravel(), c=amap.ravel(), cmap="RdYlGn",
                  vmin=0, vmax=1, s=18, edgecolors="k", linewidths=0.3)
  ax.scatter(robot[:, 0], robot[:, 1], marker="x", c="tab:blue", s=20, label="robot")
  fig.colorbar(sc, ax=ax, label="A_t: P(Effective Contact)")
  pad = 0.6
  ax.set_xlim(cand[..., 0].min() - pad, cand[..., 0].max() + pad)
  ax.set_ylim(cand[..., 1].min() - pad, cand[..., 1].max() + pad)
  ax.set_aspect("equal")
  ax.legend(loc="upper right")
  ax.set_title(f"affordance map along {os.path.basename(str(env.config.map))} "
               f"({os.path.basename(a.run.rstrip('/'))})")
  os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
  fig.savefig(a.out + ".png", dpi=120, bbox_inches="tight")
  provenance.write_json(a.out + ".json", dict(
      name="affordance_map", run=a.run, lesson=a.lesson, map=str(env.config.map),
      parcel_xy=xy.tolist(), parcel_yaw=yaw.tolist(), robot_xy=robot.tolist(),
      candidates_xy=cand.tolist(), affordance=amap.tolist(),
      **provenance.provenance(" ".join(["python", "benchmarks/affordance_map.py", *(argv or
                                                                                 sys.argv[1:])]))))
  print(f"wrote {a.out}.png and {a.out}.json")
  return 0


if __name__ == "__main__":
  sys.exit(main())
