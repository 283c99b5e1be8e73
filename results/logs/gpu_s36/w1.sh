LOGDIR=results/logs/gpu_s36 source scripts/device_common.sh
# Session 36, call w1 (the first of three back to back; its command line installed .whl-slim
# into /tmp/site and copied warp-lang's third part, the small one, to /tmp/wp: with the 37 MB
# parts the wheels would not fit a call's 64 MiB). The contact bonus gated on progress
# (env.reward.contact_min_progress=0.001: paid only on steps that move the parcel at least 1 mm
# down the field) under session 34's fast room_l1 settings with the evals compiled later, seeds
# 1, 2, 0. Ungated on session 34's H100: seed 0 53.1 s, seed 1 never, seed 2 86.9 s
# (results/time_to_success_room_l1_gpu_s34_later*.json).
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
N="--set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
LATER="--set train.precompile_evals_later=True"
CG="--set env.reward.contact_min_progress=0.001"
export XLA_FLAGS=--xla_gpu_autotune_level=0
step tts_cgate 430 python benchmarks/time_to_success.py --config room_l1 --budget-s 80 --resume \
  --out results/time_to_success_room_l1_gpu_s36_cgate.json --seeds 1,2,0 $F $N $GATE $LATER $CG
