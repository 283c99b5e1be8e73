LOGDIR=results/logs/gpu_s38 source scripts/device_common.sh
# Session 38, call c1: the fast chain. room_l1_fast published (issue 13's headline: a
# train.py run, compiles included, an empty XLA cache of its own), then room_l2_fast from it
# (published: room_l3_fast's warm start), then room_l3_fast timed from that lesson-2 policy
export XLA_FLAGS=--xla_gpu_autotune_level=0
RELAY_MJX_XLA_CACHE=/tmp/xla_pub_l1 step pub_l1_fast 150 python train.py --config room_l1_fast \
  --set train.publish=True --set train.max_wall_time_s=110 --set train.progress_bar=False \
  --workdir runs/room_l1_fast
RELAY_MJX_XLA_CACHE=/tmp/xla_pub_l2 step pub_l2_fast 170 python train.py --config room_l2_fast \
  --set train.publish=True --set train.max_wall_time_s=130 --set train.progress_bar=False \
  --workdir runs/room_l2_fast
step tts_l3_fast 230 python benchmarks/time_to_success.py --config room_l3_fast --budget-s 80 \
  --resume --out results/time_to_success_room_l3_fast_gpu.json --seeds 0,1
