"""The relay: its route from a map's topology, the coordinator's rules, observations that match the
single-skill envs, a heuristic relay that delivers, and the CLI's report of a map with no relay."""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import RUN_FAST

from relay_mjx.envs import make_env
from relay_mjx.envs.relay import RelayEnv
from relay_mjx.maps.layout import load_map
from relay_mjx.relay import coordinator as C
from relay_mjx.relay.__main__ import main as relay_main
from relay_mjx.relay.route import CORRIDOR, ROOM, START, TARGET, NoRelay, derive_route
from relay_mjx.relay.run import evaluate_relay, heuristic_skills, _bind_heuristics


def test_route_of_the_shipped_maps():
  r = derive_route(load_map("corridor"))
  assert [(l.skill, l.start, l.goal) for l in r.legs] == [
      (ROOM, START, 0), (CORRIDOR, 0, 1), (ROOM, 1, TARGET)]
  assert len({l.robot for l in r.legs}) == 3  # three robots, one leg each
  m = derive_route(load_map("maze"))
  assert [(l.skill, l.start, l.goal) for l in m.legs] == [
      (ROOM, START, 0), (CORRIDOR, 0, 3), (ROOM, 3, TARGET)]
  one = derive_route(load_map("room"))
  assert [(l.skill, l.start, l.goal) for l in one.legs] == [(ROOM, START, TARGET)]


def test_no_robot_is_sent_through_a_corridor_ahead_of_the_parcel():
  import os
  lay = load_map(os.path.join(os.path.dirname(__file__), "..", "maps", "heldout",
                              "map_9001.txt"))
  r = derive_route(lay)
  assert len(r.legs) == 3 and len(lay.robot_starts) == 2
  # robot 1 starts beyond the corridor: it could drive to the corridor's entry only through the
  # corridor the parcel is about to enter, so robot 0 pushes on through it and robot 1 takes
  # the parcel in its own room
  assert [l.robot for l in r.legs] == [0, 0, 1]
  # with the corridor floor open, robot 1 could reach the entry: the rule, not the map, decides
  from relay_mjx.relay.route import _reachable, corridor_floor
  entry = lay.xy_to_cell(lay.zone_center(r.legs[1].start))
  assert 1 in _reachable(lay, entry, lay.robot_starts, None)
  floor = corridor_floor(lay, r.legs[1].start, r.legs[1].goal)
  assert floor.sum() > 0 and not (floor & (lay.handover_zone >= 0)).any()
  assert 1 not in _reachable(lay, entry, lay.robot_starts, floor)


def _strip(text, chars):
  return "\n".join("".join("." if ch in chars else ch for ch in line)
                   for line in text.splitlines()) + "\n"


def _corridor_text():
  import os
  from relay_mjx.shipped import shipped_dir
  with open(os.path.join(shipped_dir("maps"), "corridor.txt"), encoding="utf-8") as f:
    return f.read()


def test_a_corridor_with_three_mouths_is_a_corridor_leg_between_the_zones_passed():
  """A junction is one corridor with three zones: the parcel enters at zone 0 and leaves at
  zone 1, so that stretch is a corridor leg with handovers at both mouths (it used to be left
  out of the route, and the room skill was sent through the corridor from P to T)."""
  import os
  from relay_mjx.maps.generate import corridor_pieces
  lay = load_map(os.path.join(os.path.dirname(__file__), "..", "maps", "examples", "junction.txt"))
  assert corridor_pieces(lay) == [(0, 1, 2)]
  r = derive_route(lay)
  assert [(l.skill, l.start, l.goal) for l in r.legs] == [
      (ROOM, START, 0), (CORRIDOR, 0, 1), (ROOM, 1, TARGET)]
  # robot 3, below the branch, could reach zone 0 only through the corridor ahead of the parcel
  assert 3 not in {l.robot for l in r.legs}
  assert r.zones == (0, 1)


@pytest.mark.parametrize("chars, match", [("T", "target 'T'"), ("012", "no robot start")])
def test_a_map_with_no_relay_raises_one_clear_line(chars, match):
  text = _strip(_corridor_text(), chars)
  with pytest.raises(NoRelay, match=match):
    derive_route(load_map(text))


def test_robots_numbered_with_a_gap_are_no_relay():
  """The relay's scene holds robots 0..N-1: a map of robots 0, 2, 3 would get a robot 1 parked
  at a spot no map chose, so it is refused, naming the missing robot."""
  text = _corridor_text()
  assert ".1.." in text
  with pytest.raises(NoRelay, match=r"map's are 0, 2, 3 \(no robot 1\)"):
    derive_route(load_map(text.replace(".1..", ".3..", 1)))


def test_the_cli_reports_a_map_with_no_relay(tmp_path, capsys):
  path = tmp_path / "no_robots.txt"
  path.write_text(_strip(_corridor_text(), "012"))
  assert relay_main(["--map", str(path), "--heuristic", "--episodes", "2"]) == 2
  err = capsys.readouterr().err.strip()
  assert err.startswith("relay_mjx.relay: no valid relay:") and "no robot start" in err
  assert len(err.splitlines()) == 1


def test_coordinator_roles():
  leg_robot = jnp.asarray([0, 1, 2])
  for k, want in [(0, [C.ACTIVE, C.STANDBY, C.STANDBY]), (1, [C.HOLD, C.ACTIVE, C.STANDBY]),
                  (2, [C.HOLD, C.HOLD, C.ACTIVE])]:
    up = C.upcoming_leg(k, leg_robot, 3)
    assert C.roles(k, leg_robot, up, 3).tolist() == want
  assert C.upcoming_leg(0, leg_robot, 3).tolist() == [-1, 1, 2]
  # a robot serving two legs stays active across them; an unused robot holds
  reuse = jnp.asarray([0, 1, 1])
  assert C.roles(1, reuse, C.upcoming_leg(1, reuse, 3), 3).tolist() == [C.HOLD, C.ACTIVE,
                                                                        C.HOLD]
  # never all idle: at every leg of any assignment exactly one robot is active
  rng = np.random.default_rng(0)
  for _ in range(20):
    lr = jnp.asarray(rng.integers(0, 4, size=5))
    for k in range(5):
      roles = C.roles(k, lr, C.upcoming_leg(k, lr, 4), 4)
      assert int(jnp.sum(roles == C.ACTIVE)) == 1
  # holding robots back off the parcel, and only when near it
  a = C.retreat(jnp.asarray([[1.0, 0.0], [5.0, 0.0]]), jnp.asarray([0.5, 0.0]), 0.7)
  np.testing.assert_allclose(np.asarray(a), [[1.0, 0.0], [0.0, 0.0]], atol=1e-6)


def test_a_parcel_waits_for_its_next_robot_only_as_long_as_the_patience():
  """`coordinator.handover`: a handover waits for the incoming robot, up to ``patience`` steps
  of waiting; with patience 0 it waits for ever; the last leg's goal is no handover."""
  b = jnp.bool_
  def h(at_goal, last, in_place, waited, patience):
    return tuple(bool(x) for x in C.handover(b(at_goal), b(last), b(in_place),
                                             jnp.int32(waited), patience))
  # (hand, waiting, forced)
  assert h(True, False, True, 0, 150) == (True, False, False)  # in place: at once
  assert h(True, False, False, 0, 150) == (False, True, False)  # not in place: wait
  assert h(True, False, False, 149, 150) == (False, True, False)
  assert h(True, False, False, 150, 150) == (True, False, True)  # patience spent: taken over
  assert h(True, False, False, 10_000, 0) == (False, True, False)  # 0: for ever
  assert h(False, False, False, 10_000, 150) == (False, False, False)  # not at the zone
  assert h(True, True, False, 10_000, 150) == (False, False, False)  # the target: delivered
  # vmapped over episodes, as the relay env runs it
  hand, wait, forced = jax.vmap(lambda w: C.handover(b(True), b(False), b(False), w, 3))(
      jnp.arange(6, dtype=jnp.int32))
  assert hand.tolist() == forced.tolist() == [False] * 3 + [True] * 3
  assert wait.tolist() == [True] * 3 + [False] * 3


@pytest.fixture(scope="module")
def corridor_relay():
  lay = load_map("corridor")
  sk = heuristic_skills()
  env = RelayEnv(lay, derive_route(lay), sk.configs)
  return env, _bind_heuristics(env, sk)


def test_relay_observations_equal_the_single_skill_envs(corridor_relay):
  env, _ = corridor_relay
  corridor = make_env("corridor", map=load_map("corridor"), lesson=1,
                      goal_beyond=env.config.handover_depth)
  parcel, yaw = jnp.asarray([3.0, 1.15]), jnp.float32(0.1)
  pusher = jnp.asarray([2.7, 1.1])
  robots = env._robot_starts.at[env.legs[1].robot].set(pusher)
  data = env.leg_envs[0].make_data(parcel, yaw, robots)
  prev = jnp.zeros((env.num_robots, 2)).at[env.legs[1].robot].set(jnp.asarray([0.3, -0.2]))
  _, obs, _ = env.leg_view(1, data, prev)
  single = corridor.make_data(parcel, yaw, pusher[None])
  want = corridor.flatten(corridor.observe(corridor.geometry(single, jnp.int32(0)),
                                           jnp.asarray([0.3, -0.2])))
  np.testing.assert_allclose(np.asarray(obs), np.asarray(want), atol=1e-5)


def test_the_heuristic_relay_delivers_on_the_straight_corridor(corridor_relay):
  env, sk = corridor_relay
  # runtime-bound 1200-step rollouts: XLA's default level, not the suite's 0 (tests/conftest.py)
  r = evaluate_relay(env, sk.act, jax.random.PRNGKey(0), 4, steps=1200,
                     compiler_options=RUN_FAST)
  assert r["delivered"].mean() >= 0.75
  assert np.all(r["handovers"][r["delivered"]] == 2)  # P -> zone 0 -> zone 1 -> T
  # each standby robot was in place in time: no handover was forced by the patience, and the
  # parcel never waited as long as that at a zone
  assert np.all(r["forced_handovers"] == 0)
  assert np.all(r["wait_steps"] < env.config.handover_patience)
  assert np.all(r["t_delivered"][r["delivered"]] < 1200)
  # stopping once all have delivered (the default) changes no outcome: all 1200 steps, the
  # same compiled program
  full = evaluate_relay(env, sk.act, jax.random.PRNGKey(0), 4, steps=1200,
                        compiler_options=RUN_FAST, stop_early=False)
  for k, v in full.items():
    np.testing.assert_array_equal(r[k], v, err_msg=k)


def test_relay_episodes_in_chunks_end_as_in_one_batch():
  """On a CPU the relay steps its episodes in chunks (`cpu_chunk`: jaxlib's batched Cholesky
  deadlocked a 2-core machine at 1000 episodes): each episode's outcome is that of the one
  batch, every chunk one call of one compiled program (the last padded), and the chunk follows
  the scene's size."""
  from typing import NamedTuple
  from relay_mjx.relay.run import cpu_chunk

  class S(NamedTuple):
    x: jax.Array
    key: jax.Array
    steps: jax.Array
    delivered: jax.Array
    t_delivered: jax.Array
    handovers: jax.Array
    collisions: jax.Array
    interference: jax.Array
    wait_steps: jax.Array
    forced_handovers: jax.Array

  traced = []

  class Fake:  # a parcel delivered once a random walk passes 1; counters stop then, as in RelayEnv
    config = dataclasses.make_dataclass("C", [("episode_length", int, 18)])()

    def reset(self, key):
      traced.append(1)
      z = jnp.int32(0)
      return S(jax.random.uniform(key), key, z, jnp.bool_(False), z, z, z, z, z, z)

    def step(self, s, act):
      x = s.x + 0.1 * act(jax.random.uniform(jax.random.fold_in(s.key, s.steps)))
      done = s.delivered | (x > 1.0)
      return s._replace(x=x, steps=s.steps + 1, delivered=done,
                        handovers=s.handovers + ~s.delivered,
                        t_delivered=jnp.where(done & ~s.delivered, s.steps + 1, s.t_delivered))

  key = jax.random.PRNGKey(3)
  whole = evaluate_relay(Fake(), lambda u: u, key, 7, chunk=7)
  n = len(traced)
  parts = evaluate_relay(Fake(), lambda u: u, key, 7, chunk=3)  # 3 + 3 + 1 (padded to 3)
  assert len(traced) == n + 1  # one compile for the three calls
  assert set(whole) == set(parts) and whole["delivered"].shape == (7,)
  for k in whole:
    np.testing.assert_array_equal(whole[k], parts[k], err_msg=k)
  assert 0 < whole["delivered"].sum() < 7 and len(set(whole["t_delivered"].tolist())) > 2

  class Scene:  # nv: a bigger scene, smaller chunks (each call's Cholesky kept inline)
    def __init__(self, nv):
      self.scene = type("Sc", (), {"mj_model": type("M", (), {"nv": nv})()})()
  assert cpu_chunk(Scene(9)) > cpu_chunk(Scene(15)) >= 1 and cpu_chunk(Scene(9)) < 1000
  assert cpu_chunk(Scene(9)) * 9 ** 3 <= 200_000


def test_trained_skills_sample_and_the_mean_is_the_policy_itself():
  from relay_mjx.agents.policy import observation_size
  from relay_mjx.relay.run import trained_skills
  sk = trained_skills("results/policies", dict(room="room_l3", corridor="heuristic"))
  # a skill not named runs the relay's default (the learned standby), a named one what it names
  assert sk.sources == dict(room="room_l3", corridor="heuristic", standby="standby_gen")
  assert sk.policies["standby"].env_kind == "standby" and "corridor" not in sk.policies
  mean = dataclasses.replace(sk, sample=False)
  pol = sk.policies["room"]
  obs = make_env("room", config=pol.config.env).reset(jax.random.PRNGKey(0)).obs
  assert obs.shape == (observation_size(pol.config, pol.meta),)
  k1, k2 = jax.random.split(jax.random.PRNGKey(1))
  a1, a2 = sk.act("room", obs, k1), sk.act("room", obs, k2)
  assert not np.allclose(a1, a2)  # a fresh key, a fresh draw
  np.testing.assert_allclose(sk.act("room", obs, k1), a1)  # the same key, the same draw
  np.testing.assert_allclose(mean.act("room", obs, k1), sk.policies["room"](obs), atol=1e-6)
  np.testing.assert_allclose(mean.act("room", obs, k1), mean.act("room", obs, k2))
  assert np.all(np.abs(np.asarray(a1)) <= 1.0)
  with pytest.raises(ValueError, match=r"unknown skill\(s\) \['stanby'\]"):
    trained_skills("results/policies", dict(stanby="heuristic"))  # a typo is not ignored


def test_a_policy_digest_names_its_files_not_their_place(tmp_path):
  """The digest a relay report records per skill: the same for a copy of a policy elsewhere,
  another when any of its files changes (a policy republished under the same name)."""
  import shutil
  from relay_mjx.agents.policy import policy_digest
  from relay_mjx.relay.run import trained_skills
  sk = trained_skills("results/policies", dict(room="room_l3", corridor="heuristic"))
  assert sk.digests == dict(room=policy_digest("results/policies/room_l3"),
                            standby=policy_digest("results/policies/standby_gen"))
  assert sk.digests["room"] != sk.digests["standby"]
  copy = tmp_path / "room_l3"
  shutil.copytree("results/policies/room_l3", copy)
  assert policy_digest(str(copy)) == sk.digests["room"]
  marker = copy / "relay_mjx.json"
  marker.write_text(marker.read_text() + " ")
  assert policy_digest(str(copy)) != sk.digests["room"]


def test_the_cli_resumes_a_report_cut_short(tmp_path, capsys):
  """--resume keeps the rows an earlier run of the same settings finished (not run again: no
  compile here) and names their commit; a report of other settings is refused in one line."""
  from relay_mjx.relay.run import relay_env_config
  out = tmp_path / "r.json"
  row = dict(success=0.5, episodes=2, wall_time_s=-1.0)  # -1: a mark no fresh row has
  old = dict(name="relay", map="corridor", seeds=[0], episode_steps=3, commit="abc",
             device="gpu", route=derive_route(load_map("corridor")).describe(),
             skills=heuristic_skills().sources, policy_digests={}, sample=True,
             relay_config=json.loads(json.dumps(relay_env_config(0).to_dict())), relay=row,
             relay_heuristic=row, rows_pending=["single_robot_room"])
  out.write_text(json.dumps(old))
  # (a report from before the handover patience: its parcels waited at a zone for ever)
  base = ["--map", "corridor", "--heuristic", "--steps", "3", "--out", str(out), "--resume",
          "--baselines", "relay_heuristic"]
  args = base + ["--patience", "0"]
  assert relay_main(args + ["--episodes", "2"]) == 0
  rep = json.loads(out.read_text())
  for name in ("relay", "relay_heuristic"):
    assert rep[name]["wall_time_s"] == -1.0 and rep[name]["commit"] == "abc"
  assert "rows_pending" not in rep and rep["commit"] != "abc"
  capsys.readouterr()
  assert relay_main(args + ["--episodes", "3"]) == 2
  err = capsys.readouterr().err.strip()
  assert "--resume" in err and "this run 3" in err and len(err.splitlines()) == 1
  # (the hand-written report above had no impl: a report from before --impl, kept as MJX-JAX's)
  # the finished report is MJX-JAX's: its rows are no Warp run's
  assert rep["impl"] == "jax"
  assert relay_main(args + ["--episodes", "2", "--impl", "warp"]) == 2
  err = capsys.readouterr().err.strip()
  assert "impl 'jax'" in err and "this run 'warp'" in err and len(err.splitlines()) == 1
  # nor a run of another handover patience (the default, 150), nor a negative one
  assert rep["handover_patience"] == 0
  assert relay_main(base + ["--episodes", "2"]) == 2
  err = capsys.readouterr().err.strip()
  assert "handover_patience 0" in err and "this run 150" in err and len(err.splitlines()) == 1
  with pytest.raises(SystemExit):
    relay_main(base + ["--episodes", "2", "--patience", "-1"])
  assert "--patience must be at least 0" in capsys.readouterr().err
  # rows of other policy files under the same names (republished, or another --runs), of mean
  # actions where this run samples, of another route or relay config are not kept either; a
  # report from before these were recorded cannot be checked, and is refused too
  for key, value, said in (("policy_digests", {"room": "0123"}, "policy_digests"),
                           ("sample", False, "sample False"),
                           ("route", "room P -> T (robot 0)", "route"),
                           ("relay_config", {**old["relay_config"], "radius": 9.0},
                            "relay_config")):
    out.write_text(json.dumps({**old, key: value}))
    assert relay_main(args + ["--episodes", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert said in err and "this run" in err and len(err.splitlines()) == 1, (key, err)
    out.write_text(json.dumps({k: v for k, v in old.items() if k != key}))
    assert relay_main(args + ["--episodes", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert f"written before reports recorded {key}" in err and len(err.splitlines()) == 1


def test_the_cli_writes_its_last_row_before_drawing_the_video(tmp_path, monkeypatch):
  """A failure while drawing --video (no display, Ctrl-C) loses no row: the report holds every
  row it ran, none pending, before the drawing starts."""
  import relay_mjx.relay.run as run
  row = dict(success=1.0, episodes=2, wall_time_s=-1.0)

  def fake_report(layout, skills, episodes, seed, steps, on_row=None, **kw):
    rep = dict(route=derive_route(layout).describe(), skills=skills.sources, relay=row)
    on_row(rep, [])
    return rep

  def no_display(*a, **kw):
    raise RuntimeError("no display")

  monkeypatch.setattr(run, "relay_report", fake_report)
  monkeypatch.setattr(run, "relay_media", no_display)
  out = tmp_path / "r.json"
  with pytest.raises(RuntimeError, match="no display"):
    relay_main(["--map", "corridor", "--heuristic", "--no-baselines", "--episodes", "2",
                "--video", str(tmp_path / "v"), "--out", str(out)])
  rep = json.loads(out.read_text())
  assert rep["relay"] == row and "rows_pending" not in rep and rep["policy_digests"] == {}
