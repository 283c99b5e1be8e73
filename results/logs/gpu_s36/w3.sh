LOGDIR=results/logs/gpu_s36 source scripts/device_common.sh
# Session 36, the third of three back-to-back calls (w1 copied warp-lang's third part and w2 its
# first to /tmp/wp; this one copied the second and unpacked all three into /tmp/site, scripts/warp_offline.sh .wp 38).
# room_l1 on MJX's Warp backend with session 30's fast settings (seed 0, autotuning off): Warp's
# kernel cache (~/.cache/warp) empty first, so its kernel compile counts; then the maze corridor's
# physics throughput at batches past 65,536 against C MuJoCo in the same run (the ratio target);
# then room_l1 on Warp again with the kernel cache warm (the XLA cache is empty at every point).
python3 -c "import warp; print('warp', warp.__version__)" || exit 3
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
W="--set env.scene.impl=warp"
export XLA_FLAGS=--xla_gpu_autotune_level=0
echo "warp kernel cache before: $(du -sh ~/.cache/warp 2>/dev/null || echo none)"
rm -rf ~/.cache/warp
step tts_warp_kcold 200 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s36_warp_kcold.json --seeds 0 $B $GATE $W
echo "warp kernel cache after: $(du -sh ~/.cache/warp 2>/dev/null || echo none)"
step thr_warp_corridor 150 python benchmarks/env_throughput.py --impl warp --envs corridor \
  --batches 65536,131072,262144 --max-seconds 120 --out results/env_throughput_gpu_warp_s36_corridor.json
step tts_warp_kwarm 130 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s36_warp_kwarm.json --seeds 0 $B $GATE $W
