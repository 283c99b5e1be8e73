"""The asynchronous relay: a map's route (`route`), the coordinator's rules (`coordinator`)."""

# the baseline rows `relay_mjx.relay.run.relay_report` can run beside the relay
BASELINES = ("relay_policy_mean", "relay_heuristic", "single_robot_room")
