"""Maps as data: one env over a batch of maps (padded fields, a wall pool, the map in the state)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import relay_mjx
from relay_mjx.envs import default_config
from relay_mjx.envs.corridor import CorridorEnv
from relay_mjx.envs.room import RoomEnv
from relay_mjx.envs.standby import StandbyEnv
from relay_mjx.maps.layout import parse_map
from relay_mjx.maps.sets import load_maps

# Two rooms of different sizes. In OPEN the row of robot 0 is free to the right; in WALLED a
# wall block stands 1 m to the right of robot 0, on the same row.
OPEN = """\
##########################
#........................#
#........................#
#........................#
#....P..............T....#
#........................#
#........................#
#........................#
#..0.....................#
#........................#
#........................#
##########################
"""
WALLED = """\
####################
#..................#
#..................#
#..................#
#....P.........T...#
#..................#
#..................#
#..................#
#..................#
#.........###......#
#..0......###......#
#.........###......#
#..................#
####################
"""


def _room_cfg(lesson=1):
  cfg = default_config("room", lesson)
  cfg.lesson = lesson
  return cfg


@pytest.fixture(scope="module")
def pair():
  maps = [parse_map(OPEN, "open"), parse_map(WALLED, "walled")]
  batch = RoomEnv(_room_cfg(), layouts=maps)
  singles = [RoomEnv(_room_cfg(), m) for m in maps]
  return maps, batch, singles


def test_each_map_of_a_batch_sees_its_own_fields_and_goal(pair):
  maps, batch, singles = pair
  assert batch.num_maps == 2 and batch.layout.shape == (14, 26)  # one padded grid
  rng = np.random.default_rng(0)
  for k, single in enumerate(singles):
    for _ in range(4):
      cells = np.asarray(single._robot_cells)
      robot = cells[rng.integers(len(cells))]
      parcel = np.asarray(single._parcel_cells)[rng.integers(len(single._parcel_cells))]
      data = single.make_data(jnp.asarray(parcel), jnp.float32(0.3), single._park.at[0].set(
          jnp.asarray(robot)))
      want = single.flatten(single.observe(single.geometry(data, jnp.int32(0)), jnp.zeros(2)))
      got = batch.flatten(batch.observe(batch.geometry(data, jnp.int32(0), m=k), jnp.zeros(2)))
      np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=1e-5)
  # the two maps' goals differ, and each is its own map's T
  np.testing.assert_allclose(np.asarray(batch._goal_xy_all[:, 0]),
                             np.stack([m.target for m in maps]), atol=1e-6)


def test_a_robot_driven_into_a_wall_of_one_map_stops_while_in_the_other_it_runs_on(pair):
  maps, batch, _ = pair
  start = maps[0].robot_starts[0]
  assert np.allclose(start, maps[1].robot_starts[0])  # the same spot in both maps
  parcel = jnp.asarray(maps[0].parcel_start, jnp.float32)

  def run(m):
    state = batch.reset(jax.random.PRNGKey(0))
    data = batch.make_data(parcel, jnp.float32(0.0), batch._park_all[m].at[0].set(
        jnp.asarray(start, jnp.float32)))
    state = state.replace(data=data, info=dict(state.info, map=jnp.int32(m),
                                               frame=jnp.asarray([1.0, 0.0])))
    step = jax.jit(batch.step)
    for _ in range(30):  # 3 s at full speed to the right: 1.5 m
      state = step(state, jnp.asarray([1.0, 0.0]))
    return float(state.data.qpos[batch.scene.robot_qpos[0, 0]])

  x_open, x_walled = run(0), run(1)
  wall_face = 1.0  # WALLED's block starts at column 10: x = 1.0 m
  assert x_open > start[0] + 1.2  # ran on
  assert x_walled < wall_face - batch.spec.robot_radius + 0.02  # stopped at the block's face
  assert x_walled > start[0] + 0.4  # and got there


def test_resets_draw_every_map_and_start_in_it(pair):
  maps, batch, _ = pair
  states = jax.jit(jax.vmap(batch.reset))(jax.random.split(jax.random.PRNGKey(1), 128))
  m = np.asarray(states.info["map"])
  assert set(m.tolist()) == {0, 1} and 30 < (m == 1).sum() < 98
  robot = states.data.qpos[:, batch.scene.robot_qpos[0]]
  clear = np.asarray(jax.vmap(batch.clearance_at)(robot, states.info["map"]))
  assert (clear >= batch.spec.robot_radius).all()  # clear of its own map's walls
  # WALLED's block (x 1.0-1.3 m, y 0.2-0.5 m) is wall: no robot of map 1 starts in it, while
  # in OPEN that place is floor like any other
  block = np.asarray((robot[:, 0] > 0.95) & (robot[:, 0] < 1.35) & (robot[:, 1] > 0.15)
                     & (robot[:, 1] < 0.55))
  assert not (block & (m == 1)).any()


def test_relay_legs_give_one_task_per_room_leg_of_the_route():
  maze = relay_mjx.load_map("maze")
  cfg = _room_cfg(3)
  cfg.relay_legs = True
  env = RoomEnv(cfg, maze)
  assert env.num_maps == 2  # P -> zone 0, zone 3 -> T
  assert env.map_tasks == [(-1, 0), (3, -1)]
  np.testing.assert_allclose(np.asarray(env._goal_xy_all[1, 0]), maze.target, atol=1e-6)
  # the second leg's starts lie in T's room, not P's
  lab = env._room(maze, (3, -1))
  assert lab[tuple(maze.xy_to_cell(maze.target))] and not lab[tuple(maze.xy_to_cell(
      maze.parcel_start))]
  corr = default_config("corridor", 2)
  corr.relay_legs = True
  c = CorridorEnv(corr, maze)
  assert c.map_tasks == [(0, 3)]


def test_bad_batches_are_refused_clearly():
  with pytest.raises(ValueError, match="held out"):
    load_maps("gen:8990-9010")
  with pytest.raises(ValueError, match="gen:FIRST-LAST"):
    load_maps("gen:7")
  with pytest.raises(ValueError, match="share their cell size"):
    RoomEnv(_room_cfg(), layouts=[parse_map(OPEN), parse_map("cell 0.2\n" + OPEN)])
  # a map given explicitly wins over the config's batch (evaluate --map, the relay's legs)
  cfg = _room_cfg()
  cfg.maps = "gen:0-3"
  env = relay_mjx.make_env("room", map="room", config=cfg)
  assert env.num_maps == 1 and env.config.maps == ""
  with pytest.raises(ValueError, match="not both"):
    relay_mjx.make_env("room", map="room", maps="gen:0-3")


def test_map_blocks_step_past_the_held_out_seeds_and_never_repeat():
  from relay_mjx.maps.generate import HELDOUT_SEEDS
  from relay_mjx.maps.sets import generated_seeds, map_block
  assert map_block("gen:0-255", 0) == "gen:0-255" and map_block("maps/heldout", 3) == "maps/heldout"
  seen = set()
  for k in range(60):  # 60 blocks of 256 seeds: across the held-out range
    seeds = set(generated_seeds(map_block("gen:0-255", k)))
    assert len(seeds) == 256 and not seeds & seen and not seeds & set(HELDOUT_SEEDS)
    seen |= seeds


def test_a_mixed_spec_weights_its_parts_and_moves_only_its_generated_maps():
  from relay_mjx.maps.sets import generated_seeds, map_block
  spec = "gen:0-2+corridor*3+room"
  lays = load_maps(spec)
  assert len(lays) == 3 + 3 + 1
  from relay_mjx.maps.layout import load_map
  for lay, want in zip(lays[3:], ["corridor"] * 3 + ["room"]):
    assert (lay.chars == load_map(want).chars).all()
  assert list(generated_seeds(spec)) == [0, 1, 2]
  # the shipped maps stay in every block; the generated ones are fresh
  assert map_block(spec, 2) == "gen:6-8+corridor*3+room"
  assert map_block("maze*4+corridor", 5) == "maze*4+corridor"
  for bad, why in [("gen:0-2+gen:5-6", "at most one gen"), ("corridor*0", "N >= 1"),
                   ("corridor++room", "empty part"), ("gen:8999-9001+room", "held out")]:
    with pytest.raises(ValueError, match=why):
      load_maps(bad)


def test_training_moves_on_to_fresh_maps(tmp_path, monkeypatch):
  """A run on a stream of generated maps (train.map_refresh_every) trains on the next block of
  seeds once the env steps pass the refresh point, and says which blocks in eval.json. The
  envs, the learner and the loop are real; its SGD and acting steps only count env steps (real
  training is tested in test_training.py), and evaluations are faked."""
  from relay_mjx.agents.sac import SAC
  from relay_mjx.training import loop
  from relay_mjx.training.config import apply_cpu_profile, apply_overrides, load
  cfg = load("room_l3_gen")
  cfg.unlock()
  apply_cpu_profile(cfg)
  apply_overrides(cfg, [
      "sac.num_envs=4", "sac.batch_size=16", "sac.hidden_sizes=(16,16)", "sac.min_replay_size=8",
      "sac.max_replay_size=400", "env.episode_length=20", "train.steps_per_call=4",
      "train.eval_every=100000", "train.num_timesteps=32", "train.progress_bar=False",
      "train.map_refresh_every=16", "train.final_eval_episodes=4", "env.maps=gen:0-1",
      "init_from=", "train.stop_at_target=False",
      # its acting and SGD steps and its evaluations are faked: compiling the real ones ahead
      # (train.precompile, on in the CPU profile) would build programs that never run
      "train.precompile=False"])
  built = []
  real_build = loop.build_envs

  def build_envs(cfg, lesson=None, block=0, sizes=None):
    out = real_build(cfg, lesson, block, sizes)
    built.append({l.chars.tobytes() for l in out[0].layouts})
    return out

  def steps(self, ts, env_state, buffer_state, n, *_):  # acting and SGD: env steps counted
    m = dict(episodes=0.0, episode_return_sum=0.0, episode_success_sum=0.0,
             episode_length_sum=0.0)
    return ts.replace(env_steps=ts.env_steps + n * 4), env_state, buffer_state, m
  monkeypatch.setattr(loop, "build_envs", build_envs)
  # two maps a batch vary more than a training run's 256: headroom enough for the next two
  from relay_mjx.envs import push
  monkeypatch.setattr(push, "grow", lambda n: 2 * int(n))
  agents = []
  real_sac = loop.SAC
  monkeypatch.setattr(loop, "SAC", lambda *a, **k: agents.append(real_sac(*a, **k)) or agents[-1])
  monkeypatch.setattr(SAC, "train_steps", steps)  # (the replay fill is its first steps)
  never = lambda env, agent, ts, key, episodes, sample=False, batch=0: dict(
      success=0.0, success_ci95=[0.0, 0.0], episodes=episodes, length=1.0, nonfinite=0,
      **{"return": 0.0})
  monkeypatch.setattr(loop, "_evaluate", never)
  final = loop.train(cfg, str(tmp_path / "run"))
  assert final["maps_trained_on"] == ["gen:0-1", "gen:2-3"]
  assert len(built) == 2 and not built[0] & built[1]  # the second batch: other maps
  assert final["env_steps"] == 32  # calls of 16 (4 steps of 4 envs) up to 32
  # the second batch was built in the background while the first trained (MapPrefetch), and
  # no batch past the last one the run reaches
  # the fresh maps fit the first batch's (padded) arrays: the learner, and so its compiled
  # steps, are kept; only the env's arrays changed
  assert len(agents) == 1, agents
  [refresh] = final["map_refreshes"]
  assert refresh["kept_compiled"] and refresh["maps"] == "gen:2-3", refresh


def test_fresh_maps_of_the_same_sizes_run_in_the_compiled_step():
  """A stream of generated maps pads each batch's arrays with headroom, so the next batch fits
  the same shapes; `PushEnv.load` then moves the env onto it, and a jitted function that takes
  `params` as its argument (as the learner's steps and the eval rollouts do) runs the new maps
  with no new compile and exactly as an env built on them: the same starts and observations,
  and each map's own walls in the physics model."""
  from relay_mjx.training import loop
  from relay_mjx.training.config import apply_cpu_profile, apply_overrides, load
  cfg = load("room_l3_gen")
  cfg.unlock()
  apply_cpu_profile(cfg)
  apply_overrides(cfg, ["env.maps=gen:0-3", "init_from="])
  # four maps a batch vary more than a training run's 256: start from sizes both batches fit
  need = [loop.build_envs(cfg, 3, b)[0].sizes for b in (0, 1)]
  env, _ = loop.build_envs(cfg, 3, 0, sizes={k: max(n[k] for n in need) for k in need[0]})
  fresh, _ = loop.build_envs(cfg, 3, 1, sizes=env.sizes)
  assert fresh.sizes == env.sizes and fresh.num_maps == env.num_maps == 8  # 2 room legs a map
  assert fresh.layouts[0].chars.tobytes() != env.layouts[0].chars.tobytes()

  @jax.jit
  def look(p, keys):
    with env.bind(p):
      s = jax.vmap(env.reset)(keys, jnp.arange(8))
      walls = jax.vmap(lambda m: env.physics_model(m).geom_pos[:env._wall_slots])(jnp.arange(8))
      return s.obs, walls

  def own(e, keys):  # the env's arrays as constants: the program of today's single-batch env
    s = jax.jit(jax.vmap(e.reset))(keys, jnp.arange(8))
    return s.obs, jnp.stack([e.physics_model(m).geom_pos[:e._wall_slots] for m in range(8)])

  keys = jax.random.split(jax.random.PRNGKey(3), 8)
  before = look(env.params, keys)
  for got, want in zip(before, own(env, keys)):
    np.testing.assert_allclose(got, want, atol=1e-5)
  assert env.load(fresh)
  after = look(env.params, keys)
  for got, want in zip(after, own(fresh, keys)):
    np.testing.assert_allclose(got, want, atol=1e-5)
  assert not np.allclose(after[0], before[0]) and not np.allclose(after[1], before[1])
  assert look._cache_size() == 1  # one program for both batches
  # a batch of other array sizes is refused (the caller rebuilds), and nothing changes
  big = loop.build_envs(cfg, 3, 2, sizes={k: v + 16 for k, v in env.sizes.items()})[0]
  assert big.sizes != env.sizes and not env.load(big) and env.layouts == fresh.layouts
  with pytest.raises(ValueError, match="batch of maps"):
    with env.bind({"bank": env.bank}):
      pass


def test_standby_on_a_batch_of_maps_waits_at_each_maps_own_zone():
  """Standby with relay_legs on two maps: one entry per boundary between two legs of each map's
  relay (on the corridor map they are the `standby` config's own two tasks), each entry's
  waiting robot starts in its own map's waiting room, and its zone distance is to its own map's
  zone."""
  from relay_mjx.envs.standby import relay_tasks
  corridor, maze = relay_mjx.load_map("corridor"), relay_mjx.load_map("maze")
  assert relay_tasks(corridor) == [(-1, 0, 1), (0, 1, -1)]
  cfg = default_config("standby")
  cfg.relay_legs = True
  env = StandbyEnv(cfg, layouts=[corridor, maze])
  assert env.map_tasks == [(-1, 0, 1), (0, 1, -1), (-1, 0, 3), (0, 3, -1)]
  assert list(env.map_index) == [0, 0, 1, 1]
  reset = jax.jit(env.reset)
  rooms = {2: env.room_component(maze, maze.parcel_start),  # waits beside zone 0, in P's room
           3: env.room_component(maze, maze.target)}  # waits beyond zone 3, in T's room
  for m, room in rooms.items():
    for k in range(4):
      s = reset(jax.random.PRNGKey(k), m)
      assert int(s.info["map"]) == m
      xy = np.asarray(s.data.qpos[env.scene.robot_qpos[env.active]])
      assert room[tuple(maze.xy_to_cell(xy))], (m, xy)
  # the waiting robot put at maze's zone 3: at its zone in entry 3, far from corridor's zone 1
  z3 = np.asarray(env._zone_xy[3])
  np.testing.assert_allclose(z3, maze.cell_center(maze.zone_cells(3)).mean(0), atol=1e-6)
  s = reset(jax.random.PRNGKey(0), 3)
  q = s.data.qpos.at[env.scene.robot_qpos[env.active]].set(jnp.asarray(z3))
  near = env.standby_geometry(s.data.replace(qpos=q), 3)["zone_dist"]
  other = env.standby_geometry(s.data.replace(qpos=q), 1)["zone_dist"]
  assert float(near) < 0.2 and float(other) > 1.0, (float(near), float(other))
