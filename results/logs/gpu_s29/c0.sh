nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
source .devcmd/common.sh
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
# the eval gate (an eval every 100k env steps once the training episodes succeed half the time),
# session 28's settings otherwise; seed 0, cold
step tts_gate 150 python benchmarks/time_to_success.py --config room_l1 --budget-s 100 --resume \
  --out results/time_to_success_room_l1_gpu_s29_gate.json --seeds 0 \
  $B --set sac.grad_updates_per_step=16 $GATE
