"""Corridor Helper Pushing, lesson 2 (the maze corridor that turns twice), with affordance.

maps/maze.txt, trained as the curriculum 1 -> 2 in one process, guided by the Affordance Net
(harvest, pre-train, then joint training with SAC).
"""

from relay_mjx.training.config import corridor_config


def get_config():
  return corridor_config("corridor_l2", lesson=2, affordance=True)
