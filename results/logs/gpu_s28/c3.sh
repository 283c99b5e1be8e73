source .devcmd/common.sh
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
# B (512 envs) on two more seeds, one compile cache: seed 1 starts cold, seed 2 warm
step tts_b_seeds 230 python benchmarks/time_to_success.py --config room_l1 --budget-s 150 --resume \
  --out results/time_to_success_room_l1_gpu_precompile_seeds.json --cache-dir /tmp/xla_b --seeds 1,2 \
  $F --set sac.num_envs=512 --set sac.grad_updates_per_step=16 --set sac.batch_size=512 --set train.eval_every=200000
# room_l3 from the published lesson-2 policy: the config as it is (start-up cut only), then lr 1e-3
step tts_l3 235 python benchmarks/time_to_success.py --config room_l3 --budget-s 100 --resume \
  --out results/time_to_success_room_l3_gpu_precompile.json --sweep "sac.learning_rate=0.0003,0.001" \
  --sweep "sac.alpha_learning_rate=0.0003,0.001" --zip
