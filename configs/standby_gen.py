"""Standby across generated maps: at every boundary between two legs of each map's relay route
(`relay_mjx.envs.standby.relay_tasks`: beside a corridor's entry while the parcel crosses a
room, and in the room beyond its exit while the parcel comes through it), from scratch (a warm start
from a published standby: ``--set init_from=results/policies/standby`` with that policy's
``sac.hidden_sizes``).

A batch of 256 maps of generator seeds 0-255 (`relay_mjx.maps.generate`; seeds 9000-9999 are
held out and refused): one compiled step, each reset draws a (map, task) entry; every 2M env
steps the batch moves on to the next 256 seeds. In the relay: ``--standby standby_gen``.
"""

from relay_mjx.training.config import train_config


def get_config():
  c = train_config("standby_gen", "standby", lesson=1)
  c.env.maps = "gen:0-255"
  c.env.relay_legs = True
  c.train.num_timesteps = 5_000_000
  c.train.max_wall_time_s = 300.0
  c.train.map_refresh_every = 2_000_000  # then the next 256 seeds: fresh maps, never the same few
  return c
