#!/usr/bin/env bash
# call 6: the relay with the _wide room skill + corridor_l2_gen on both held-out relay folders
export RELAY_MJX_COMMIT=c40eb67248d2d98ee5d2a36a30f872c7556e5d57
S="python benchmarks/relay_sweep.py --maps maps/heldout_relay maps/heldout_relay_b --episodes 128"
bash .devcmd/par.sh "timeout -s INT 290 $S --variants skills:room_l3_gen_residual_walls_bc_wide/corridor_l2_gen/standby_gen --out results/relay_sweep_wide_gen_gpu.json"
