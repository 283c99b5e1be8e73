"""Standby on maps/corridor.txt, in both places the relay needs it: beside the corridor's entry
(zone 0) while the heuristic pusher brings the parcel across the room from P, and in the room
beyond its exit (zone 1) while the pusher brings it through the corridor
(relay_mjx/envs/standby.py)."""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("standby", "standby", lesson=1)
  c.env.tasks = ((-1, 0, 1), (0, 1, -1))  # (start, wait, next): entry, then exit
  c.train.num_timesteps = 5_000_000
  c.train.max_wall_time_s = 300.0
  return c
