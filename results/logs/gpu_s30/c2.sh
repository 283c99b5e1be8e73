nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
source .devcmd/common.sh
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512 --set train.eval_every=200000"
# Brax's stock SAC on room_l1 at session 28's settings (its alpha lr is fixed: 3e-4)
step tts_brax 150 python benchmarks/time_to_success.py --config room_l1 --learner brax --budget-s 130 \
  --resume --out results/time_to_success_room_l1_gpu_s30_brax.json --seeds 0 $F --set sac.num_envs=512 --set sac.batch_size=512 \
  --set sac.grad_updates_per_step=16 --set train.eval_every=200000
step tts_seed2 170 python benchmarks/time_to_success.py --config room_l1 --budget-s 150 --resume \
  --out results/time_to_success_room_l1_gpu_s30_seed2.json --seeds 2 $B --set sac.grad_updates_per_step=16
step tts_e1024 130 python benchmarks/time_to_success.py --config room_l1 --budget-s 120 --resume \
  --out results/time_to_success_room_l1_gpu_s30_e1024.json --seeds 0 $F --set sac.num_envs=1024 \
  --set sac.batch_size=1024 --set train.eval_every=200000 --set sac.grad_updates_per_step=16
