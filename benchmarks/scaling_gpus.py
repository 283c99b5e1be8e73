"""Data-parallel scaling: SAC training throughput on 1, 2, 4, 8 devices of one host.

    python benchmarks/scaling_gpus.py [--config corridor_l2] [--devices 1,2,4,8]
        [--per-device-envs N] [--calls N] [--steps-per-call N] [--set key=value ...]
        [--env config|point_mass] [--out results/scaling_gpus.json] [--max-seconds S]

For each device count n (those above the visible device count are skipped, and say so), the
config's learner runs on a mesh of the first n devices (`relay_mjx.agents.sac.make_mesh`) with
weak scaling: ``sac.num_envs = n * per_device_envs`` and ``sac.batch_size = n * per-device batch``
(the config's ``batch_size`` at n = 1), and ``max_replay_size`` / ``min_replay_size`` n times the
config's, so every device does the same work at every n, while
``grad_updates_per_step`` and the networks stay the config's. Each count is timed like
``benchmarks/sac_throughput.py`` times ours: init, the random prefill of ``min_replay_size``
transitions, one compiling call of ``train_steps``, one warm-up call, then ``--calls`` timed calls
(``block_until_ready``). SPS is env transitions per second over all devices;
``efficiency = sps_n / (n * sps_1)``. The JSON is rewritten after every count.

Time-to-success per device count is a training run each (``python train.py --config NAME --set
parallel.devices=N --set sac.num_envs=...``), not part of this benchmark.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from typing import Any

import jax

from relay_mjx.agents.sac import SAC, make_mesh
from relay_mjx.provenance import provenance, write_json
from relay_mjx.training.config import apply_overrides, load
from relay_mjx.training.loop import build


def parse_args(argv):
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--config", default="corridor_l2")
  p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
  p.add_argument("--devices", default="1,2,4,8", help="comma list of device counts")
  p.add_argument("--per-device-envs", type=int, default=None,
                 help="envs per device (default: the config's sac.num_envs)")
  p.add_argument("--calls", type=int, default=4)
  p.add_argument("--steps-per-call", type=int, default=None,
                 help="train steps per timed call (default: the config's train.steps_per_call)")
  p.add_argument("--env", choices=("config", "point_mass"), default="config",
                 help="the config's env, or the toy PointMass (a smoke test)")
  p.add_argument("--out", default=os.path.join("results", "scaling_gpus.json"))
  p.add_argument("--max-seconds", type=float, default=540.0,
                 help="skip the remaining counts once this much time is spent")
  p.add_argument("--seed", type=int, default=0)
  a = p.parse_args(argv)
  try:
    a.devices = sorted({int(x) for x in a.devices.split(",") if x.strip()})
  except ValueError:
    p.error(f"--devices: comma list of integers, got {a.devices!r}")
  if not a.devices or min(a.devices) < 1:
    p.error("--devices: positive integers")
  return a


def _agent(cfg, n, env_kind):
  mesh = make_mesh(n)
  if env_kind == "point_mass":
    from relay_mjx.envs.toy import PointMass
    from relay_mjx.envs.wrappers import TrainingEnv
    pm = PointMass()
    return SAC(TrainingEnv(pm, pm.config.episode_length), cfg.sac, mesh=mesh)
  cfg.parallel.devices = n
  return build(cfg)[2]


def measure(cfg, n: int, args) -> dict[str, Any]:
  agent = _agent(cfg, n, args.env)
  steps = args.steps_per_call
  row: dict[str, Any] = dict(devices=n, num_envs=int(cfg.sac.num_envs),
                             batch_size=int(cfg.sac.batch_size))
  t = time.perf_counter()
  ts, es, bs = jax.block_until_ready(agent.init(jax.random.PRNGKey(args.seed)))
  fill = -(-int(cfg.sac.min_replay_size) // int(cfg.sac.num_envs))
  if fill:
    ts, es, bs, _ = jax.block_until_ready(agent.collect(ts, es, bs, fill, False))
  row["init_prefill_s"] = time.perf_counter() - t
  calls = []
  for i in range(args.calls + 2):  # compile, warm-up, timed
    t = time.perf_counter()
    ts, es, bs, m = jax.block_until_ready(agent.train_steps(ts, es, bs, steps))
    calls.append(time.perf_counter() - t)
  timed = calls[2:]
  env_steps = len(timed) * steps * int(cfg.sac.num_envs)
  row.update(first_call_s=calls[0], call_s=timed, timed_env_steps=env_steps,
             sps=env_steps / sum(timed),
             median_call_sps=steps * int(cfg.sac.num_envs) / statistics.median(timed),
             nonfinite=int(m["nonfinite"]), env_steps_total=int(ts.env_steps))
  return row


def main(argv=None) -> dict[str, Any]:
  argv = list(sys.argv[1:] if argv is None else argv)
  args = parse_args(argv)
  t0 = time.perf_counter()
  base = load(args.config)
  apply_overrides(base, list(args.overrides))
  if args.steps_per_call is None:
    args.steps_per_call = int(base.train.steps_per_call)
  per_dev = args.per_device_envs or int(base.sac.num_envs)
  visible = jax.device_count()
  payload: dict[str, Any] = dict(
      name="scaling_gpus",
      **provenance(" ".join(["python", "benchmarks/scaling_gpus.py", *argv])),
      config=args.config, env=args.env, overrides=args.overrides, visible_devices=visible,
      per_device_envs=per_dev, per_device_batch=int(base.sac.batch_size),
      grad_updates_per_step=int(base.sac.grad_updates_per_step),
      steps_per_call=args.steps_per_call, calls=args.calls, seeds=[args.seed],
      metric="env transitions per second of the whole training iteration over all devices "
             "(weak scaling: envs and SGD batch grow with the device count)", rows=[])

  def save():
    payload["wall_time_s"] = time.perf_counter() - t0
    write_json(args.out, payload)

  for n in args.devices:
    if n > visible:
      payload["rows"].append(dict(devices=n, skipped=f"only {visible} device(s) visible"))
      save()
      continue
    if time.perf_counter() - t0 > args.max_seconds:
      payload["rows"].append(dict(devices=n, skipped=f"--max-seconds {args.max_seconds:g}"))
      save()
      continue
    cfg = base.copy_and_resolve_references()
    cfg.sac.num_envs = n * per_dev
    cfg.sac.batch_size = n * int(base.sac.batch_size)
    # each device keeps the config's replay ring and prefill
    cfg.sac.max_replay_size = n * int(base.sac.max_replay_size)
    cfg.sac.min_replay_size = n * int(base.sac.min_replay_size)
    row = measure(cfg, n, args)
    one = next((r for r in payload["rows"] if r.get("devices") == 1 and "sps" in r), None)
    if one is not None:
      row["efficiency"] = row["sps"] / (n * one["sps"])
    payload["rows"].append(row)
    print(f"[scaling] {n} device(s): {row['sps']:,.0f} env steps/s"
          + (f", efficiency {row['efficiency']:.2f}" if "efficiency" in row else ""), flush=True)
    save()
  save()
  return payload


if __name__ == "__main__":
  main()
