"""Room Pushing, lesson 3, across generated maps: every room leg of each map's relay (P -> the
first corridor's zone, the last corridor's exit -> T), warm-started from room_l3.

A batch of 256 maps of generator seeds 0-255 (`relay_mjx.maps.generate`, default spec; seeds
9000-9999 are held out and refused), two room legs each: one compiled step, each reset draws its
map. Evaluate on maps it never saw with `python -m relay_mjx.evaluate --run
results/policies/room_l3_gen --maps maps/heldout`.
"""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("room_l3_gen", "room", lesson=3)
  c.env.maps = "gen:0-255"
  c.env.relay_legs = True
  c.train.map_refresh_every = 2_000_000  # then the next 256 seeds: fresh maps, never the same few
  c.init_from = "results/policies/room_l3"
  return c
