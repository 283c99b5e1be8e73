"""Corridor Helper Pushing, lesson 2 (the maze's long corridor that turns twice, maps/maze.txt, curriculum 1 -> 2), guided by the Affordance Net (harvest, pre-train, joint training)."""

from relay_mjx.training.config import corridor_config


def get_config():
  return corridor_config("corridor_l2", lesson=2, affordance=True)
