LOGDIR=results/logs/gpu_s39 source scripts/device_common.sh
# Session 39, call c1. (1) The compile-flags probe on room_l3's train step (256x256 networks, 512
# envs, 16 SGD steps per env step): its compile and its call time per XLA flag set, no eval.
# room_l3's training calls ran 0.63 s per 50 steps under --xla_gpu_autotune_level=0 against
# 0.44 s for 64x64 networks; `autotune` and `no_triton` ask whether that gap is the untuned GEMMs.
step cflags_l3 330 python benchmarks/compile_flags.py --config room_l3 --no-eval --calls 5 \
  --variant base=--xla_gpu_autotune_level=0 \
  --variant "no_triton=--xla_gpu_autotune_level=0 --xla_gpu_enable_triton_gemm=false" \
  --variant "par16=--xla_gpu_autotune_level=0 --xla_gpu_force_compilation_parallelism=16" \
  --variant "ptxas_O0=--xla_gpu_autotune_level=0 --xla_gpu_disable_gpuasm_optimizations=true" \
  --variant autotune= \
  --timeout-s 120 --out results/compile_flags_room_l3_gpu.json
# (2) room_l3_quick published (compiles included, an empty XLA cache of its own) under the
# variant with the least compile_s + 55 x median_call_s (room_l3's 1.41M env steps to 0.9 are 55
# calls); base's flags if the probe gave nothing
best=$(python3 -c "
import json
v = json.load(open('results/compile_flags_room_l3_gpu.json'))['variants']
ok = {k: r for k, r in v.items() if 'compile_s' in r}
k = min(ok, key=lambda k: ok[k]['compile_s'] + 55 * ok[k]['median_call_s'])
print(ok[k]['flags'])" 2>/dev/null || echo --xla_gpu_autotune_level=0)
echo "flags for the published run: '$best'"
export XLA_FLAGS="$best"
RELAY_MJX_XLA_CACHE=/tmp/xla_pub_l3q step pub_l3_quick 170 python train.py --config room_l3_quick \
  --set train.publish=True --set train.max_wall_time_s=140 --set train.progress_bar=False \
  --workdir runs/room_l3_quick
