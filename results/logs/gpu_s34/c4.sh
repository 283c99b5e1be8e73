LOGDIR=results/logs/gpu_s34 source scripts/device_common.sh
# on the H100 of c1, right after it: the base point again (its spread), eval_batch=512 and
# precompile_evals_later without the compile flags, then room_l3 with init_from_alpha
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
export XLA_FLAGS=--xla_gpu_autotune_level=0
for v in base_r2 eb512 later; do
  case $v in base_r2) X="";; eb512) X="--set train.eval_batch=512";;
    later) X="--set train.precompile_evals_later=True";; esac
  step tts_$v 100 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
    --out results/time_to_success_room_l1_gpu_s34_$v.json --seeds 0 $B $GATE $X
done
L3="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set train.eval_every=100000 --set train.eval_gate=0.5"
step tts_l3_alpha 170 python benchmarks/time_to_success.py --config room_l3 --budget-s 140 --resume \
  --out results/time_to_success_room_l3_gpu_s34_alpha.json --seeds 0 $L3 --set init_from_alpha=True
