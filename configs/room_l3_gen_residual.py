"""Room Pushing, lesson 3, across generated maps, as a residual on the heuristic pusher: the
robot moves at the heuristic's action plus half the policy's (``env.residual="heuristic"``,
``env.residual_scale=0.5``, `relay_mjx.envs.push.base_config`), so that a policy that has
learned nothing yet already pushes like the heuristic on any map, and what it learns is the
correction. Maps and legs as `room_l3_gen` (generator seeds 0-255, fresh seeds as it trains;
9000-9999 held out). Fresh networks: a warm start from `room_l3` would add that policy's whole
action to the heuristic's.

The wall-contact penalty is a tenth of the room lessons' (-0.05 a step instead of -0.5). On
training maps gen:0-15 (room legs, 64 episodes of 250 steps, `benchmarks/reward_terms.py`) the
heuristic delivers 0.67 of its parcels and `room_l3` 0.28, yet the heuristic's return is the
lower (-6.0 against +6.7): its 58 steps of wall contact an episode cost it -29, more than
delivering earns (progress +9.8, success +6.7). At -0.5 the reward prefers keeping off the walls
to delivering, and a first run of this config at -0.5 stayed at 0.30-0.47 on its training maps
for 300k steps while its return rose (results/checks/room_l3_gen_residual_collision0.5_cpu/).
"""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("room_l3_gen_residual", "room", lesson=3)
  c.env.maps = "gen:0-255"
  c.env.relay_legs = True
  c.env.residual = "heuristic"
  c.env.residual_scale = 0.5
  c.env.reward.scales.collision = -0.05
  c.train.map_refresh_every = 2_000_000
  return c
