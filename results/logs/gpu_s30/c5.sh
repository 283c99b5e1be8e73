nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
source .devcmd/common.sh
# room_l3 from the published lesson-2 policy, lr 1e-3, an eval every 100k env steps past the gate
export XLA_FLAGS=--xla_gpu_autotune_level=0
step tts_l3 150 python benchmarks/time_to_success.py --config room_l3 --budget-s 100 --resume \
  --out results/time_to_success_room_l3_gpu_s30_gate.json --seeds 0 --set sac.learning_rate=0.001 \
  --set sac.alpha_learning_rate=0.001 --set train.eval_every=100000 --set train.eval_gate=0.5
