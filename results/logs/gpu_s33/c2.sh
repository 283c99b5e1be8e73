nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
source .devcmd/common.sh
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
export XLA_FLAGS=--xla_gpu_autotune_level=0
# 1. time to success against num_envs, 512 to 16,384, each at the same replay ratio (16 SGD
# steps of one batch per env step, batch = num_envs), seed 0, cold (an empty cache per point):
# the issue's scaling table and plot. Its 512 point is session 30's cold room_l1 settings, and
# the baseline of the start-up variants below (same machine, same settings, cold)
step tts_scaling2 150 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s33_scaling.json --seeds 0 $F --zip \
  --sweep sac.num_envs=512,2048,8192,16384 --sweep sac.batch_size=512,2048,8192,16384 \
  --set sac.grad_updates_per_step=16 $GATE
B="$F --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
step tts_eb512 100 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume --out results/time_to_success_room_l1_gpu_s33_eb512.json --seeds 0 $B $GATE --set train.eval_batch=512
