#!/usr/bin/env python
"""Train a named config: python train.py --config NAME [--set key=value ...] [--workdir DIR]
[--resume | --overwrite] [--seed N] [--profile auto|cpu|full]
[--distributed [--coordinator HOST:PORT --num-processes N --process-id I]]

Configs live in configs/NAME.py (each a get_config() -> ConfigDict). ``--set`` takes dotted keys
of that config (``--set sac.num_envs=64 --set train.num_timesteps=10000``); an unknown key, a
badly typed value or one out of range is an error that names it. ``--seed`` sets the config's
``seed``.

With no accelerator (jax's platform is the CPU) the config is first sized for a CPU
(``--profile auto``; relay_mjx.training.config.cpu_profile_items lists what it sets); any ``--set``
wins over it, and ``--profile full`` trains the config as written.

Ctrl-C (or SIGTERM) checkpoints the current step and stops; ``--resume`` goes on from the newest
checkpoint and may change only how long the run trains (``train.num_timesteps``,
``train.max_wall_time_s``). A fresh run refuses a non-empty workdir unless ``--overwrite``.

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
import shutil
import signal
import sys
import warnings


def _configs_epilog() -> str:
  from relay_mjx.training import config as C
  lines = [f"  {name:<17} {C.describe(name)}" for name in C.available()]
  return "configs (--config NAME):\n" + "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
  argv = sys.argv[1:] if argv is None else argv
  p = argparse.ArgumentParser(prog="python train.py", description=__doc__.split("\n")[0],
                              epilog=_configs_epilog(),
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--config", required=True, help="name of a config (listed below)")
  p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                 help="override a config field (repeatable; wins over the CPU profile)")
  p.add_argument("--workdir", default=None, help="run directory (default: runs/NAME)")
  g = p.add_mutually_exclusive_group()
  g.add_argument("--resume", action="store_true",
                 help="continue from the newest checkpoint in the workdir (or say there is none)")
  g.add_argument("--overwrite", action="store_true",
                 help="start over in a workdir that holds a run (deletes that run's files)")
  p.add_argument("--seed", type=int, default=None, help="the config's seed")
  p.add_argument("--profile", choices=("auto", "cpu", "full"), default="auto",
                 help="auto (default): the CPU profile when jax has no accelerator; cpu: always; "
                      "full: the config as written")
  p.add_argument("--distributed", action="store_true",
                 help="one process of a multi-host run: call jax.distributed.initialize first")
  p.add_argument("--coordinator", default=None, help="HOST:PORT of process 0 (--distributed)")
  p.add_argument("--num-processes", type=int, default=None, help="processes in all (--distributed)")
  p.add_argument("--process-id", type=int, default=None, help="this process's rank (--distributed)")
  args = p.parse_args(argv)
  if not args.distributed and (args.coordinator or args.num_processes is not None
                               or args.process_id is not None):
    p.error("--coordinator/--num-processes/--process-id need --distributed")
  from relay_mjx import xla_flags
  xla_flags.apply_defaults()  # before jax starts its backend, which reads XLA_FLAGS
  import jax
  if args.distributed:  # before anything touches a device
    jax.distributed.initialize(coordinator_address=args.coordinator,
                               num_processes=args.num_processes, process_id=args.process_id)

  from relay_mjx import compile_cache
  compile_cache.enable()  # a second run of a config loads its compiled programs from disk
  from relay_mjx.training import checkpoint as ckpt
  from relay_mjx.training import config as C
  from relay_mjx.training import loop
  # one line per warning (a checkpoint fallback), not the file:line and source line around it
  warnings.formatwarning = lambda msg, cat, *a, **k: f"{cat.__name__}: {msg}\n"
  platform = jax.default_backend()
  try:
    cfg = C.load(args.config)
    cpu = args.profile == "cpu" or (args.profile == "auto" and platform == "cpu")
    profile = C.apply_cpu_profile(cfg) if cpu else []
    C.apply_overrides(cfg, args.set + ([f"seed={args.seed}"] if args.seed is not None else []))
    C.validate(cfg, num_devices=jax.device_count())
  except C.ConfigError as e:
    print(f"train.py: error: {e}", file=sys.stderr)
    return 2
  if profile:
    mine = {s.split("=", 1)[0].strip() for s in args.set}
    kept = [s for s in profile if s.split("=", 1)[0] not in mine]
    why = "no accelerator" if args.profile == "auto" else "--profile cpu"
    gpu = (" (an NVIDIA GPU is here but this jax has no CUDA: pip install -e '.[cuda]')"
           if platform == "cpu" and shutil.which("nvidia-smi") else "")
    print(f"[profile] {why}{gpu}: CPU profile {' '.join(kept)}; --set wins over it, "
          "--profile full trains the config as written", flush=True)
  workdir = args.workdir or os.path.join("runs", cfg.name)
  command = "python train.py " + " ".join(shlex.quote(a) for a in argv)
  try:
    final = loop.train(cfg, workdir, resume=args.resume, command=command,
                       overwrite=args.overwrite)
  except (loop.RunError, ckpt.CheckpointError, C.ConfigError) as e:
    print(f"train.py: error: {e}", file=sys.stderr)
    return 2
  except loop.Interrupted as e:
    again = command if "--resume" in argv else command + " --resume"
    again = again.replace(" --overwrite", "")
    print(f"{signal.Signals(e.signum).name}: stopped at env step {e.env_steps:,} (lesson "
          f"{e.lesson}); checkpoint {e.checkpoint}\ncontinue with: {again}", file=sys.stderr,
          flush=True)
    return 128 + e.signum
  why = {"target": "reached its target",
         "wall_time": "stopped on its wall-time budget (train.max_wall_time_s)",
         "num_timesteps": "trained its train.num_timesteps"}.get(final.get("stopped_by"), "")
  print(f"{cfg.name}: success {final['success']:.3f} (95% CI {final['success_ci95'][0]:.3f}-"
        f"{final['success_ci95'][1]:.3f}, {final['episodes']} episodes), "
        f"{final['env_steps']:,} env steps, {final['wall_time_s']:.0f} s"
        + (f", {why}" if why else "") + f" -> {workdir}/eval.json")
  return 0


if __name__ == "__main__":
  try:
    sys.exit(main())
  except KeyboardInterrupt:  # before training started (imports, config)
    print("interrupted before training started: nothing saved",
          file=sys.stderr)
    sys.exit(130)
