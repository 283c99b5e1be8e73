source .devcmd/common.sh
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
# A: 256 envs; one compile cache for both seeds: seed 0 starts cold, seed 1 warm
step tts_a 400 python benchmarks/time_to_success.py --config room_l1 --budget-s 150 --resume \
  --out results/time_to_success_room_l1_gpu_precompile_cache.json --cache-dir /tmp/xla_a --seeds 0,1 \
  $F --set sac.num_envs=256 --set sac.grad_updates_per_step=16 --set sac.batch_size=256 --set train.eval_every=100000
# B: 512 envs, cold
step tts_b 190 python benchmarks/time_to_success.py --config room_l1 --budget-s 150 --resume \
  --out results/time_to_success_room_l1_gpu_precompile.json \
  $F --set sac.num_envs=512 --set sac.grad_updates_per_step=16 --set sac.batch_size=512 --set train.eval_every=200000
