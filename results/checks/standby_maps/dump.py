"""Dumps env arrays on fixed seeds (the standby env of the `standby` config and of its default,
room lesson 3 with relay_legs on the corridor and maze maps, 16 envs, 30 steps of fixed random
actions: every observation, reward, done and final qpos; and 8 relay episodes of 200 steps with
the learned standby on both maps: final qpos and roles), for checking a refactor bit for bit.

    python results/checks/standby_maps/dump.py OUT.npz
"""
import sys, hashlib, json
import jax, jax.numpy as jnp, numpy as np
from relay_mjx.envs import make_env
out = {}

def roll(env, n=30, b=16, seed=0):
  keys = jax.random.split(jax.random.PRNGKey(seed), b)
  s = jax.jit(jax.vmap(env.reset))(keys)
  acts = jax.random.uniform(jax.random.PRNGKey(seed + 1), (n, b, 2), minval=-1, maxval=1)
  step = jax.jit(jax.vmap(env.step))
  obs, rew, done = [s.obs], [], []
  for t in range(n):
    s = step(s, acts[t]); obs.append(s.obs); rew.append(s.reward); done.append(s.done)
  return dict(obs=np.asarray(jnp.stack(obs)), reward=np.asarray(jnp.stack(rew)),
              done=np.asarray(jnp.stack(done)), qpos=np.asarray(s.data.qpos))

from relay_mjx.training.config import load
cfg = load("standby").env
out["standby_cfg"] = roll(make_env("standby", config=cfg))
out["standby_default"] = roll(make_env("standby"))
out["room_relay_legs_corridor"] = roll(make_env("room", map="corridor", lesson=3, relay_legs=True))
out["room_relay_legs_maze"] = roll(make_env("room", map="maze", lesson=3, relay_legs=True))
# the relay env with the learned standby, 200 steps, 8 episodes
from relay_mjx.relay.run import trained_skills, trace_relay
from relay_mjx.relay import run as R
from relay_mjx.relay.route import derive_route
from relay_mjx.maps.layout import load_map
for mp in ("corridor", "maze"):
  lay = load_map(mp)
  sk = trained_skills("results/policies", dict(room="room_l3", corridor="corridor_l2", standby="standby"))
  env = R.RelayEnv(lay, derive_route(lay), sk.configs)
  act = R._bind_heuristics(env, sk).act
  tr = trace_relay(env, act, jax.random.PRNGKey(3), 8, steps=200)
  out[f"relay_{mp}"] = dict(qpos=tr["qpos"][:, -1], roles=tr["roles"])
np.savez(sys.argv[1], **{f"{k}/{n}": v for k, d in out.items() for n, v in d.items()})
print({k: {n: hashlib.sha256(v.tobytes()).hexdigest()[:12] for n, v in d.items()} for k, d in out.items()})
