nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
source .devcmd/common.sh
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
# the eval gate (an eval every 100k env steps once the training episodes succeed half the time),
# session 28's settings otherwise; seeds 0 and 1 through one compile cache: 0 cold, 1 warm
step tts_gate 245 python benchmarks/time_to_success.py --config room_l1 --budget-s 110 --resume \
  --out results/time_to_success_room_l1_gpu_s30_gate.json --cache-dir /tmp/xla_gate --seeds 0,1 \
  $B --set sac.grad_updates_per_step=16 $GATE
# half the SGD steps per env step (seed 0, cold)
step tts_g8 125 python benchmarks/time_to_success.py --config room_l1 --budget-s 110 --resume \
  --out results/time_to_success_room_l1_gpu_s30_g8.json --seeds 0 $B --set sac.grad_updates_per_step=8 $GATE
# start-up: XLA's GPU autotuning off (its compile time against any loss of steady-state speed)
XLA_FLAGS=--xla_gpu_autotune_level=0 step tts_noautotune 125 python benchmarks/time_to_success.py \
  --config room_l1 --budget-s 110 --resume --out results/time_to_success_room_l1_gpu_s30_noautotune.json \
  --seeds 0 $B --set sac.grad_updates_per_step=16 $GATE
# room_l3 from the published lesson-2 policy at lr 1e-3 (session 28's cut point), with the target's own 60 s
step tts_l3 75 python benchmarks/time_to_success.py --config room_l3 --budget-s 60 --resume \
  --out results/time_to_success_room_l3_gpu_s30_lr.json --set sac.learning_rate=0.001 \
  --set sac.alpha_learning_rate=0.001
