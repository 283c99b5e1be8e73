"""The corridor skill's results in one file: seeds, learning curves, affordance metrics, transfer.

  python benchmarks/corridor_summary.py [--out results/corridor_summary]

Reads what the GPU runs wrote (nothing here is typed in): for each config and seed, the training
log's ``[eval]``/``[confirm]`` lines and its final line (the log is the program's own output; the
runs' eval.json files are copied under results/corridor_seeds/ where they came back, and seed 2's
did not), the published seed-0 result files, the pre-trained f_psi's metrics and the transfer
files of benchmarks/corridor_transfer.py. Writes ``OUT.json`` (per config: every seed's final
success with its 95% CI, env steps and wall time to the lesson-2 target, and their mean and
range; lesson 1 of each curriculum run; the transfer table) and ``OUT.png`` (lesson-2 success
vs env steps, one line per seed, the seeds' range shaded), and ``results/affordance.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from relay_mjx import provenance  # noqa: E402

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
RES = os.path.join(ROOT, "results")
LOGS = {  # (config, seed) -> training log, as the device calls wrote them
    ("corridor_l2", 0): "logs/corridor_l2_field_h100/log_1.txt",
    ("corridor_l2_noaff", 0): "logs/corridor_l2_field_h100/log_2.txt",
    ("corridor_l2", 1): "logs/corridor_l2_seeds_h100/corridor_l2_seed1.txt",
    ("corridor_l2_noaff", 1): "logs/corridor_l2_seeds_h100/corridor_l2_noaff_seed1.txt",
    ("corridor_l2", 2): "logs/corridor_l2_seeds_h100/corridor_l2_seed2.txt",
    ("corridor_l2_noaff", 2): "logs/corridor_l2_seeds_h100/corridor_l2_noaff_seed2.txt",
}
EVAL = re.compile(r"\[eval\] lesson (\d+) env_steps ([\d,]+) success ([\d.]+) .* wall (\d+)s")
CONFIRM = re.compile(r"\[confirm\] lesson (\d+) success ([\d.]+) over (\d+) episodes")
FINAL = re.compile(r"^(\S+): success ([\d.]+) \(95% CI ([\d.]+)-([\d.]+), (\d+) episodes\), "
                   r"([\d,]+) env steps, (\d+) s")


def parse_log(path: str) -> dict:
  evals, confirms, final = [], [], None
  with open(path, encoding="utf-8") as f:
    for line in f:
      if m := EVAL.search(line):
        evals.append(dict(lesson=int(m[1]), env_steps=int(m[2].replace(",", "")),
                          success=float(m[3]), wall_time_s=float(m[4])))
      elif m := CONFIRM.search(line):
        confirms.append(dict(lesson=int(m[1]), success=float(m[2]), episodes=int(m[3]),
                             env_steps=evals[-1]["env_steps"], wall_time_s=evals[-1]["wall_time_s"]))
      elif m := FINAL.search(line.strip()):
        final = dict(success=float(m[2]), success_ci95=[float(m[3]), float(m[4])],
                     episodes=int(m[5]), env_steps=int(m[6].replace(",", "")),
                     wall_time_s=float(m[7]))
  return dict(evals=evals, confirms=confirms, final=final)


def seed_row(name: str, seed: int) -> dict:
  log = parse_log(os.path.join(RES, LOGS[(name, seed)]))
  row = dict(seed=seed, log=os.path.join("results", LOGS[(name, seed)]), **(log["final"] or {}))
  if log["final"] is None:
    row["note"] = "the run did not end (no final line)"
  for lesson in (1, 2):
    ok = [c for c in log["confirms"] if c["lesson"] == lesson and c["success"] >= 0.9]
    row[f"lesson{lesson}_target"] = ok[0] if ok else None  # the confirmed 0.9 (1024 episodes)
  row["curve"] = log["evals"]
  src = (os.path.join(RES, f"{name}.json") if seed == 0 else
         os.path.join(RES, "corridor_seeds", f"{name}_seed{seed}.json"))
  if os.path.exists(src):  # the run's own result file: its numbers, not the log's rounding
    with open(src, encoding="utf-8") as f:
      rec = json.load(f)
    row.update({k: rec[k] for k in ("success", "success_ci95", "episodes", "env_steps",
                                    "wall_time_s")},
               result_file=os.path.relpath(src, ROOT), commit=rec.get("commit"),
               device=rec.get("device"), command=rec.get("command"))
  return row


def transfer_table() -> list[dict]:
  rows = {}
  for fname in ("ablations/world_frame/corridor_transfer.json", "corridor_transfer_aff.json",
                "corridor_transfer_noaff.json"):
    path = os.path.join(RES, fname)
    if not os.path.exists(path):
      continue
    with open(path, encoding="utf-8") as f:
      rec = json.load(f)
    for case in rec["cases"]:
      key = (case["map"], case["start_zone"], case["goal_zone"])
      row = rows.setdefault(key, dict(map=case["map"], start_zone=case["start_zone"],
                                      goal_zone=case["goal_zone"], split=case["split"]))
      for k, v in case.items():
        if isinstance(v, dict) and "success" in v:
          tag = k if "world_frame" not in k else "world_frame/" + os.path.basename(k)
          row[tag] = dict(success=v["success"], success_ci95=v["success_ci95"],
                          episodes=rec["episodes"], file=os.path.join("results", fname))
  return list(rows.values())


def plot(configs: dict, path: str) -> None:
  import matplotlib
  from matplotlib.figure import Figure
  del matplotlib
  fig = Figure(figsize=(6.4, 3.6))
  ax = fig.add_subplot()
  for (name, seeds), colour in zip(configs.items(), ("tab:blue", "tab:orange")):
    curves = []
    for s in seeds:
      # lesson 2 starts where lesson 1's target was confirmed
      x0 = s["lesson1_target"]["env_steps"] if s["lesson1_target"] else 0
      pts = [(0, 0.0)] + [(e["env_steps"] - x0, e["success"]) for e in s["curve"]
                          if e["lesson"] == 2]
      x, y = np.array(pts, dtype=float).T
      curves.append((x, y))
      ax.plot(x, y, color=colour, alpha=0.5, lw=1)
    grid = np.linspace(0, max(c[0].max() for c in curves), 50)
    ys = np.stack([np.interp(grid, x, y) for x, y in curves])
    ax.fill_between(grid, ys.min(0), ys.max(0), color=colour, alpha=0.2,
                    label=f"{name} ({len(seeds)} seeds)")
  ax.axhline(0.8, color="k", lw=0.8, ls="--", label="paper, with affordance (about 0.8)")
  ax.set_xlabel("env steps in lesson 2 (maze corridor)")
  ax.set_ylabel("eval success (256 episodes)")
  ax.set_ylim(-0.02, 1.02)
  ax.legend(loc="lower right")
  fig.tight_layout()
  fig.savefig(path, dpi=110)


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--out", default=os.path.join(RES, "corridor_summary"))
  a = p.parse_args(argv)
  configs = {}
  for name in ("corridor_l2", "corridor_l2_noaff"):
    configs[name] = [seed_row(name, s) for s in (0, 1, 2) if (name, s) in LOGS]
  summary = {}
  for name, seeds in configs.items():
    done = [s for s in seeds if "success" in s]
    succ = [s["success"] for s in done]
    t2 = [s["lesson2_target"] for s in done if s["lesson2_target"]]
    summary[name] = dict(
        seeds=[{k: v for k, v in s.items() if k != "curve"} for s in seeds],
        success_mean=float(np.mean(succ)) if succ else None,
        success_range=[float(min(succ)), float(max(succ))] if succ else None,
        lesson2_target_env_steps=[t["env_steps"] for t in t2],
        lesson2_target_wall_time_s=[t["wall_time_s"] for t in t2])
  aff_path = os.path.join(RES, "corridor_l2_affordance.json")
  with open(aff_path, encoding="utf-8") as f:
    aff = json.load(f)
  affordance = {k: aff[k] for k in ("accuracy", "balanced_accuracy", "roc_auc", "held_out",
                                    "held_out_touching", "train", "harvest", "horizon", "margin",
                                    "harvest_lesson", "commit", "device", "command")
                if k in aff}
  affordance["source"] = os.path.relpath(aff_path, ROOT)
  prov = provenance.provenance(" ".join(["python", "benchmarks/corridor_summary.py"] + (
      argv if argv is not None else sys.argv[1:])))
  provenance.write_json(os.path.join(RES, "affordance.json"),
                        dict(name="affordance", **affordance, summarised_by=prov))
  provenance.write_json(a.out + ".json", dict(name="corridor_summary", configs=summary,
                                              transfer=transfer_table(), **prov))
  plot(configs, a.out + ".png")
  for name, s in summary.items():
    print(f"{name}: success {[round(x['success'], 3) for x in s['seeds'] if 'success' in x]} "
          f"lesson-2 target at {s['lesson2_target_env_steps']} env steps")
  return 0


if __name__ == "__main__":
  sys.exit(main())
