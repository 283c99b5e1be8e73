LOGDIR=results/logs/gpu_s34 source scripts/device_common.sh
# room_l1's cold start-up, back to back on one machine (seed 0, session 30's fast settings,
# autotuning off): as is (since 3950fbb the replay fill is the train program's first steps,
# with no program of its own; checkpoints are written in the background since 7a3cb00); with
# two compile-time XLA flags (no Triton GEMM fusions, no expensive LLVM
# passes); those flags with one eval program for the gate's 256 episodes and the
# confirmation's 1024 (train.eval_batch=512 = num_envs)
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
A=--xla_gpu_autotune_level=0
FC="$A --xla_gpu_enable_triton_gemm=false --xla_llvm_disable_expensive_passes=true"
for v in base fastc fastc_eb512; do
  case $v in base) X=""; export XLA_FLAGS=$A;;
    fastc) X=""; export XLA_FLAGS=$FC;;
    fastc_eb512) X="--set train.eval_batch=512"; export XLA_FLAGS=$FC;; esac
  step tts_$v 110 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
    --out results/time_to_success_room_l1_gpu_s34_$v.json --seeds 0 $B $GATE $X
done
