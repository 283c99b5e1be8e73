"""results/perf.json: the headline performance figures, each taken from its latest result file.

  python benchmarks/perf_summary.py

Each figure carries the file it came from and that file's device, commit and command; a figure
no run has measured yet is null with the reason, never a guess.
"""

from __future__ import annotations

import glob
import json
import os
import sys

from relay_mjx import provenance

RES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "results")


def _load(name):
  path = os.path.join(RES, name)
  if not os.path.exists(path):
    return None, path
  with open(path, encoding="utf-8") as f:
    return json.load(f), path


def _src(r, path):
  return dict(file=os.path.relpath(path, os.path.join(RES, "..")), device=r.get("device"),
              commit=r.get("commit"), command=r.get("command"))


def main() -> int:
  out = {}
  thr, p = _load("env_throughput_gpu.json")
  if thr and "corridor" in thr.get("envs", {}):
    e = thr["envs"]["corridor"]
    out["corridor_physics_steps_per_s"] = dict(value=e["best"]["physics_steps_per_s"],
                                               batch=e["best"]["batch"], **_src(thr, p))
    out["corridor_vs_mujoco_cpu_ratio"] = dict(value=e["mjx_over_c_all_threads"],
                                               c_threads=e["c_best"]["all_threads"]["threads"],
                                               **_src(thr, p))
  else:
    out["corridor_physics_steps_per_s"] = dict(value=None, why="no GPU throughput run yet")
    out["corridor_vs_mujoco_cpu_ratio"] = dict(value=None, why="no GPU throughput run yet")
  sac = sorted(glob.glob(os.path.join(RES, "sac_throughput_gpu.json")))
  if sac:
    r, p = _load(os.path.basename(sac[0]))
    out["sac_vs_brax_sps_ratio"] = dict(value=r.get("ratio"), **_src(r, p))
  else:
    out["sac_vs_brax_sps_ratio"] = dict(value=None, why="no GPU run of benchmarks/sac_throughput.py yet")
  for name in ("room_l1", "room_l3"):
    r, p = _load(f"{name}.json")
    key = f"{name}_time_to_success_s"
    if r is None:
      out[key] = dict(value=None, why=f"no {name} run yet")
      continue
    first = r.get("first_success_at_target")
    out[key] = dict(value=None if first is None else first["wall_time_s"],
                    target=r["config"]["train"]["target_success"],
                    init_from=r["config"].get("init_from") or None,
                    compile_s=r.get("compile_s"),
                    **({} if first else {"why": "the run never reached its target"}),
                    **_src(r, p))
  provenance.write_json(os.path.join(RES, "perf.json"), dict(
      name="perf", figures=out, **provenance.provenance("python benchmarks/perf_summary.py")))
  print(json.dumps(out, indent=1))
  return 0


if __name__ == "__main__":
  sys.exit(main())
