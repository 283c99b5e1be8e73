"""What a higher ``train.eval_gate`` would have saved: a replay of recorded time-to-success runs.

  python benchmarks/eval_gate_replay.py [--gates 0.5,0.6,0.7,0.8,0.9] [FILES...]
      [--out results/eval_gate_replay.json]

FILES: benchmarks/time_to_success.py result files (default: every
``results/time_to_success_*_gpu*.json``). Evaluations use keys of their own and change nothing
the training does, so a run with a higher gate trains exactly as the recorded one and only
skips some of its evals: those whose window of training episodes (the eval row's
``train_success``, what the gate read) succeeded less often than the gate. Their time (an
eval ends at its row's wall time; it started when the train call at the same env step ended,
in the point's ``train_curve``; a confirmation follows its eval) comes off every later wall
time. So, for each gate at or above the one the run had, the replay gives the time to success
the run would have had, exactly as far as the recorded run goes:

- ``time_to_success_s``: the recorded time less the skipped evals' (and their failed
  confirmations') time, where the eval that reached the target still runs under the gate;
- None with ``why``, where that eval would be skipped: the run would then train on past what
  was recorded, and its time is not known from the record.

An eval after the run's budget (wall time above ``budget_s``) may be the lesson's last, which
runs whatever the gate: the replay keeps every such eval (it saves nothing on them). Points
without a confirmed success, without curves, or missing the train row of an eval (a thinned
train curve) are left out with their reason.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
from typing import Any

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
RES = os.path.join(REPO, "results")


def _gate_of(r: dict, point: dict) -> float:
  """The eval gate the point ran with (its sweep's overrides and its own setting)."""
  gate = 0.0
  for o in [*r.get("overrides", []), *(f"{k}={v}" for k, v in point["setting"].items())]:
    if o.startswith("train.eval_gate="):
      gate = float(o.split("=", 1)[1])
  return gate


def replay(point: dict, gate: float, ran_with: float, budget_s: float) -> dict[str, Any]:
  """One point under ``gate`` (>= ``ran_with``, the gate it ran with): see the module doc."""
  t = point.get("time_to_success_s")
  if t is None:
    return dict(time_to_success_s=None, why="no confirmed success recorded")
  if gate < ran_with:
    return dict(time_to_success_s=None, why=f"below the gate it ran with ({ran_with:g}): the "
                "evals it skipped are not recorded")
  curve, trained = point.get("curve") or [], {}
  for env_steps, wall, *_ in point.get("train_curve") or []:
    trained[env_steps] = wall
  # the eval that reached the target: the last one that ended by the recorded success (its
  # confirmation, if any, ends at it)
  stop = max((i for i, row in enumerate(curve) if not row[3] and row[1] <= t), default=None)
  if stop is None:
    return dict(time_to_success_s=None, why="the curve ends before the recorded success")
  if ran_with == 0 and any(not row[3] and row[4] is None for row in curve[:stop + 1]):
    return dict(time_to_success_s=None, why="it ran without a gate and its curve lacks the "
                "training success of some evals (an older file, or no episode ended)")
  saved, skipped, prev_wall = 0.0, 0, None
  for i, (env_steps, wall, success, confirm, train_success) in enumerate(curve[:stop + 1]):
    if confirm:
      if prev_wall is not None:  # a confirmation of a skipped eval: skipped with it
        saved += wall - prev_wall
        prev_wall = wall
      continue
    prev_wall = None
    runs = wall > budget_s or (train_success is not None and train_success >= gate)
    if i == stop:
      if not runs:
        return dict(time_to_success_s=None, why="the eval that reached the target would be "
                    "skipped: the run would train on past its record")
      return dict(time_to_success_s=round(t - saved, 1), saved_s=round(saved, 1),
                  evals_skipped=skipped)
    if runs:
      continue
    start = trained.get(env_steps)
    if start is None:
      return dict(time_to_success_s=None, why=f"no train row at env step {env_steps:,} (a "
                  "thinned train curve): the skipped eval's time is not known")
    saved += wall - start
    skipped += 1
    prev_wall = wall
  raise AssertionError("unreachable: the loop returns at the stopping eval")


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("files", nargs="*")
  p.add_argument("--gates", default="0.5,0.6,0.7,0.8,0.9")
  p.add_argument("--out", default=os.path.join(RES, "eval_gate_replay.json"))
  a = p.parse_args(argv)
  try:
    gates = [float(g) for g in a.gates.split(",")]
  except ValueError:
    p.error(f"--gates {a.gates!r}: numbers in [0, 1], comma-separated")
  if not gates or any(not 0 <= g <= 1 for g in gates):
    p.error(f"--gates {a.gates!r}: numbers in [0, 1], comma-separated")
  files = a.files or sorted(glob.glob(os.path.join(RES, "time_to_success_*_gpu*.json")))
  rows = []
  for path in files:
    with open(path, encoding="utf-8") as f:
      r = json.load(f)
    for point in r.get("points", []):
      if point.get("time_to_success_s") is None or point.get("cache_entries_before"):
        continue  # unreached, or a warm start (another question)
      ran_with = _gate_of(r, point)
      rows.append(dict(
          file=os.path.relpath(path, REPO), config=r["config"], seed=point["seed"],
          setting=point["setting"], device=r.get("device"), gate_ran=ran_with,
          time_to_success_s=point["time_to_success_s"], eval_s=point.get("eval_s"),
          by_gate={f"{g:g}": replay(point, g, ran_with, float(r["budget_s"])) for g in gates}))
  from relay_mjx import provenance
  out = dict(name="eval_gate_replay", gates=gates, points=rows,
             method="a replay of recorded runs: the evals a higher gate skips, and their time, "
                    "taken off (benchmarks/eval_gate_replay.py's docstring)",
             **provenance.provenance(" ".join(["python", "benchmarks/eval_gate_replay.py",
                                               *(argv if argv is not None else sys.argv[1:])])))
  provenance.write_json(a.out, out)
  for row in rows:
    said = ", ".join(f"{g}: " + (f"{v['time_to_success_s']:.1f} s" if v["time_to_success_s"]
                                 is not None else "-") for g, v in row["by_gate"].items())
    print(f"{row['config']} seed {row['seed']} ({os.path.basename(row['file'])}, ran "
          f"{row['gate_ran']:g}, {row['time_to_success_s']:.1f} s): {said}")
  print(f"-> {a.out}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
