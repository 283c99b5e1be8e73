"""Room Pushing, lesson 3, across generated maps, as a residual on ``heuristic_walls``: as
`room_l3_gen_residual_walls_bc`, warm-started from its published policy, with a higher entropy
target (``sac.target_entropy=0.3`` nats per action dimension, against Brax's -0.5).

Why: on the training maps gen:0-15, ``heuristic_walls`` delivers 0.840 acting on its mean and
0.891 with N(0, 0.4) noise on its action (``heuristic_walls_noisy``,
results/reward_terms_room_noisy_cpu.json): most of its failures end with the parcel wedged
against a wall, and noise shakes it loose. `room_l3_gen_residual_walls_bc`'s sampled actions
spread about 0.08 around its mean (its residual's std ~0.155 times ``env.residual_scale`` 0.5;
measured by sampling its actions at a few hundred observations, a one-off check, not a results
file), a fifth of that noise, because SAC's default target holds its entropy near -0.5 a dimension.
This run lets alpha raise the policy's spread to what the task rewards, the critics learning
the value of the noisier policy as it goes. Its evaluations act on sampled actions
(``train.eval_sample``; afterwards ``evaluate --sample``, ``benchmarks/transfer.py --sample``):
its point is its spread, which the mean action lacks.
"""

from relay_mjx.training.config import load


def get_config():
  c = load("room_l3_gen_residual_walls_bc")
  c.unlock()
  c.name = "room_l3_gen_residual_walls_bc_ent"
  c.init_from = "results/policies/room_l3_gen_residual_walls_bc"
  c.sac.hidden_sizes = (64, 64)  # the networks it starts from (a CPU-profile run)
  c.sac.critic_warmup_steps = 0  # the critics come trained with the policy
  c.sac.target_entropy = 0.3
  c.train.eval_sample = True
  return c
