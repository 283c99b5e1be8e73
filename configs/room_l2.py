"""Room Pushing, lesson 2 (robot starts 0.6-1.5 m from the parcel)."""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("room_l2", "room", lesson=2)
  return c
