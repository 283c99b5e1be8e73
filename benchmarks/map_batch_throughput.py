"""The cost of maps as data: one env over a batch of generated maps against the single-map env.

    python benchmarks/map_batch_throughput.py [--kind room|corridor] [--maps gen:0-255]
        [--batches 512,4096,16384] [--steps N] [--out results/map_batch_throughput_<device>.json]

Both envs run the same task of the same kind (room lesson 3 on every room leg of each map's
relay, ``relay_legs``; corridor lesson 2 on every corridor leg), the same scene config, the same
batch sizes, with the method of ``benchmarks/env_throughput.py`` (``measure_mjx``: a
``jax.lax.scan`` of ``--steps`` vmapped ``env.step`` calls in one AOT-compiled jit, random
actions held per env, median of repeated calls from the same reset states). The single-map env
is the batch's first map alone (a batch of one map: static walls, no wall pool); the multi-map
env draws a map per env at reset, looks up fields by (map, goal) and sets each env's wall boxes
into its physics model; its map arrays are an argument of the jitted rollout (`Env.params`, as
the learner's steps take them), the single-map env's are constants. ``ratio`` is the multi-map
step's time over the single-map step's at the same batch (the issue's bar: at most 1.5).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from env_throughput import make_rollout, measure_mjx, platform_name  # noqa: E402

from relay_mjx import provenance  # noqa: E402
from relay_mjx.envs import make_env  # noqa: E402
from relay_mjx.maps.sets import load_maps  # noqa: E402


def _env(kind: str, layouts):
  lesson = 3 if kind == "room" else 2
  if len(layouts) == 1:
    return make_env(kind, map=layouts[0], lesson=lesson, relay_legs=True)
  from relay_mjx.envs import default_config
  from relay_mjx.envs.corridor import CorridorEnv
  from relay_mjx.envs.room import RoomEnv
  cfg = default_config(kind, lesson)
  cfg.lesson = lesson
  cfg.relay_legs = True
  return (RoomEnv if kind == "room" else CorridorEnv)(cfg, layouts=layouts)


def main(argv=None) -> dict:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--kind", default="room", choices=("room", "corridor"))
  p.add_argument("--maps", default="gen:0-255")
  p.add_argument("--batches", default=None, help="comma-separated batch sizes")
  p.add_argument("--steps", type=int, default=None)
  p.add_argument("--min-time", type=float, default=1.0)
  p.add_argument("--out", default=None)
  a = p.parse_args(argv)
  plat = platform_name()
  gpu = plat != "cpu"
  batches = [int(b) for b in (a.batches or ("512,4096,16384" if gpu else "16,64")).split(",")]
  steps = a.steps or (50 if gpu else 5)
  out = a.out or f"results/map_batch_throughput_{plat}_{a.kind}.json"
  t = time.time()
  layouts = load_maps(a.maps)
  envs = dict(single_map=_env(a.kind, layouts[:1]), map_batch=_env(a.kind, layouts))
  build_s = time.time() - t
  rows = []
  prov = provenance.provenance(" ".join(["python benchmarks/map_batch_throughput.py"]
                                        + (argv if argv is not None else sys.argv[1:])))
  payload = dict(name="map_batch_throughput", kind=a.kind, maps=a.maps,
                 num_maps=envs["map_batch"].num_maps, grid=list(envs["map_batch"].layout.shape),
                 wall_slots=int(envs["map_batch"]._wall_slots), steps=steps, build_s=build_s,
                 rows=rows, method=__doc__.split("\n\n", 2)[2].strip(), **prov)
  for b in batches:
    row = dict(batch=b)
    for name, env in envs.items():
      state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), b))
      action = jax.random.uniform(jax.random.PRNGKey(1), (b, 2), minval=-1.0, maxval=1.0)
      r, final = measure_mjx(env, make_rollout(env, steps), state, action, b, steps, a.min_time)
      r["finite"] = bool(jnp.all(jnp.isfinite(final.obs)))
      row[name] = r
      print(f"[map_batch] {a.kind} batch {b} {name}: {r['env_steps_per_s']:,.0f} env steps/s "
            f"(compile {r['compile_s']:.1f} s)", flush=True)
    row["ratio"] = row["map_batch"]["wall_s"] / row["single_map"]["wall_s"]
    rows.append(row)
    provenance.write_json(out, payload)  # after every batch: a run cut short keeps what it has
  print(f"[map_batch] ratios (multi-map / single-map step time): "
        + ", ".join(f"{r['batch']}: {r['ratio']:.2f}" for r in rows) + f" -> {out}")
  return payload


if __name__ == "__main__":
  main()
