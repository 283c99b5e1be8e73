"""Room Pushing, lesson 3, across generated maps, as a residual on ``heuristic_walls``: as
`room_l3_gen_residual_walls_bc_ent` (warm start from `room_l3_gen_residual_walls_bc`, entropy
target 0.3 nats a dimension, sampled evaluations), with the residual's reach doubled
(``env.residual_scale=1.0``, against 0.5).

Why: the noise that lifts ``heuristic_walls`` on the training maps is N(0, 0.4) on its action
(0.891 against 0.840, results/reward_terms_room_noisy_cpu.json; 0.35-0.5 did best). A residual
scaled by 0.5 cannot spread the action that far: its tanh-squashed correction has a standard
deviation of at most ~0.58 (the uniform's on [-1, 1]), 0.29 after the scale, and at the 0.3
target `room_l3_gen_residual_walls_bc_ent`'s spread was ~0.36, 0.18 after it (the same one-off
check as that config's). At scale 1.0 the
same target spreads the action ~0.36. The warm start's mean correction is near zero everywhere,
so doubling its reach starts from the same heuristic behaviour; the critics relearn the value of
the wider correction.
"""

from relay_mjx.training.config import load


def get_config():
  c = load("room_l3_gen_residual_walls_bc_ent")
  c.unlock()
  c.name = "room_l3_gen_residual_walls_bc_wide"
  c.env.residual_scale = 1.0
  return c
