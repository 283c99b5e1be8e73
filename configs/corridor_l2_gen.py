"""Corridor Helper Pushing across generated maps: every corridor leg of each map's relay, with
the Affordance Net, warm-started from corridor_l2.

A batch of 256 maps: 224 of generator seeds 0-223 (`relay_mjx.maps.generate`: corridors of
random length, width 6-8 cells and 0-3 turns; seeds 9000-9999 are held out and refused) and the
shipped maze and corridor maps 16 times each: one compiled step, each reset draws its map; every
2M env steps the generated part moves on to the next 224 seeds, the shipped maps stay. Without
them (``gen:0-255``, the first GPU run, 1a08ea6) the policy forgot the maze's long corridor (0.125
there, 0.972 on held-out maps: results/transfer_corridor_gen_gpu.json at 141eb08). Evaluate on maps it never saw with `python -m
relay_mjx.evaluate --run results/policies/corridor_l2_gen --maps maps/heldout`.
"""

from relay_mjx.training.config import corridor_config


def get_config():
  c = corridor_config("corridor_l2_gen", lesson=2, affordance=True)
  c.curriculum.lessons = ()  # warm-started from the lesson-2 policy: no lesson 1 first
  c.curriculum.budget_s = ()
  c.env.maps = "gen:0-223+maze*16+corridor*16"
  c.env.relay_legs = True
  c.train.map_refresh_every = 2_000_000  # then the next 256 seeds: fresh maps, never the same few
  c.init_from = "results/policies/corridor_l2"
  return c
