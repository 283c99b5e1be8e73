"""Room Pushing, lesson 3, across generated maps, as a residual on the heuristic pusher: the
robot moves at the heuristic's action plus half the policy's (``env.residual="heuristic"``,
``env.residual_scale=0.5``, `relay_mjx.envs.push.base_config`), so that a policy that has
learned nothing yet already pushes like the heuristic on any map, and what it learns is the
correction. Maps and legs as `room_l3_gen` (generator seeds 0-255, fresh seeds as it trains;
9000-9999 held out). Fresh networks: a warm start from `room_l3` would add that policy's whole
action to the heuristic's.
"""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("room_l3_gen_residual", "room", lesson=3)
  c.env.maps = "gen:0-255"
  c.env.relay_legs = True
  c.env.residual = "heuristic"
  c.env.residual_scale = 0.5
  c.train.map_refresh_every = 2_000_000
  return c
