"""Corridor Helper Pushing, lesson 1 (the straight 3 m corridor of maps/corridor.txt), plain SAC: the no-affordance baseline of corridor_l1."""

from relay_mjx.training.config import corridor_config


def get_config():
  return corridor_config("corridor_l1_noaff", lesson=1, affordance=False)
