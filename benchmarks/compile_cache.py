"""What the persistent compilation cache saves: the same short training run, twice, one cache.

  python benchmarks/compile_cache.py [--config room_l1] [--steps N] [--out results/compile_cache_cpu.json]

Runs ``python train.py --config C --set train.num_timesteps=N`` twice in fresh workdirs with one
fresh cache directory (``RELAY_MJX_XLA_CACHE``): the first run compiles and stores its programs,
the second loads them. Writes both runs' wall time, their first train call's time (``compile_s``
in eval.json: compile plus one call) and the time from start to the first train call's end.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from relay_mjx import compile_cache, provenance  # noqa: E402


def main() -> int:
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--config", default="room_l1")
  ap.add_argument("--steps", type=int, default=20_000, help="train.num_timesteps of each run")
  ap.add_argument("--out", default=os.path.join(ROOT, "results", "compile_cache_cpu.json"))
  a = ap.parse_args()
  prov = provenance.provenance(f"python benchmarks/compile_cache.py --config {a.config} "
                               f"--steps {a.steps}")
  tmp = tempfile.mkdtemp(prefix="relay_mjx_cache_bench_")
  env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION")}
  env[compile_cache.ENV] = os.path.join(tmp, "xla")
  runs = []
  try:
    for i in range(2):
      wd = os.path.join(tmp, f"run{i}")
      t = time.time()
      subprocess.run([sys.executable, "train.py", "--config", a.config, "--workdir", wd,
                      "--set", f"train.num_timesteps={a.steps}"], cwd=ROOT, env=env, check=True,
                     stdout=subprocess.DEVNULL)
      wall = time.time() - t
      with open(os.path.join(wd, "eval.json"), encoding="utf-8") as f:
        ev = json.load(f)
      runs.append(dict(process_wall_s=round(wall, 1), wall_time_s=round(ev["wall_time_s"], 1),
                       load_average_1min_after=round(os.getloadavg()[0], 2),
                       first_train_call_s=round(ev["compile_s"], 1),
                       cache_entries_after=compile_cache.entries(env[compile_cache.ENV])))
      print(f"run {i}: {runs[-1]}", flush=True)
  finally:
    shutil.rmtree(tmp, ignore_errors=True)
  cold, warm = runs
  provenance.write_json(a.out, dict(
      name="compile_cache", config=a.config, num_timesteps=a.steps, cold=cold, warm=warm,
      process_wall_saved_s=round(cold["process_wall_s"] - warm["process_wall_s"], 1),
      first_train_call_speedup=round(cold["first_train_call_s"] / warm["first_train_call_s"], 2),
      **prov))
  return 0


if __name__ == "__main__":
  sys.exit(main())
