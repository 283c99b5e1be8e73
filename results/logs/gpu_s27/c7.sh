source .devcmd/common.sh
T="--set train.progress_bar=False --set checkpoint.every_s=0 --set train.max_wall_time_s=100"
step succ30 130 python train.py --config room_l1 --set env.reward.scales.success=30.0 $T --workdir /tmp/s30
cp /tmp/s30/eval.json results/logs/gpu_s27/c7_succ30_eval.json; cp /tmp/s30/metrics.csv results/logs/gpu_s27/c7_succ30_metrics.csv; find results -newer "$stamp" -type f | tar czf "$OUT/results.tar.gz" -T -
step succ30_2048 130 python train.py --config room_l1 --set env.reward.scales.success=30.0 --set sac.num_envs=2048 --set sac.batch_size=2048 $T --workdir /tmp/s30b
cp /tmp/s30b/eval.json results/logs/gpu_s27/c7_succ30_2048_eval.json; cp /tmp/s30b/metrics.csv results/logs/gpu_s27/c7_succ30_2048_metrics.csv; find results -newer "$stamp" -type f | tar czf "$OUT/results.tar.gz" -T -
