"""One world per map: the envs of a map share its scene and fields, and the relay runs on it."""

import numpy as np
import pytest

import relay_mjx
from relay_mjx.envs.relay import RelayEnv
from relay_mjx.envs.world import World
from relay_mjx.maps import fields as F
from relay_mjx.relay.route import derive_route
from relay_mjx.relay.run import heuristic_skills


def test_envs_of_one_map_share_one_world_and_the_fields_are_the_maps():
  a = relay_mjx.make_env("room", lesson=1)
  b = relay_mjx.make_env("room", lesson=3)
  assert a.world is b.world and a.scene is b.scene  # one scene built for both
  # the same map read twice is the same world (keyed by content, not by object)
  c = relay_mjx.make_env("room", map=relay_mjx.load_map("room"), lesson=2)
  assert c.world is a.world
  # another scene (two robots) is another world, on the same map
  two = relay_mjx.make_env("room", lesson=1, scene=dict(num_robots=2))
  assert two.world is not a.world and two.world.num_robots == 2
  # the env's field is the map's distance field to T, exactly
  lay = a.layout
  want = F.distance_field(lay, lay.xy_to_cell(lay.target)[None], a.config.field_clearance,
                          a.config.field_slope)
  np.testing.assert_array_equal(np.asarray(a.fields.dist[0]), np.asarray(want, np.float32))


def test_a_world_names_a_missing_goal():
  w = relay_mjx.make_env("room", lesson=1).world
  with pytest.raises(ValueError, match="no handover zone 7"):
    w.goal_cells(7)
  corridor = relay_mjx.load_map("corridor")
  spec = w.spec
  wc = World.of(corridor, spec)
  assert wc is not w and wc.goal_cells(1).shape[1] == 2
  # a zone's robot-clearance field is 0 on the zone and grows away from it
  zf = np.asarray(wc.zone_field(1, 2.0))
  cells = corridor.zone_cells(1)
  assert np.all(zf[tuple(cells.T)] == 0.0) and zf.max() > 1.0


def test_the_relay_runs_every_leg_on_one_world():
  lay = relay_mjx.load_map("maze")
  route = derive_route(lay)
  skills = heuristic_skills()
  env = RelayEnv(lay, route, skills.configs)
  assert len(env.leg_envs) == len(route.legs) >= 3
  assert all(e.world is env.world for e in env.leg_envs)
  assert env.scene is env.world.scene and env.world.num_robots == env.num_robots
  # robots start at the map's digits
  for i, xy in lay.robot_starts.items():
    np.testing.assert_allclose(np.asarray(env.world.park[i]), xy, atol=1e-6)
  # skills trained in different scenes cannot share one: a clear error, not a silent mix
  odd = {k: v.copy_and_resolve_references() for k, v in skills.configs.items()}
  with odd["corridor"].unlocked():
    odd["corridor"].scene.robot_mass = 5.0
  with pytest.raises(ValueError, match="scene configs differ"):
    RelayEnv(lay, route, odd)
