source .devcmd/common.sh
impl=jax; python3 -c "import warp" 2>/dev/null && impl=warp; echo "impl $impl"
step tts 560 python benchmarks/time_to_success.py --config room_l1 --set env.scene.impl=$impl --zip --sweep sac.num_envs=512,2048,8192,16384 --sweep sac.batch_size=512,2048,4096,8192 --budget-s 100 --out results/time_to_success_room_l1_gpu_$impl.json --resume --plot
