"""Room Pushing, lesson 1, sized for a minute to a confirmed 0.9 on one GPU.

room_l1 with a small, fast learner (64x64 networks, learning rates 1e-3) whose replay fill is
one episode of the heuristic pusher per env (`sac.fill_with`: 131,072 transitions of the 512
envs, most of them ending at the goal) instead of uniform random actions, and evals every
100,000 env steps that run only once the training episodes succeed 0.7 of the time
(`train.eval_gate`). Measured with `benchmarks/time_to_success.py` (compiles included, an empty
compile cache): these settings as room_l1 overrides on one H100, seeds 4-7
(results/time_to_success_room_l1_gpu_s37_hfill_g07.json), and this config on one H200, seeds
8-13 (results/time_to_success_room_l1_fast_gpu.json). The uniform fill at the same settings
reached the target on half the seeds tried (README, "Training runs").
"""

from relay_mjx.training.config import FAST_SAC, train_config


def get_config():
  c = train_config("room_l1_fast", "room", lesson=1)
  c.sac.update(**FAST_SAC, fill_with="heuristic", min_replay_size=131_072)
  c.train.update(eval_every=100_000, eval_gate=0.7, precompile_evals_later=True)
  return c
