LOGDIR=results/logs/gpu_s37 source scripts/device_common.sh
# Session 37, call c2, at a commit where the episodes that end in the replay fill no longer
# count as the learner's training episodes (c1's fill of heuristic episodes, 0.97-1.0 of them
# successful, let train.eval_gate pass the eval at 102,400 env steps: 0.0 on every seed, ~2 s).
# 1) c1's settings with the gate at 0.7 (chosen on c1's eval curves: it keeps the eval that
#    reached the target on every seed there and skips 5 of the 8 that did not), on fresh seeds
#    4-7. 2) room_l3 from the lesson-2 policy (session 34's fastest point: 79.7 s) with the
#    heuristic fill of 131,072 rows (the heuristic: 0.70 success on lesson-3 starts), seed 0.
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001"
S="--set sac.hidden_sizes=(64,64) --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.7"
LATER="--set train.precompile_evals_later=True"
HF="--set sac.fill_with=heuristic --set sac.min_replay_size=131072"
export XLA_FLAGS=--xla_gpu_autotune_level=0
step tts_hfill_g07 560 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s37_hfill_g07.json --seeds 4,5,6,7 $F $S $GATE $LATER $HF
# only with time for a whole point left in the call's 600 s (else the next call resumes it)
[ $SECONDS -lt 400 ] && step tts_l3_hfill $((590 - SECONDS)) python benchmarks/time_to_success.py --config room_l3 --budget-s 100 --resume \
  --out results/time_to_success_room_l3_gpu_s37_hfill.json --seeds 0 $F $GATE $HF \
  --set init_from=results/policies/room_l2 --set init_from_alpha=True
