"""Corridor Helper Pushing, lesson 2 (the maze's long corridor that turns twice, maps/maze.txt, curriculum 1 -> 2), plain SAC: the no-affordance baseline of corridor_l2."""

from relay_mjx.training.config import corridor_config


def get_config():
  return corridor_config("corridor_l2_noaff", lesson=2, affordance=False)
