"""Room Pushing, lesson 3, across generated maps, as a residual on ``heuristic_walls``: as
`room_l3_gen_residual_walls`, with the policy's mean correction penalised
(``sac.mean_penalty=0.4``, TD3+BC's normalised behaviour-cloning term with the heuristic as the
behaviour, `relay_mjx.agents.sac`).

Why: `room_l3_gen_residual_walls` held its base (0.844 on its training maps) while only its
critics learned, fell to 0.469 at its first evaluation after the policy began to follow them,
and never climbed back above its base (results/room_l3_gen_residual_walls_curve.csv). The
penalty keeps the correction at zero, hence the policy at its heuristic, except where the
critics' gain from a correction outweighs it.
"""

from relay_mjx.training.config import load


def get_config():
  c = load("room_l3_gen_residual_walls")
  c.unlock()
  c.name = "room_l3_gen_residual_walls_bc"
  c.sac.mean_penalty = 0.4
  return c
