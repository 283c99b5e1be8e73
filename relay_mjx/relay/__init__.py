"""The asynchronous relay: a map's route (`route`), the coordinator's rules (`coordinator`)."""

# the baseline rows `relay_mjx.relay.run.relay_report` can run beside the relay
BASELINES = ("relay_policy_mean", "relay_heuristic", "single_robot_room")
# the skills the relay runs unless told otherwise (the CLI's --room/--corridor/--standby defaults,
# `relay_mjx.relay.run.trained_skills`'s): the published policies. The standby default is the
# learned `standby_gen` since it delivered in every episode of the held-out maps/heldout_relay_b/,
# where the fixed heuristic standby failed on one map of six
# (results/relay_heuristic_standby_vs_gen_cpu.json beside results/relay_heuristic_standby_fix_cpu.json).
DEFAULT_SKILLS = dict(room="room_l3", corridor="corridor_l2", standby="standby_gen")
