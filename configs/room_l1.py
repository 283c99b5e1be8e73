"""Room Pushing, lesson 1 (pushing-ready start near the parcel)."""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("room_l1", "room", lesson=1)
  return c
