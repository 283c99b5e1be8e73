LOGDIR=results/logs/gpu_s37 source scripts/device_common.sh
# Session 37, call c1. The replay fill acts with the heuristic pusher (sac.fill_with=heuristic)
# instead of uniform random actions, for 256 steps of the 512 envs (min_replay_size=131072:
# about one heuristic episode per env, which reaches the goal in ~175 steps on 0.98 of
# lesson-1 starts), under session 34's fast room_l1 settings with the evals compiled later,
# contact bonus ungated (the configs' default), seeds 0-3. With the uniform fill of 2,048 rows
# on H100s: seed 0 53.1 s, seed 1 never, seed 2 86.9 s (session 34), seed 3 never (session 36).
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64)"
N="--set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
LATER="--set train.precompile_evals_later=True"
HF="--set sac.fill_with=heuristic --set sac.min_replay_size=131072"
export XLA_FLAGS=--xla_gpu_autotune_level=0
step tts_hfill 585 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s37_hfill.json --seeds 0,1,2,3 $F $N $GATE $LATER $HF
