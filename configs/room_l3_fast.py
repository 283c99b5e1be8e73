"""Room Pushing, lesson 3, warm-started from room_l2_fast's published (lesson-2) policy: room_l3's
env and target with the fast chain's small learner (room_l2_fast's settings: 64x64 networks,
learning rates 1e-3, 512 envs, batch 512, 16 SGD steps per env step, the saved entropy
temperature, evals every 100,000 env steps gated at 0.5, compiled in the background).

room_l3 itself warm-starts from room_l2's 256x256 policy; this chain exists because its warm start
fixes the network's size, and the 64x64 learner is room_l1's fastest (issue 13's room_l3
target: a confirmed 0.9 from the lesson-2 policy in a minute on one H100). Timed with `python
benchmarks/time_to_success.py --config room_l3_fast`.
"""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("room_l3_fast", "room", lesson=3)
  c.sac.update(learning_rate=1e-3, alpha_learning_rate=1e-3, hidden_sizes=(64, 64),
               num_envs=512, batch_size=512, grad_updates_per_step=16)
  c.train.update(eval_every=100_000, eval_gate=0.5, precompile_evals_later=True)
  c.init_from = "results/policies/room_l2_fast"
  c.init_from_alpha = True
  return c
