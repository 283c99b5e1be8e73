LOGDIR=results/logs/gpu_s39 source scripts/device_common.sh
# Session 39, call c1: the compile-flags probe on room_l3's train step (256x256 networks, 512 envs,
# 16 SGD steps per env step): its compile and its call time per XLA flag set, no eval. room_l3's
# training calls ran 0.63 s per 50 steps under --xla_gpu_autotune_level=0 against 0.44 s for
# 64x64 networks; `autotune` and `no_triton` ask whether that gap is the untuned GEMMs.
step cflags_l3 420 python benchmarks/compile_flags.py --config room_l3 --no-eval --calls 5 \
  --variant base=--xla_gpu_autotune_level=0 \
  --variant "no_triton=--xla_gpu_autotune_level=0 --xla_gpu_enable_triton_gemm=false" \
  --variant "par16=--xla_gpu_autotune_level=0 --xla_gpu_force_compilation_parallelism=16" \
  --variant "ptxas_O0=--xla_gpu_autotune_level=0 --xla_gpu_disable_gpuasm_optimizations=true" \
  --variant "O1=--xla_gpu_autotune_level=0 --xla_backend_optimization_level=1" \
  --variant autotune= \
  --timeout-s 150 --out results/compile_flags_room_l3_gpu.json
