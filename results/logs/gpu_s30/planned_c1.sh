nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
source .devcmd/common.sh
F="--set sac.learning_rate=0.001 --set sac.alpha_learning_rate=0.001 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
B="$F --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16"
GATE="--set train.eval_every=100000 --set train.eval_gate=0.5"
export XLA_FLAGS=--xla_gpu_autotune_level=0
# seed 1 at session 30's cold settings again, now with train.csv: its point's train_curve shows
# when and how it collapsed (alpha, critic loss, training success per call)
step tts_seed1 130 python benchmarks/time_to_success.py --config room_l1 --budget-s 100 --resume \
  --out results/time_to_success_room_l1_gpu_s31_seed1.json --seeds 1 $B $GATE
# the collapse's likeliest cause is the 1e-3 learning rate (the config's is 3e-4; its critics
# already have layer norm): half of it, seeds 1, 0, 2 (1 first: the one that collapsed)
F5="--set sac.learning_rate=0.0005 --set sac.alpha_learning_rate=0.0005 --set sac.hidden_sizes=(64,64) --set sac.min_replay_size=2048"
step tts_lr5 390 python benchmarks/time_to_success.py --config room_l1 --budget-s 100 --resume \
  --out results/time_to_success_room_l1_gpu_s31_lr5e-4.json --seeds 1,0,2 $F5 \
  --set sac.num_envs=512 --set sac.batch_size=512 --set sac.grad_updates_per_step=16 $GATE
