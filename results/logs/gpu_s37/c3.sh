LOGDIR=results/logs/gpu_s37 source scripts/device_common.sh
# Session 37, call c3: the new config room_l1_fast as shipped (c2's room_l1 settings: the
# heuristic fill, eval gate 0.7), nothing set, on fresh seeds 8-13, as many as the session's
# device time left allows (the file is rewritten after every point: a cut loses only its own)
export XLA_FLAGS=--xla_gpu_autotune_level=0
step tts_fast 440 python benchmarks/time_to_success.py --config room_l1_fast --budget-s 80 --resume \
  --out results/time_to_success_room_l1_fast_gpu.json --seeds 8,9,10,11,12,13
