"""Does the CPU profile learn? Trains a config with it on this machine's CPU and writes the
run's final evaluation and its whole eval curve to results/cpu_profile_NAME.json.

  python benchmarks/cpu_profile.py [--config room_l1] [--set KEY=VALUE ...] [--out FILE]

It runs what ``python train.py --config NAME`` runs on a machine without an accelerator (the
config, then `relay_mjx.training.config.CPU_PROFILE`, then any ``--set``), in
runs/cpu_profile_NAME (started over each time); nothing under results/policies is touched.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("JAX_PLATFORMS", "cpu")  # the profile is for a CPU, whatever is installed

from relay_mjx import provenance
from relay_mjx.training import config as C
from relay_mjx.training import loop


def main(argv=None) -> int:
  argv = sys.argv[1:] if argv is None else argv
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--config", default="room_l1", help="config name (default: room_l1)")
  p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                 help="override a field after the CPU profile (repeatable)")
  p.add_argument("--workdir", default=None, help="default: runs/cpu_profile_NAME")
  p.add_argument("--out", default=None, help="default: results/cpu_profile_NAME.json")
  a = p.parse_args(argv)
  cfg = C.load(a.config)
  profile = C.apply_cpu_profile(cfg)
  C.apply_overrides(cfg, a.set)
  name = f"cpu_profile_{a.config}"
  workdir = a.workdir or os.path.join("runs", name)
  out = a.out or os.path.join(C.REPO, "results", f"{name}.json")
  command = " ".join(["python", "benchmarks/cpu_profile.py"] + argv)
  load0 = os.getloadavg()  # other work on the machine slows the run: recorded beside it
  final = loop.train(cfg, workdir, command=command, overwrite=True)
  curve = loop._read_rows(os.path.join(workdir, "metrics.csv"))
  keys = ("env_steps", "grad_steps", "wall_time_s", "success", "return", "episodes", "confirm")
  curve = [{k: float(r[k]) for k in keys if r.get(k) not in (None, "")} for r in curve]
  above = next((r for r in curve if r["success"] > 0), None)
  final.update(name=name, config_name=a.config, profile=profile, overrides=a.set, curve=curve,
               first_eval_above_0=above, cpu_count=os.cpu_count(), load_avg_start=load0,
               load_avg_end=os.getloadavg())
  provenance.write_json(out, final)
  print(f"{name}: success {final['success']:.3f} over {final['episodes']} episodes after "
        f"{final['env_steps']:,} env steps, {final['wall_time_s']:.0f} s; first eval above 0: "
        + (f"{above['success']:.3f} at {above['env_steps']:,.0f} env steps, "
           f"{above['wall_time_s']:.0f} s" if above else "none") + f" -> {out}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
