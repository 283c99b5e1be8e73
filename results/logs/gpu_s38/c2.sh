LOGDIR=results/logs/gpu_s38 source scripts/device_common.sh
# Session 38, call c2: room_l3 from room_l2's published (256x256) policy, s34's fastest settings
# (learning rates 1e-3, the saved alpha) with evals every 200,000 env steps gated at 0.85 and
# compiled in the background; three learners zipped (512 envs x 16 SGD steps per env step at batch
# 512; 512 x 8; 1024 x 16 at batch 1024), seed 0 (s34's seed: the tuning seed). Two earlier tries of this
# call (an H100 one with the compile-flags probe after it, then an H200 one) were taken back mid-call
# and returned nothing.
export XLA_FLAGS=--xla_gpu_autotune_level=0
step tts_l3_sweep 350 python benchmarks/time_to_success.py --config room_l3 --budget-s 70 --resume \
  --out results/time_to_success_room_l3_gpu_s38_sweep.json --seeds 0 \
  --set init_from=results/policies/room_l2 --set init_from_alpha=True \
  --set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 \
  --set train.eval_every=200000 --set train.eval_gate=0.85 --set train.precompile_evals_later=True \
  --zip --sweep sac.num_envs=512,512,1024 --sweep sac.batch_size=512,512,1024 \
  --sweep sac.grad_updates_per_step=16,8,16
# then the compile-flags probe, three variants (the device time left allows no more)
step cflags 130 python benchmarks/compile_flags.py --config room_l1_fast \
  --variant base=--xla_gpu_autotune_level=0 \
  --variant "cmdbuf_loops=--xla_gpu_autotune_level=0 --xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,WHILE,CONDITIONAL" \
  --variant "O1=--xla_gpu_autotune_level=0 --xla_backend_optimization_level=1" \
  --out results/compile_flags_room_l1_fast_gpu.json
