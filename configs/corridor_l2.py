"""Corridor Helper Pushing, lesson 2 (the long corridor of maps/maze.txt that turns twice), plain SAC.

This is the baseline without affordance guidance; the affordance-guided learner joins it later.
"""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("corridor_l2", "corridor", lesson=2)
  return c
