"""Room Pushing, lesson 3 (robot and parcel random in the room)."""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("room_l3", "room", lesson=3)
  return c
