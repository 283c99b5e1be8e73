"""Standby: wait near handover zone 1 of maps/corridor.txt, off the parcel's path, while the
heuristic pusher brings the parcel through the corridor (relay_mjx/envs/standby.py)."""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("standby", "standby", lesson=1)
  c.train.num_timesteps = 5_000_000
  c.train.max_wall_time_s = 300.0
  return c
