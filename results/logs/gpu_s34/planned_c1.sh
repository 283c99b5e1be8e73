LOGDIR=results/logs/gpu_s35 source scripts/device_common.sh
# For the next session (one call; its step limits add up to 535 s, each a budget plus ~25 s a
# seed for imports, the final eval and the writes: c5's 95 s limit on an 80 s budget cut two
# runs): seed robustness of the fast room_l1 settings at half the learning rate (seed 1 fails
# at 1e-3 on an H200 and an H100), with the evals compiled in the background; then the evals-later and the as-is points of session 34 once more (seed 0),
# on the same machine, for their spread.
F5="--set sac.learning_rate=0.0005 --set sac.alpha_learning_rate=0.0005 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
N="--set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
LATER="--set train.precompile_evals_later=True"
export XLA_FLAGS=--xla_gpu_autotune_level=0
step tts_lr5_later 345 python benchmarks/time_to_success.py --config room_l1 --budget-s 90 --resume \
  --out results/time_to_success_room_l1_gpu_s35_lr5e-4_later.json --seeds 1,0,2 $F5 $N $GATE $LATER
step tts_later_r2 95 python benchmarks/time_to_success.py --config room_l1 --budget-s 70 --resume \
  --out results/time_to_success_room_l1_gpu_s35_later_r2.json --seeds 0 $F $N $GATE $LATER
step tts_base_r3 95 python benchmarks/time_to_success.py --config room_l1 --budget-s 70 --resume \
  --out results/time_to_success_room_l1_gpu_s35_base_r3.json --seeds 0 $F $N $GATE
