"""Corridor Helper Pushing, lesson 1 (the straight 3 m corridor of maps/corridor.txt), guided by the Affordance Net (harvest, pre-train, joint training)."""

from relay_mjx.training.config import corridor_config


def get_config():
  return corridor_config("corridor_l1", lesson=1, affordance=True)
