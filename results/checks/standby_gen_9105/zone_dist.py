import numpy as np
from relay_mjx.maps.layout import load_map
from relay_mjx.envs import default_config
from relay_mjx.envs.standby import StandbyEnv
from relay_mjx.agents.policy import load_policy
pol = load_policy("results/policies/standby_gen")
cfg = pol.config.env.copy_and_resolve_references()
with cfg.unlocked(): cfg.maps = ""; cfg.map = "maps/heldout_relay/map_9105.txt"
env = StandbyEnv(cfg)
print(env.map_tasks)
for t,(lay,task) in enumerate(zip(env.map_layouts, env.map_tasks)):
  f = np.asarray(env._zone_field[t])
  for xy in [(0.7,7.2),(1.0,7.0),(1.2,7.0),(1.3,7.3),(2.6,7.0)]:
    r,c = lay.xy_to_cell(xy); print(task, xy, (r,c), round(float(f[r,c]),3))
