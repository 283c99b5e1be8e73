source .devcmd/common.sh
python3 -c "import warp, jax; print('warp', warp.__version__, jax.devices())" 2>&1 | tail -1
step tput_warp 260 python benchmarks/env_throughput.py --impl warp --batches 512,4096,16384,65536 --max-seconds 230
step agree 170 python benchmarks/backend_agreement.py --policies room_l1,room_l2,room_l3 --episodes 1024
step tput_jax 100 python benchmarks/env_throughput.py --impl jax --batches 512,4096,16384,65536 --max-seconds 85 --out results/env_throughput_gpu_jax_s27.json
