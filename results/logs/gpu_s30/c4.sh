nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
source .devcmd/common.sh
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
# c3's cold settings on seeds 1 and 2, each from an empty compile cache
export XLA_FLAGS=--xla_gpu_autotune_level=0
step tts_cold12 270 python benchmarks/time_to_success.py --config room_l1 --budget-s 110 --resume \
  --out results/time_to_success_room_l1_gpu_s30_cold_seeds12.json --seeds 1,2 $B $GATE
