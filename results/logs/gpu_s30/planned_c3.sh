nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
source .devcmd/common.sh
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
# the cold start-up on one machine, back to back (machines differ by 2x in host work): session
# 30's flags, then one evaluation program (train.eval_batch at the training batch), then LLVM's
# expensive passes off too; seed 0 (its learning path repeated
# exactly with autotuning off); eval.json's programs_timeline names the critical path
A=--xla_gpu_autotune_level=0
XLA_FLAGS=$A step tts_base 110 python benchmarks/time_to_success.py --config room_l1 --budget-s 90 \
  --resume --out results/time_to_success_room_l1_gpu_s31_flags_base.json --seeds 0 $B $GATE
XLA_FLAGS=$A step tts_evalbatch 110 python benchmarks/time_to_success.py --config room_l1 \
  --budget-s 90 --resume --out results/time_to_success_room_l1_gpu_s31_flags_evalbatch.json \
  --seeds 0 $B $GATE --set train.eval_batch=512
XLA_FLAGS="$A --xla_llvm_disable_expensive_passes=true" step tts_llvm 110 python \
  benchmarks/time_to_success.py --config room_l1 --budget-s 90 --resume \
  --out results/time_to_success_room_l1_gpu_s31_flags_llvm.json --seeds 0 $B $GATE
