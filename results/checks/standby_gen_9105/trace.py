import sys, jax, numpy as np
from relay_mjx.maps.layout import load_map
from relay_mjx.relay.route import derive_route
from relay_mjx.relay import run as R
from relay_mjx.envs.relay import RelayEnv, default_config as rc
import matplotlib; matplotlib.use("Agg"); import matplotlib.pyplot as plt
from relay_mjx import render
m = sys.argv[1] if len(sys.argv) > 1 else "maps/heldout_relay/map_9105.txt"
sb = sys.argv[2] if len(sys.argv) > 2 else "standby_gen"
lay = load_map(m)
route = derive_route(lay)
sk = R.trained_skills("results/policies", dict(room="heuristic", corridor="heuristic", standby=sb))
env = RelayEnv(lay, route, sk.configs, rc())
sk = R._bind_heuristics(env, sk)
tr = R.trace_relay(env, sk.act, jax.random.PRNGKey(0), 8, 1200)
print("delivered", tr["final"]["delivered"], "wait", tr["final"]["wait_steps"], "interf", tr["final"]["interference"])
for j, leg in enumerate(route.legs): print(j, leg)
for z in range(lay.num_zones): print("zone", z, lay.zone_center(z))
for e in range(3):
  legs = tr["leg"][e]
  for t in (100, 300, 600, 1199):
    print(e, t, "leg", legs[t], "parcel", tr["parcel_xy"][e, t].round(2), "robots", tr["robots_xy"][e, t].round(2).tolist(), "roles", tr["roles"][e, t])
fig, ax = plt.subplots(figsize=(7, 10))
render.plot_relay(lay, tr, route, 0, ax, title="diag")
fig.savefig("/tmp/diag/relay_9105.png", dpi=80)
