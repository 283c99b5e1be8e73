LOGDIR=results/logs/gpu_s36 source scripts/device_common.sh
# Session 36, call w2 (its command line first copied warp-lang's first part to /tmp/wp): seed 3,
# which no earlier call ran, under the fast settings of w1 with the contact bonus gated and not.
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
N="--set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
LATER="--set train.precompile_evals_later=True"
CG="--set env.reward.contact_min_progress=0.001"
export XLA_FLAGS=--xla_gpu_autotune_level=0
step tts_cgate_s3 160 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s36_cgate_s3.json --seeds 3 $F $N $GATE $LATER $CG
step tts_base_s3 160 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s36_base_s3.json --seeds 3 $F $N $GATE $LATER
