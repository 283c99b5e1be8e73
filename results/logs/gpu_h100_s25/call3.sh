#!/usr/bin/env bash
# call 3: corridor_l2_gen with the shipped maps in its batch, then its transfer; the GPU standby's
# transfer and relay row; the _wide room skill's shipped-map rows with both baselines
export RELAY_MJX_COMMIT=c40eb67248d2d98ee5d2a36a30f872c7556e5d57
T="--set train.publish=True --set train.progress_bar=False --set checkpoint.keep=1"
R="python -m relay_mjx.relay --episodes 1000"
W="--room room_l3_gen_residual_walls_bc_wide --corridor corridor_l2_noaff"
bash .devcmd/par.sh \
  "timeout -s INT 400 python train.py --config corridor_l2_gen --set train.max_wall_time_s=260 $T --workdir runs/corridor_l2_gen_mix; timeout 140 python benchmarks/transfer.py --kind corridor --policies corridor_l2_gen --episodes 64 --picture 0 --out results/transfer_corridor_gen_gpu.json" \
  "timeout 250 python benchmarks/transfer.py --kind standby --policies standby --episodes 32 --picture 0 --out results/transfer_standby_gpu.json; timeout 250 $R --map corridor --standby standby --no-baselines --out results/relay_corridor_standby_gpu.json" \
  "timeout 530 bash -c '$R --map corridor $W --out results/relay_corridor_wide_gpu.json; $R --map maze $W --out results/relay_maze_wide_gpu.json'"
