LOGDIR=results/logs/gpu_s35 source scripts/device_common.sh
# Session 35, call 1 (its step limits add up to 545 s, each a budget plus ~25 s a seed for
# imports, the final eval and the writes): seed robustness of the fast room_l1 settings at half
# the learning rate (seed 1 fails at 1e-3 on an H200 and an H100), with the evals compiled in
# the background; then lr 1e-3 on seed 1 (which fails at 2,048 rows) with the learning starting
# after 16,384 rows (32 steps of each env instead of 4: the first SGD steps fit a wider replay); then
# room_l3 from the lesson-2 policy with its alpha, evals compiled later and half as many evals.
F5="--set sac.learning_rate=0.0005 --set sac.alpha_learning_rate=0.0005 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
N="--set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
LATER="--set train.precompile_evals_later=True"
export XLA_FLAGS=--xla_gpu_autotune_level=0
step tts_lr5_later 345 python benchmarks/time_to_success.py --config room_l1 --budget-s 90 --resume \
  --out results/time_to_success_room_l1_gpu_s35_lr5e-4_later.json --seeds 1,0,2 $F5 $N $GATE $LATER
step tts_mr16k_s1 105 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s35_mr16k_s1.json --seeds 1 $F $N $GATE $LATER \
  --set sac.min_replay_size=16384
step tts_l3_later 95 python benchmarks/time_to_success.py --config room_l3 --budget-s 70 --resume \
  --out results/time_to_success_room_l3_gpu_s35_later.json --seeds 0 \
  --set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 \
  --set train.eval_every=200000 --set train.eval_gate=0.5 $LATER \
  --set init_from=results/policies/room_l2 --set init_from_alpha=True
