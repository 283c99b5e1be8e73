LOGDIR=results/logs/gpu_s39 source scripts/device_common.sh
# Session 39, call c2. (1) Does GEMM autotuning (XLA's default, off in every timed run so far)
# buy back the call time of room_l3's 256x256 train step, and at what compile cost? base and
# no_triton rerun beside it on this machine (c1's numbers came from another host).
step cflags_l3b 300 python benchmarks/compile_flags.py --config room_l3 --no-eval --calls 5 \
  --variant base=--xla_gpu_autotune_level=0 \
  --variant "no_triton=--xla_gpu_autotune_level=0 --xla_gpu_enable_triton_gemm=false" \
  --variant "autotune_no_triton=--xla_gpu_enable_triton_gemm=false" \
  --variant autotune= \
  --timeout-s 110 --out results/compile_flags_room_l3_gpu_autotune.json
# (2) room_l3_quick timed on seed 1 (seed 0 was published in c1) under the variant with the
# least compile_s + 63 x median_call_s (c1's published run took 63 calls); no_triton's if none
best=$(python3 -c "
import json
v = json.load(open('results/compile_flags_room_l3_gpu_autotune.json'))['variants']
ok = {k: r for k, r in v.items() if 'compile_s' in r}
k = min(ok, key=lambda k: ok[k]['compile_s'] + 63 * ok[k]['median_call_s'])
print(ok[k]['flags'])" 2>/dev/null || echo "--xla_gpu_autotune_level=0 --xla_gpu_enable_triton_gemm=false")
echo "flags for the timed run: '$best'"
export XLA_FLAGS="$best"
step tts_l3_quick 150 python benchmarks/time_to_success.py --config room_l3_quick --budget-s 100 \
  --resume --out results/time_to_success_room_l3_quick_gpu.json --seeds 1
