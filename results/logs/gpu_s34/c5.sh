LOGDIR=results/logs/gpu_s34 source scripts/device_common.sh
# same H100, right after c4: seeds 1 and 2 of c4's fastest point (precompile_evals_later), then
# room_l3 from the published lesson-2 policy with its alpha (c4's try lacked init_from)
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
export XLA_FLAGS=--xla_gpu_autotune_level=0
for s in 1 2; do
  step tts_later_s$s 95 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
    --out results/time_to_success_room_l1_gpu_s34_later_s$s.json --seeds $s $B $GATE \
    --set train.precompile_evals_later=True
done
L3="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set train.eval_every=100000 --set train.eval_gate=0.5"
step tts_l3_alpha 170 python benchmarks/time_to_success.py --config room_l3 --budget-s 140 --resume \
  --out results/time_to_success_room_l3_gpu_s34_alpha.json --seeds 0 $L3 \
  --set init_from=results/policies/room_l2 --set init_from_alpha=True
