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

from relay_mjx.training.config import load


def get_config():
  c = load("room_l3_gen_residual")
  c.unlock()
  c.name = "room_l3_gen_residual_walls"
  c.env.residual = "heuristic_walls"
  c.sac.zero_init_mean = True
  c.sac.critic_warmup_steps = 50_000
  return c
