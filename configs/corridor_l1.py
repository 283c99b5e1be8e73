"""Corridor Helper Pushing, lesson 1 (the straight corridor of maps/corridor.txt), plain SAC.

This is the baseline without affordance guidance; the affordance-guided learner joins it later.
"""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("corridor_l1", "corridor", lesson=1)
  return c
