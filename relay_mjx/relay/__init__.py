"""The asynchronous relay: a map's route (`route`), the coordinator's rules (`coordinator`)."""
