LOGDIR=results/logs/gpu_s39 source scripts/device_common.sh
# Session 39, call c3: the same four flag sets on room_l1_fast's train step (64x64 networks), the
# headline config: c2 found XLA's GEMM autotuning (off in every timed run so far) runs room_l3's
# 256x256 step 1.36x faster at no compile cost, and Triton GEMMs off compiles it 6 s faster.
step cflags_l1f 260 python benchmarks/compile_flags.py --config room_l1_fast --no-eval --calls 5 \
  --variant base=--xla_gpu_autotune_level=0 \
  --variant "no_triton=--xla_gpu_autotune_level=0 --xla_gpu_enable_triton_gemm=false" \
  --variant "autotune_no_triton=--xla_gpu_enable_triton_gemm=false" \
  --variant autotune= \
  --timeout-s 100 --out results/compile_flags_room_l1_fast_gpu_autotune.json
