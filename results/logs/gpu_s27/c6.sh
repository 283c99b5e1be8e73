source .devcmd/common.sh
step diag 110 python .devcmd/diag_shard.py warp jax
step trainw2 160 python train.py --config room_l1 --set env.scene.impl=warp --set train.max_wall_time_s=120 --set train.progress_bar=False --set checkpoint.every_s=0 --workdir /tmp/rw2
cp /tmp/rw2/eval.json results/logs/gpu_s27/trainw2_eval.json 2>/dev/null; find results -newer "$stamp" -type f | tar czf "$OUT/results.tar.gz" -T -
