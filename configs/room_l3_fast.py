"""Room Pushing, lesson 3, warm-started from room_l2_fast's published (lesson-2) policy: room_l3's
env and target with the fast chain's small learner (room_l2_fast's settings: 64x64 networks,
learning rates 1e-3, 512 envs, batch 512, 16 SGD steps per env step, the saved entropy
temperature, evals every 100,000 env steps gated at 0.5, compiled in the background).

room_l3 itself warm-starts from room_l2's 256x256 policy. Measured on one H100, this chain does
not reach the target in a minute: seed 0's last eval was 0.70 at 111 s and 2.43M env steps
(its final eval 0.68), seed 1 was cut at 0.77 after 98 s
(results/time_to_success_room_l3_fast_gpu.json), where room_l3 from the 256x256 policy reached
0.9 after 1.41M env steps. Kept as measured; timed with `python benchmarks/time_to_success.py
--config room_l3_fast`.
"""

from relay_mjx.training.config import room_fast_link


def get_config():
  return room_fast_link("room_l3_fast", lesson=3, init_from="results/policies/room_l2_fast")
