LOGDIR=results/logs/gpu_s34 source scripts/device_common.sh
# room_l1 on MJX's Warp backend with session 30's fast settings (seed 0, autotuning off): Warp's
# kernel cache (~/.cache/warp) empty first, so its kernel compile counts, then warm (the XLA
# cache is empty at every point either way); then seed 1 with the warm kernel cache.
# warp-lang came as scripts/warp_offline.sh's three parts, unpacked into /tmp/site.
python3 -c "import warp; print('warp', warp.__version__)" || exit 3
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
W="--set env.scene.impl=warp"
export XLA_FLAGS=--xla_gpu_autotune_level=0
echo "warp kernel cache before: $(du -sh ~/.cache/warp 2>/dev/null || echo none)"
rm -rf ~/.cache/warp
step tts_warp_kcold 200 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s34_warp_kcold.json --seeds 0 $B $GATE $W
echo "warp kernel cache after: $(du -sh ~/.cache/warp 2>/dev/null || echo none)"
step tts_warp_kwarm 130 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s34_warp_kwarm.json --seeds 0 $B $GATE $W
step tts_warp_kwarm_s1 130 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s34_warp_kwarm_s1.json --seeds 1 $B $GATE $W
