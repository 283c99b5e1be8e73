#!/usr/bin/env bash
# call 2: map-batch throughput alone on the GPU (issue 14's 1.5x bar), room then corridor; then
# corridor_l2_gen on the 100 held-out generated maps and the shipped ones
export RELAY_MJX_COMMIT=1a08ea663e12b3b5c05c55c661c003990d74bdee
bash .devcmd/seq.sh \
  "timeout 190 python benchmarks/map_batch_throughput.py --kind room --batches 4096,16384,512 --out results/map_batch_throughput_gpu_room.json" \
  "timeout 190 python benchmarks/map_batch_throughput.py --kind corridor --batches 4096,16384,512 --out results/map_batch_throughput_gpu_corridor.json" \
  "timeout 190 python benchmarks/transfer.py --kind corridor --policies corridor_l2_gen --episodes 64 --picture 0 --out results/transfer_corridor_gen_gpu.json"
