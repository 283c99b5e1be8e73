"""Room Pushing, lesson 3, across generated maps, as a residual on the wall-sliding heuristic
pusher (``env.residual="heuristic_walls"``, `relay_mjx.agents.heuristic`): as
`room_l3_gen_residual`, with three changes.

- The base is ``heuristic_walls``, which slides along a wall it is about to drive into instead
  of pressing against it: on the training maps gen:0-15 (room legs, 256 episodes) it delivers
  0.840 against the straight-line heuristic's 0.754.
- The policy's mean action starts at zero (``sac.zero_init_mean``), so the untrained policy is
  the heuristic exactly. `room_l3_gen_residual` started from random networks: its first
  evaluation (30k steps) was 0.47 on its training maps, below its own base, and it took most of
  its run to climb back (results/room_l3_gen_residual_curve.csv).
- For its first 50,000 SGD steps only the critics learn (``sac.critic_warmup_steps``): a first
  run of this config without that fell from its base to 0.41 by its first evaluation (30k env
  steps, CPU profile), the policy following the gradient of critics that had not yet learned
  the heuristic's value.
"""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("room_l3_gen_residual_walls", "room", lesson=3)
  c.env.maps = "gen:0-255"
  c.env.relay_legs = True
  c.env.residual = "heuristic_walls"
  c.env.residual_scale = 0.5
  c.env.reward.scales.collision = -0.05
  c.sac.zero_init_mean = True
  c.sac.critic_warmup_steps = 50_000
  c.train.map_refresh_every = 2_000_000
  return c
