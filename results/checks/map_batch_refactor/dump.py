import sys, numpy as np, jax, jax.numpy as jnp
from relay_mjx.envs import make_env
out = {}
cases = [("room", dict(lesson=1)), ("room", dict(lesson=2)), ("room", dict(lesson=3)),
         ("room", dict(lesson=3, map="maze", goal=0)),
         ("corridor", dict(lesson=1)), ("corridor", dict(lesson=2, start=dict(spread=0.8, robot_anywhere=0.5))),
         ("standby", dict())]
for kind, kw in cases:
    lesson = kw.pop("lesson", None)
    env = make_env(kind, lesson=lesson, **kw)
    keys = jax.random.split(jax.random.PRNGKey(3), 16)
    s = jax.vmap(env.reset)(keys)
    acts = jax.random.uniform(jax.random.PRNGKey(5), (10, 16, 2), minval=-1, maxval=1)
    step = jax.jit(jax.vmap(env.step))
    obs, rew = [s.obs], []
    for a in acts:
        s = step(s, a); obs.append(s.obs); rew.append(s.reward)
    name = f"{kind}_{lesson}_{len(out)}"
    out[name + "_obs"] = np.asarray(jnp.stack(obs)); out[name + "_rew"] = np.asarray(jnp.stack(rew))
    out[name + "_qpos"] = np.asarray(s.data.qpos)
np.savez(sys.argv[1], **out)
print("saved", len(out))
