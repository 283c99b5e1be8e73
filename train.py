#!/usr/bin/env python
"""Train a named config: python train.py --config NAME [--set key=value ...] [--workdir DIR]
[--resume] [--seed N] [--distributed [--coordinator HOST:PORT --num-processes N --process-id I]]

Configs live in configs/NAME.py (each a get_config() -> ConfigDict). ``--set`` takes dotted keys
of that config (``--set sac.num_envs=64 --set train.num_timesteps=10000``); an unknown key or a
badly typed value is an error that names it. ``--seed`` sets the config's ``seed``.

Training is data-parallel over ``parallel.devices`` devices (default 0: all visible). On several
hosts, start one process per host with ``--distributed``: it calls
``jax.distributed.initialize`` first (with the three flags given, or detected from Slurm / Open
MPI / the ``JAX_COORDINATOR_ADDRESS`` environment when they are not), so that every host sees
the devices of all hosts as one mesh.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys


def main(argv: list[str] | None = None) -> int:
  argv = sys.argv[1:] if argv is None else argv
  p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
  p.add_argument("--config", required=True, help="name of a config in configs/")
  p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                 help="override a config field (repeatable)")
  p.add_argument("--workdir", default=None, help="run directory (default: runs/NAME)")
  p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
  p.add_argument("--seed", type=int, default=None, help="the config's seed")
  p.add_argument("--distributed", action="store_true",
                 help="one process of a multi-host run: call jax.distributed.initialize first")
  p.add_argument("--coordinator", default=None, help="HOST:PORT of process 0 (--distributed)")
  p.add_argument("--num-processes", type=int, default=None, help="processes in all (--distributed)")
  p.add_argument("--process-id", type=int, default=None, help="this process's rank (--distributed)")
  args = p.parse_args(argv)
  if not args.distributed and (args.coordinator or args.num_processes is not None
                               or args.process_id is not None):
    p.error("--coordinator/--num-processes/--process-id need --distributed")
  if args.distributed:  # before anything touches a device
    import jax
    jax.distributed.initialize(coordinator_address=args.coordinator,
                               num_processes=args.num_processes, process_id=args.process_id)

  from relay_mjx.training import config as C
  try:
    cfg = C.load(args.config)
    C.apply_overrides(cfg, args.set + ([f"seed={args.seed}"] if args.seed is not None else []))
  except C.ConfigError as e:
    print(f"train.py: error: {e}", file=sys.stderr)
    return 2
  from relay_mjx.training.loop import train
  workdir = args.workdir or os.path.join("runs", cfg.name)
  command = "python train.py " + " ".join(shlex.quote(a) for a in argv)
  final = train(cfg, workdir, resume=args.resume, command=command)
  print(f"{cfg.name}: success {final['success']:.3f} (95% CI {final['success_ci95'][0]:.3f}-"
        f"{final['success_ci95'][1]:.3f}, {final['episodes']} episodes), "
        f"{final['env_steps']:,} env steps, {final['wall_time_s']:.0f} s -> {workdir}/eval.json")
  return 0


if __name__ == "__main__":
  sys.exit(main())
