"""Does moving on to a fresh block of generated maps (`train.map_refresh_every`) reuse the
compiled env step? Builds room_l3_gen's training env (CPU profile, 8 envs) on map blocks 0 and 1
as `relay_mjx.training.loop.build` does at a refresh, lowers its jitted batched step, and records
the map arrays' shapes and the lowered program's size and hash. Equal hashes would let XLA's
persistent cache serve the second block; different ones mean a fresh compile at every refresh.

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
rows = []
for block in (0, 1):
  t = time.time()
  env, tenv, _ = loop.build(cfg, 3, block)
  st = tenv.reset(jax.random.split(jax.random.PRNGKey(0), 8))
  text = jax.jit(tenv.step).lower(st, jnp.zeros((8, 2))).as_text()
  rows.append(dict(block=block, maps=env.config.maps, fields_shape=list(env.bank.dist.shape),
                   start_pools={k: list(v.shape) for k, v in env._pool.items()},
                   wall_slots=int(getattr(env, "_wall_slots", 0)),
                   lowered_chars=len(text), lowered_md5=hashlib.md5(text.encode()).hexdigest(),
                   build_and_lower_s=round(time.time() - t, 1)))
  print(rows[-1])
write_json(out_path, dict(name="map_block_recompile", blocks=rows,
                          same_program=rows[0]["lowered_md5"] == rows[1]["lowered_md5"],
                          jax_use_simplified_jaxpr_constants=bool(
                              jax.config.jax_use_simplified_jaxpr_constants), **prov))
