nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
source .devcmd/common.sh
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
# the train program lowered first in the precompile (commit of this call), XLA's GPU autotuning
# off; seed 0 twice through one compile cache: cold, then warm (the second run of a machine)
export XLA_FLAGS=--xla_gpu_autotune_level=0
step tts_cold 135 python benchmarks/time_to_success.py --config room_l1 --budget-s 110 --resume \
  --out results/time_to_success_room_l1_gpu_s30_cold.json --cache-dir /tmp/xla_c3 --seeds 0 $B $GATE
step tts_warm 125 python benchmarks/time_to_success.py --config room_l1 --budget-s 110 --resume \
  --out results/time_to_success_room_l1_gpu_s30_warm.json --cache-dir /tmp/xla_c3 --seeds 0 $B $GATE
unset XLA_FLAGS
# Brax's stock SAC on room_l1 at the same settings (its alpha lr is fixed: 3e-4), evaluating every 200k
step tts_brax 160 python benchmarks/time_to_success.py --config room_l1 --learner brax --budget-s 140 \
  --resume --out results/time_to_success_room_l1_gpu_s30_brax.json --seeds 0 $B --set train.eval_every=200000
