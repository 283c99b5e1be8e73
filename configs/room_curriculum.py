"""Room Pushing, all three lessons in one process: advance when eval success passes 0.9."""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("room_curriculum", "room", lesson=1)
  c.curriculum.lessons = (1, 2, 3)
  c.curriculum.advance_at = 0.9
  c.train.max_wall_time_s = 1500.0  # split evenly over the lessons unless budget_s is set
  return c
