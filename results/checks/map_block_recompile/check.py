"""Does moving on to a fresh block of generated maps (`train.map_refresh_every`) reuse the
compiled env step? Builds room_l3_gen's training env (CPU profile, 8 envs) on map blocks 0 and 1
as `relay_mjx.training.loop` does at a refresh (block 1 padded to at least block 0's sizes) and
lowers its jitted batched step two ways: with the map arrays as closure constants (the program
before the env's data became an argument) and with them as an argument (`Env.params` under
`Env.bind`, as the learner's steps and the eval rollouts now run it). It records the map
arrays' shapes and each program's size and hash. Equal hashes mean one compile serves both
blocks (and XLA's persistent cache would serve it across processes too).

    python results/checks/map_block_recompile/check.py [OUT.json]
"""
import hashlib, sys, time
import jax, jax.numpy as jnp
from relay_mjx.provenance import provenance, write_json
from relay_mjx.training import config as C
from relay_mjx.training import loop

out_path = sys.argv[1] if len(sys.argv) > 1 else "results/checks/map_block_recompile/check.json"
prov = provenance()
cfg = C.load("room_l3_gen")
C.apply_cpu_profile(cfg)
rows, sizes = [], None
md5 = lambda text: hashlib.md5(text.encode()).hexdigest()
for block in (0, 1):
  t = time.time()
  env, tenv = loop.build_envs(cfg, 3, block, sizes=sizes)
  sizes = env.sizes
  st = tenv.reset(jax.random.split(jax.random.PRNGKey(0), 8))
  a = jnp.zeros((8, 2))
  built = time.time() - t
  t = time.time()
  const = jax.jit(tenv.step).lower(st, a).as_text()
  t_const = time.time() - t

  def step(p, st, a):
    with tenv.bind(p):
      return tenv.step(st, a)
  t = time.time()
  arg = jax.jit(step).lower(tenv.params, st, a).as_text()
  t_arg = time.time() - t
  rows.append(dict(block=block, maps=env.config.maps, sizes=dict(env.sizes),
                   fields_shape=list(env.bank.dist.shape),
                   start_pools={k: list(v.shape) for k, v in env._pool.items()},
                   wall_slots=int(env._wall_slots), build_s=round(built, 1),
                   constants=dict(lowered_chars=len(const), lowered_md5=md5(const),
                                  lower_s=round(t_const, 1)),
                   argument=dict(lowered_chars=len(arg), lowered_md5=md5(arg),
                                 lower_s=round(t_arg, 1))))
  print(rows[-1])
write_json(out_path, dict(
    name="map_block_recompile", blocks=rows,
    same_program_constants=rows[0]["constants"]["lowered_md5"] == rows[1]["constants"]["lowered_md5"],
    same_program_argument=rows[0]["argument"]["lowered_md5"] == rows[1]["argument"]["lowered_md5"],
    jax_use_simplified_jaxpr_constants=bool(jax.config.jax_use_simplified_jaxpr_constants),
    **prov))
