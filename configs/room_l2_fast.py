"""Room Pushing, lesson 2, warm-started from room_l1_fast's published policy: room_l2's env and
target with room_l1_fast's small learner (64x64 networks, learning rates 1e-3, 512 envs, batch
512, 16 SGD steps per env step), the saved entropy temperature (`init_from_alpha`), evals every
100,000 env steps once the training episodes succeed half the time, compiled in the background.

The replay fill acts with the warm-started policy (a warm start's default), not the heuristic
pusher. The first warm-started link of the fast chain room_l1_fast -> room_l2_fast ->
room_l3_fast, whose last link was timed for issue 13's room_l3 target (see the README, "A
minute to room_l1 on one GPU"); publish it with `python train.py --config room_l2_fast --set
train.publish=True`.
"""

from relay_mjx.training.config import room_fast_link


def get_config():
  return room_fast_link("room_l2_fast", lesson=2, init_from="results/policies/room_l1_fast")
