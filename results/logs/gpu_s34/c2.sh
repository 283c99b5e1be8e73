LOGDIR=results/logs/gpu_s34 source scripts/device_common.sh
# room_l3 from the published lesson-2 policy (session 30's c5 settings), its warm start with and
# without the saved entropy temperature (init_from_alpha, new in session 32)
export XLA_FLAGS=--xla_gpu_autotune_level=0
L3="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set train.eval_every=100000 --set train.eval_gate=0.5"
step tts_l3_alpha 170 python benchmarks/time_to_success.py --config room_l3 --budget-s 140 --resume \
  --out results/time_to_success_room_l3_gpu_s34_alpha.json --seeds 0 $L3 --set init_from_alpha=True
# seed robustness of the fast room_l1 settings at half the learning rate (seed 1 collapsed at 1e-3)
F5="--set sac.learning_rate=0.0005 --set sac.alpha_learning_rate=0.0005 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
step tts_lr5 390 python benchmarks/time_to_success.py --config room_l1 --budget-s 100 --resume \
  --out results/time_to_success_room_l1_gpu_s34_lr5e-4.json --seeds 1,0,2 $F5 \
  --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16 \
  --set train.eval_every=100000 --set train.eval_gate=0.5
