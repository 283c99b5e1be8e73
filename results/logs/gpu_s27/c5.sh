source .devcmd/common.sh
step agree 200 python benchmarks/backend_agreement.py --policies room_l1,room_l2,room_l3 --episodes 1024
step trainw 150 python train.py --config room_l1 --set env.scene.impl=warp --set train.max_wall_time_s=100 --set train.eval_every=250000 --set train.progress_bar=False --set checkpoint.every_s=0 --workdir /tmp/rw
cp /tmp/rw/*.json results/logs/gpu_s27/ 2>/dev/null; find results -newer "$stamp" -type f | tar czf "$OUT/results.tar.gz" -T -
