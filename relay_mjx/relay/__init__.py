"""The asynchronous relay: a map's route (`route`), the coordinator's rules (`coordinator`)."""

# the baseline rows `relay_mjx.relay.run.relay_report` can run beside the relay
BASELINES = ("relay_policy_mean", "relay_heuristic", "single_robot_room")
# the skills the relay runs unless told otherwise (the CLI's --room/--corridor/--standby defaults,
# `relay_mjx.relay.run.trained_skills`'s): the published policies that transfer to maps they never
# saw. Room: `room_l3_gen_residual_walls_bc_wide` (a residual on the wall-sliding heuristic,
# trained across generated maps); corridor: `corridor_l2_gen` (the Affordance Net's corridor
# skill trained across generated maps and the shipped ones). With them the relay delivered in
# every episode of the shipped maps (results/relay_{corridor,maze}_wide_gen_gpu.json, 1000 each)
# and of the 12 held-out relay maps (results/relay_sweep_wide_gen.json), where the
# single-map room_l3 / corridor_l2 failed on maps/heldout_relay/map_9101.txt. Standby: the
# learned `standby_gen`, which delivered in every episode of maps/heldout_relay_b/ where the
# fixed heuristic standby failed on one map of six (results/relay_heuristic_standby_vs_gen_cpu.json).
DEFAULT_SKILLS = dict(room="room_l3_gen_residual_walls_bc_wide", corridor="corridor_l2_gen",
                      standby="standby_gen")
