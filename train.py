#!/usr/bin/env python
"""Train a named config: python train.py --config NAME [--set key=value ...] [--workdir DIR]
[--resume] [--seed N]

Configs live in configs/NAME.py (each a get_config() -> ConfigDict). ``--set`` takes dotted keys
of that config (``--set sac.num_envs=64 --set train.num_timesteps=10000``); an unknown key or a
badly typed value is an error that names it. ``--seed`` sets the config's ``seed``.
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
  args = p.parse_args(argv)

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
