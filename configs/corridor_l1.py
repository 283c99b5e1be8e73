"""Corridor Helper Pushing, lesson 1 (the straight corridor of maps/corridor.txt), with affordance.

Guided by the Affordance Net: harvest, pre-train, then joint training with SAC.
"""

from relay_mjx.training.config import corridor_config


def get_config():
  return corridor_config("corridor_l1", lesson=1, affordance=True)
