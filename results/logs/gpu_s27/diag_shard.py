"""GPU diagnostic: the published room_l1 policy in the training env, 100 steps x 512 envs, with
the rollout traced plainly and inside a one-device shard_map; per backend."""
import sys, json, time
import jax, jax.numpy as jnp, numpy as np
from jax.sharding import Mesh, PartitionSpec as P
from relay_mjx.training import config as C
from relay_mjx.training.loop import build_envs
from relay_mjx.agents.policy import load_any
sys.path.insert(0, "configs")
from room_l1 import get_config
pol = load_any("results/policies/room_l1")
mesh = Mesh(np.asarray(jax.devices()[:1]), ("data",))
out = {}
for impl in sys.argv[1:]:
  cfg = get_config(); C.apply_overrides(cfg, [f"env.scene.impl={impl}"])
  env, tenv = build_envs(cfg)
  def roll(params, keys):
    s = tenv.reset(keys)
    def body(c, _):
      s, n, mv = c
      a = jax.vmap(lambda o: pol.apply(params, o))(s.obs)
      s2 = tenv.step(s, a)
      n = n + jnp.sum(s2.info["episode_success"] * s2.done)
      return (s2, n, mv), None
    (s, n, _), _ = jax.lax.scan(body, (s, jnp.float32(0), jnp.float32(0)), None, length=100)
    return n, s.data.qpos
  import os; keys = jax.random.split(jax.random.PRNGKey(0), int(os.environ.get("DIAG_B", 512)))
  for name, f in [("plain", jax.jit(roll)),
                  ("shard_map", jax.jit(jax.shard_map(roll, mesh=mesh, in_specs=(P(), P("data")),
                                                      out_specs=(P(), P("data")), check_vma=False)))]:
    t = time.time(); n, q = f(pol.params, keys); n = float(n)
    out[f"{impl}/{name}"] = dict(successes=n, wall_s=round(time.time() - t, 1),
                                 mean_abs_qpos=float(jnp.mean(jnp.abs(q))))
    print(impl, name, out[f"{impl}/{name}"], flush=True)
json.dump(out, open("results/logs/gpu_s27/diag_shard.json", "w"), indent=1)
