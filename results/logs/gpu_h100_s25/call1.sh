#!/usr/bin/env bash
# call 1: standby and corridor_l2_gen trained on the GPU; the shipped maps' relay rows (default
# skills with both baselines; the _wide room skill with corridor_l2_noaff)
export RELAY_MJX_COMMIT=1a08ea663e12b3b5c05c55c661c003990d74bdee
T="--set train.publish=True --set train.progress_bar=False --set checkpoint.keep=1"
R="python -m relay_mjx.relay --episodes 1000"
bash .devcmd/par.sh \
  "timeout -s INT 450 python train.py --config standby --set train.progress_bar=False --set checkpoint.keep=1 --workdir runs/standby_gpu" \
  "timeout -s INT 530 python train.py --config corridor_l2_gen --set train.max_wall_time_s=330 $T --workdir runs/corridor_l2_gen_gpu" \
  "timeout -s INT 530 bash -c '$R --map corridor --baselines relay_heuristic,single_robot_room --out results/relay_corridor_gpu.json; $R --map maze --baselines relay_heuristic,single_robot_room --out results/relay_maze_gpu.json'" \
  "timeout -s INT 530 bash -c '$R --map corridor --room room_l3_gen_residual_walls_bc_wide --corridor corridor_l2_noaff --no-baselines --out results/relay_corridor_wide_gpu.json; $R --map maze --room room_l3_gen_residual_walls_bc_wide --corridor corridor_l2_noaff --no-baselines --out results/relay_maze_wide_gpu.json'"
