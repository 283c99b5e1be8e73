"""Corridor Helper Pushing, lesson 2 (the maze corridor), plain SAC: corridor_l2's baseline."""

from relay_mjx.training.config import corridor_config


def get_config():
  return corridor_config("corridor_l2_noaff", lesson=2, affordance=False)
