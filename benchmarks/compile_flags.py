"""What XLA's compile-time flags do to a config's train step: its compile and its run time.

    python benchmarks/compile_flags.py [--config room_l1_fast] [--variant NAME=FLAGS ...]
        [--set KEY=VALUE ...] [--calls 5] [--no-eval] [--timeout-s 300]
        [--out results/compile_flags_<config>_<device>.json]

The train step (`SAC.train_steps`: a whole env step and the SGD steps) is the critical path of
a fresh run's precompile on a GPU (`programs_timeline` in a time-to-success file), so each
variant is one fresh process with ``XLA_FLAGS`` set to its flags and no persistent compile
cache. It builds the config's envs and learner, lowers the train step on the real state and
compiles it (timed apart), fills the replay, then times ``--calls`` learning calls (each
``train.steps_per_call`` steps; the first learning call is not timed), then an evaluation of
``train.eval_episodes`` (its first call, compile included, and three more; ``--no-eval`` skips
it), and reads out a checksum of the policy parameters. A flag that shortens the compile but
slows every call, or changes the numerics (the checksum), shows here before a time-to-success
run pays for it. A variant whose flags XLA does not know fails on its own and is recorded as
such, as is one stopped after ``--timeout-s`` or by Ctrl-C (the file is rewritten after every
variant). A variant's flags are exactly its own: the tools' defaults (`relay_mjx.xla_flags`)
are not added. The default variants (each but the two ``autotune`` ones with
``--xla_gpu_autotune_level=0``, the setting of the timed runs before session 39):

- ``base``: that flag alone;
- ``autotune``: no flags (XLA's defaults: GEMM autotuning on): what autotuning costs in
  compile time and buys in call time;
- ``no_triton``: ``--xla_gpu_enable_triton_gemm=false`` (GEMMs go to cuBLAS with its own
  heuristics instead of Triton kernels compiled with an untuned default tiling): the tools'
  default (`relay_mjx.xla_flags`);
- ``autotune_no_triton``: that flag alone, autotuning on;
- ``O1``: ``--xla_backend_optimization_level=1`` (LLVM's optimisation level, 3 by default);
- ``ptxas_O0``: ``--xla_gpu_disable_gpuasm_optimizations=true`` (ptxas without optimisations);
- ``par16``: ``--xla_gpu_force_compilation_parallelism=16`` (LLVM module splits);
- ``cmdbuf_loops``: CUDA graphs also around loops and conditionals
  (``--xla_gpu_enable_command_buffer=...,WHILE,CONDITIONAL``): fewer kernel launches per call
  of the scanned SGD steps, if XLA can capture them.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

BASE = "--xla_gpu_autotune_level=0"
VARIANTS = {
    "base": BASE,
    "autotune": "",
    "no_triton": f"{BASE} --xla_gpu_enable_triton_gemm=false",
    "autotune_no_triton": "--xla_gpu_enable_triton_gemm=false",
    "O1": f"{BASE} --xla_backend_optimization_level=1",
    "ptxas_O0": f"{BASE} --xla_gpu_disable_gpuasm_optimizations=true",
    "par16": f"{BASE} --xla_gpu_force_compilation_parallelism=16",
    "cmdbuf_loops": f"{BASE} --xla_gpu_enable_command_buffer="
                    "FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,WHILE,CONDITIONAL",
}


def parse_variants(items: list[str]) -> dict[str, str]:
  """``["NAME=FLAGS", ...]`` -> ``{NAME: FLAGS}`` (``FLAGS`` may be empty: XLA's defaults)."""
  out = {}
  for it in items:
    name, sep, flags = it.partition("=")
    name = name.strip()
    if not sep or not name:
      raise SystemExit(f"--variant {it!r}: expected NAME=FLAGS")
    if name in out:
      raise SystemExit(f"--variant {name} given twice")
    out[name] = flags.strip()
  return out


def child(config: str, calls: int, sets: tuple[str, ...] = (), eval_: bool = True) -> dict:
  """One variant, in this process (its XLA_FLAGS already set): the measurements as a dict."""
  import jax
  import numpy as np
  from relay_mjx.training import config as C, loop
  cfg = C.apply_overrides(C.load(config), list(sets))
  C.validate(cfg)
  t = time.time()
  key = jax.block_until_ready(jax.random.PRNGKey(int(cfg.seed)))
  env, tenv, agent = loop.build(cfg)
  ts, es, bs = agent.init(key)
  jax.block_until_ready((ts, es, bs))
  build_s = time.time() - t
  n = int(cfg.train.steps_per_call)
  fill = loop._fill_prior(cfg, restored=False)
  t = time.time()
  lowered = agent.lower_train_steps(ts, es, bs, n, fill)
  lower_s = time.time() - t
  t = time.time()
  lowered.compile()
  compile_s = time.time() - t
  # the fill: the train calls whose steps fill the replay to the learner's `fill_rows` (they
  # learn nothing), then one that learns (untimed)
  fill_steps = -(-agent.fill_rows // (int(cfg.sac.num_envs) // agent.num_devices))
  fill_calls = -(-fill_steps // n) + 1
  t = time.time()
  for _ in range(fill_calls):
    ts, es, bs, _ = agent.train_steps(ts, es, bs, n, fill)
  jax.block_until_ready(ts)
  first_s = time.time() - t
  per_call = []
  for _ in range(calls):
    t = time.time()
    ts, es, bs, _ = agent.train_steps(ts, es, bs, n, fill)
    jax.block_until_ready(ts)
    per_call.append(time.time() - t)
  leaves = jax.tree.leaves(ts.policy_params)
  checksum = float(sum(np.abs(np.asarray(x, np.float64)).sum() for x in leaves))
  row = dict(build_s=round(build_s, 2), lower_s=round(lower_s, 2),
             compile_s=round(compile_s, 2), fill_and_first_calls=fill_calls,
             fill_and_first_calls_s=round(first_s, 2),
             per_call_s=[round(x, 4) for x in per_call],
             median_call_s=round(sorted(per_call)[len(per_call) // 2], 4),
             env_steps_per_call=n * int(cfg.sac.num_envs),
             policy_checksum=checksum, device=str(jax.devices()[0].device_kind))
  if not eval_:
    return row
  # an evaluation of eval_episodes after that training (the program every eval of a run
  # calls): its compile (in the background of a run with precompile_evals_later) and its call
  episodes = int(cfg.train.eval_episodes)
  from relay_mjx.training.rollout import evaluate_policy

  def evaluate(seed):
    return evaluate_policy(env, key=jax.random.PRNGKey(seed), episodes=episodes,
                           **loop._eval_args(agent, ts, bool(cfg.train.eval_sample)))
  t = time.time()
  evaluate(1)
  eval_first_s = time.time() - t
  eval_calls = []
  for i in range(3):
    t = time.time()
    ev = evaluate(2 + i)
    eval_calls.append(time.time() - t)
  return dict(row, eval_episodes=episodes, eval_first_call_s=round(eval_first_s, 2),
              eval_call_s=[round(x, 3) for x in eval_calls],
              median_eval_call_s=round(sorted(eval_calls)[1], 3),
              eval_mean_length=round(float(np.mean(ev["length"])), 1),
              # the rollout runs until its slowest episode ends: the steps its last call ran
              eval_steps_run=int(np.max(ev["length"])),
              eval_s_per_step=round(sorted(eval_calls)[1] / max(1, int(np.max(ev["length"]))),
                                    5))


def _row(flags: str, p: subprocess.CompletedProcess, wall: float) -> dict:
  """One variant's record from its process: the child's RESULT line, whatever its exit status
  (a crash at teardown keeps the measurements, with its status); else its error, with XLA's
  own lines about its flags kept whatever follows them."""
  got = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
  if got:
    row = dict(flags=flags, process_wall_s=round(wall, 1), **json.loads(got[-1][len("RESULT "):]))
    if p.returncode != 0:
      row["returncode"] = p.returncode
    return row
  lines = (p.stderr or p.stdout or "").strip().splitlines()
  said = [ln for ln in lines if "XLA_FLAGS" in ln or "Unknown flag" in ln]
  if p.returncode == 0:
    said = ["exited 0 but printed no RESULT line"] + said
  return dict(flags=flags, error=said + [ln for ln in lines[-3:] if ln not in said],
              returncode=p.returncode)


def _compare(rows: dict) -> None:
  """Each measured variant against ``base``, where both ran: compile seconds saved, call and
  eval time ratios, and whether the policy trained to the same parameters."""
  base = rows.get("base", {})
  for r in rows.values():
    if "compile_s" in r and "compile_s" in base:
      r["compile_saved_s"] = round(base["compile_s"] - r["compile_s"], 2)
      r["call_time_ratio"] = round(r["median_call_s"] / base["median_call_s"], 3)
      if "median_eval_call_s" in r and "median_eval_call_s" in base:
        r["eval_time_ratio"] = round(r["median_eval_call_s"] / base["median_eval_call_s"], 3)
      r["same_numerics_as_base"] = r["policy_checksum"] == base["policy_checksum"]


def main(argv: list[str] | None = None) -> int:
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--config", default="room_l1_fast")
  ap.add_argument("--variant", action="append", default=[],
                  help="NAME=FLAGS (repeatable); default: the variants in the docstring")
  ap.add_argument("--calls", type=int, default=5, help="timed learning calls per variant")
  ap.add_argument("--no-eval", action="store_true",
                  help="skip the evaluation (its compile and calls) in every variant")
  ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                  help="a config override for every variant (repeatable)")
  ap.add_argument("--timeout-s", type=float, default=300.0,
                  help="a variant's process is stopped after this long (recorded as such)")
  ap.add_argument("--out", default=None)
  ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
  a = ap.parse_args(argv)
  if a.calls < 1:
    raise SystemExit(f"--calls {a.calls}: needs at least 1")
  if a.child:
    print("RESULT " + json.dumps(child(a.config, a.calls, tuple(a.set), not a.no_eval)),
          flush=True)
    return 0
  if a.timeout_s <= 0:
    raise SystemExit(f"--timeout-s {a.timeout_s}: must be > 0")
  # this process only writes the file: it must not take the GPU's memory from the variants'
  # processes (jax preallocates most of it at the first device query, provenance's)
  os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
  from relay_mjx import compile_cache, provenance
  from relay_mjx.training import config as C
  if a.config not in C.available():
    raise SystemExit(f"--config {a.config}: not a shipped config ({', '.join(C.available())})")
  try:  # a bad override fails here, once, not in every variant's process
    C.validate(C.apply_overrides(C.load(a.config), list(a.set)))
  except C.ConfigError as e:
    raise SystemExit(f"--set: {e}") from None
  variants = parse_variants(a.variant) if a.variant else VARIANTS
  cmd = (f"python benchmarks/compile_flags.py --config {a.config} --calls {a.calls}"
         + (" --no-eval" if a.no_eval else "")
         + "".join(f" --set {shlex.quote(x)}" for x in a.set)
         + "".join(f" --variant {shlex.quote(f'{k}={v}')}" for k, v in variants.items()
                   if a.variant))
  prov = provenance.provenance(cmd)
  prov.pop("xla_flags", None)  # this process's own: each variant records its flags
  sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
  from env_throughput import platform_name
  out = a.out or os.path.join(ROOT, "results", f"compile_flags_{a.config}_{platform_name()}.json")
  rows = {}
  env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION")}
  env[compile_cache.ENV] = "off"  # every variant compiles from nothing
  env.pop("XLA_PYTHON_CLIENT_PREALLOCATE", None)  # the variants run as a training run does

  def write():
    provenance.write_json(out, dict(name="compile_flags", config=a.config, calls=a.calls,
                                    eval=not a.no_eval,
                                    overrides=list(a.set), timeout_s=a.timeout_s,
                                    variants=rows, **prov))
  for name, flags in variants.items():
    env["XLA_FLAGS"] = flags
    argv_child = [sys.executable, os.path.abspath(__file__), "--child", "--config", a.config,
                  "--calls", str(a.calls), *(["--no-eval"] if a.no_eval else []),
                  *(x for kv in a.set for x in ("--set", kv))]
    t = time.time()
    try:
      p = subprocess.run(argv_child, cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=a.timeout_s)
    except subprocess.TimeoutExpired:
      rows[name] = dict(flags=flags, error=f"timed out after {a.timeout_s:g} s (--timeout-s)")
    except KeyboardInterrupt:  # the file says which variant was cut, then the stop goes on
      rows[name] = dict(flags=flags, error=f"interrupted after {time.time() - t:.0f} s")
      write()
      raise
    else:
      rows[name] = _row(flags, p, time.time() - t)
    print(f"{name}: {rows[name]}", flush=True)
    _compare(rows)
    write()
  print(f"wrote {out}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
