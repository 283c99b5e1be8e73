source .devcmd/common.sh
# room_l1: the learner settings of the CPU profile (lr 1e-3, 64x64, small replay warm-up) at GPU
# batch sizes; eval_every grows with num_envs so that every point evaluates about as often in SGD steps
step tts_l1 585 python benchmarks/time_to_success.py --config room_l1 --budget-s 75 --resume \
  --out results/time_to_success_room_l1_gpu_lr.json \
  --set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 \
  --set "sac.hidden_sizes=(64, 64)" --set sac.min_replay_size=2048 --zip \
  --sweep sac.num_envs=256,512,128,1024,64 \
  --sweep sac.grad_updates_per_step=16,16,8,16,4 \
  --sweep sac.batch_size=256,512,256,512,128 \
  --sweep train.eval_every=100000,200000,50000,300000,50000
