#!/usr/bin/env bash
# call 4: the relay with the _wide room skill and corridor_l2_gen (shipped maps, 1000 episodes)
export RELAY_MJX_COMMIT=c40eb67248d2d98ee5d2a36a30f872c7556e5d57
R="python -m relay_mjx.relay --episodes 1000 --room room_l3_gen_residual_walls_bc_wide --corridor corridor_l2_gen --no-baselines"
bash .devcmd/par.sh "timeout 250 $R --map corridor --out results/relay_corridor_wide_gen_gpu.json" "timeout 250 $R --map maze --out results/relay_maze_wide_gen_gpu.json"
