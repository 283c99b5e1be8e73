"""Corridor Helper Pushing, lesson 1 (maps/corridor.txt), plain SAC: corridor_l1's baseline."""

from relay_mjx.training.config import corridor_config


def get_config():
  return corridor_config("corridor_l1_noaff", lesson=1, affordance=False)
