"""The relay: every robot of a map and the parcel in one scene, each robot running its skill.

`RelayEnv(layout, route, skills)` runs on the map's `World` (relay_mjx.envs.world: one MJX scene
with all the map's robots, the fields) and, for each leg of the route (`relay_mjx.relay.route`),
holds that leg's skill env built on the same world (a `RoomEnv` pushing to the leg's goal, a
`CorridorEnv` from zone to zone). The skill envs are used for their functions of the shared
state alone: geometry of robot i, observation, frame, success. So a
robot's observation is built exactly as its skill's policy was trained on, from the shared state.
Waiting robots see the standby skill's observation (`relay_mjx.envs.standby.standby_view`).

The coordinator's rules (`relay_mjx.relay.coordinator`) decide, every step and per robot, who
pushes (the robot of the current leg), who stands by (a robot with a leg still ahead, at that
leg's start zone), who holds still (no leg ahead), and when the parcel changes hands.

`step(state, act)` takes ``act(skill, obs, key) -> action`` for the skills "room", "corridor"
and "standby"; a policy's action is in its skill env's frame, and the env turns it into world
velocities. ``key`` is a fresh key of the episode's stream for every call (the state carries it),
so a policy may sample its action: `relay_mjx.relay.run.Skills` samples trained SAC policies by
default, because their deterministic mean action has absorbing dead-locks on maps they were not
trained on (docs/relay.md).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import ml_collections
from flax import struct

from relay_mjx.envs import geometry as geo
from relay_mjx.envs.corridor import CorridorEnv
from relay_mjx.envs.room import RoomEnv
from relay_mjx.envs.standby import standby_blocks, standby_view
from relay_mjx.maps.layout import Layout
from relay_mjx.relay import coordinator as C
from relay_mjx.relay.route import ROOM, TARGET, Route
from relay_mjx.sim.scene import step_physics_guarded
from mujoco import mjx


def default_config() -> ml_collections.ConfigDict:
  return ml_collections.ConfigDict(dict(
      episode_length=2500,  # steps before an undelivered episode ends
      max_yaw=0.3,  # the parcel's start yaw, uniform in +-
      # standby: near a zone within `radius` (along free space), out of the route ahead by
      # `path_margin`, off the pusher by `active_margin` (the standby env's defaults)
      radius=0.8, path_margin=0.45, active_margin=0.15,
      clear_radius=0.7,  # a robot with no leg ahead backs off the parcel to this distance (m)
      # a corridor leg followed by a room leg pushes the parcel this far past its exit zone into
      # the room (the zone is the corridor's mouth: a parcel handed over there still stands in
      # the corridor, where the room robot cannot get behind it); 0: hand over in the zone
      handover_depth=0.35,
      # steps a parcel at a zone waits for its next robot to be in place; then that robot takes
      # it over from wherever it is (`coordinator.handover`); 0: wait for ever
      handover_patience=150,
  ))


@struct.dataclass
class RelayState:
  data: mjx.Data
  leg: jax.Array  # () int32 the current leg
  prev_action: jax.Array  # (R, 2) each robot's last action, in its skill's frame
  steps: jax.Array  # () int32
  delivered: jax.Array  # () bool
  t_delivered: jax.Array  # () int32 steps to delivery (episode_length if never)
  handovers: jax.Array  # () int32
  collisions: jax.Array  # () int32 robot-steps in collision
  interference: jax.Array  # () int32 robot-steps a waiting robot stood on the route ahead
  wait_steps: jax.Array  # () int32 steps the parcel waited at a zone for its next robot
  waited: jax.Array  # () int32 steps it has waited at the current zone (0 after each handover)
  forced_handovers: jax.Array  # () int32 handovers made when the patience ran out
  roles: jax.Array  # (R,) int32 each robot's role at the last step (coordinator.ROLES)
  key: jax.Array  # the episode's random stream (policies that sample draw from it)


class RelayEnv:
  def __init__(self, layout: Layout, route: Route, skills: dict[str, ml_collections.ConfigDict],
               config: ml_collections.ConfigDict | None = None):
    """``skills``: the env configs of the "room" and "corridor" skills (a policy's own, so its
    observation matches); map, goals and robot count are set here."""
    self.layout, self.route = layout, route
    self.config = config if config is not None else default_config()
    self.num_robots = max(layout.robot_starts) + 1
    self.legs = route.legs
    self.leg_envs = [self._leg_env(j, skills) for j in range(len(self.legs))]
    base = self.leg_envs[0]
    # one world: every leg's env is a view of the same scene (World.of: same map, same scene)
    self.world = base.world
    odd = [j for j, e in enumerate(self.leg_envs) if e.world is not self.world]
    if odd:
      raise ValueError(f"relay: the skills' scene configs differ (legs {odd} vs leg 0: "
                       f"{[self.legs[j].skill for j in odd]} vs {self.legs[0].skill}); the "
                       f"relay runs every skill in one scene")
    self.scene, self.spec, self._substeps = base.scene, base.spec, base._substeps
    self._robot_starts = self.world.park  # the map's digits (parking spots for the others)
    self._route = jnp.asarray(route.path, jnp.float32)
    # leg j's start zone, as a robot-clearance field (leg 0 starts at P: no standby for it)
    self._zone_fields = [None] + [self.world.zone_field(int(leg.start), base.config.field_slope)
                                  for leg in self.legs[1:]]
    self._zone_xy = [None] + [jnp.asarray(layout.zone_center(leg.start), jnp.float32)
                              for leg in self.legs[1:]]
    self.leg_robot = jnp.asarray([leg.robot for leg in self.legs], jnp.int32)

  def _leg_env(self, j, skills):
    leg = self.legs[j]
    cfg = skills[leg.skill].copy_and_resolve_references()
    with cfg.unlocked():
      cfg.scene.num_robots = self.num_robots
      # this leg of this map: a skill trained on a batch of maps (or on every relay leg of
      # each) runs here on the relay's one map and leg
      cfg.maps, cfg.relay_legs = "", False
      if leg.skill == ROOM:
        cfg.goal = -1 if leg.goal == TARGET else int(leg.goal)
        cfg.lesson = 3
        return RoomEnv(cfg, self.layout)
      cfg.start_zone, cfg.goal_zone = int(leg.start), int(leg.goal)
      cfg.start.spread = 0.0
      nxt = self.legs[j + 1] if j + 1 < len(self.legs) else None
      if nxt is not None and nxt.skill == ROOM and nxt.robot != leg.robot:
        cfg.goal_beyond = float(self.config.handover_depth)
      return CorridorEnv(cfg, self.layout)

  # ---- observations of the shared state ----
  def leg_view(self, k: int, data, prev_action):
    """Leg k's pusher (static k): (geometry, observation, frame)."""
    env, rob = self.leg_envs[k], self.legs[k].robot
    g = env.geometry(data, jnp.int32(0), robot=rob)
    return g, env.flatten(env.observe(g, prev_action[rob])), env.frame(g)

  def standby_view(self, j: int, robot: int, data, pusher, prev_action):
    """Robot ``robot`` waiting for leg j (static j >= 1) at its start zone: (geometry, obs)."""
    env = self.leg_envs[j - 1]  # its field 0 is leg j's start zone (leg j-1's goal)
    g = standby_view(env, data, robot, pusher, self._zone_fields[j], self._route,
                     limits=self.config)
    return g, env.flatten(standby_blocks(env, g, self._zone_xy[j], prev_action[robot]))

  # ---- the episode ----
  def reset(self, key: jax.Array) -> RelayState:
    ky, = jax.random.split(key, 1)
    key = jax.random.fold_in(key, 1)  # the policies' stream (the start draws are unchanged)
    yaw = jax.random.uniform(ky, (), minval=-self.config.max_yaw, maxval=self.config.max_yaw)
    p = jnp.asarray(self.layout.parcel_start, jnp.float32)
    data = self.world.make_data(p, yaw, self._robot_starts)
    r = self.num_robots
    z = jnp.int32(0)
    return RelayState(data=data, leg=z, prev_action=jnp.zeros((r, 2), jnp.float32), steps=z,
                      delivered=jnp.bool_(False), t_delivered=jnp.int32(
                          self.config.episode_length), handovers=z, collisions=z,
                      interference=z, wait_steps=z, waited=z, forced_handovers=z,
                      roles=jnp.zeros(r, jnp.int32), key=key)

  def step(self, state: RelayState, act: Callable[[str, jax.Array], jax.Array]) -> RelayState:
    data, k, prev = state.data, state.leg, state.prev_action
    n_legs, r_all = len(self.legs), self.num_robots
    key, k_push, k_sb = jax.random.split(state.key, 3)
    k_push, k_sb = jax.random.split(k_push, n_legs), jax.random.split(k_sb, n_legs * r_all)
    # every leg's pusher view (static loop over legs), then the current leg's
    views = [self.leg_view(j, data, prev) for j in range(n_legs)]
    push_raw = jnp.stack([jnp.clip(act(self.legs[j].skill, o, k_push[j]), -1.0, 1.0)
                          for j, (g, o, f) in enumerate(views)])  # (L, 2), skill frames
    push_a = jnp.stack([geo.from_frame(f, push_raw[j])
                        for j, (g, o, f) in enumerate(views)])  # (L, 2) world
    at_goal = jnp.stack([self.leg_envs[j]._success(g) for j, (g, o, f) in enumerate(views)])[k]
    collide = jnp.stack([g["collision"] for g, o, f in views])[k]
    active = self.leg_robot[k]
    # who waits for which leg (coordinator), and the standby views they need
    upcoming = C.upcoming_leg(k, self.leg_robot, r_all)  # (R,) first leg ahead, -1 none
    roles = C.roles(k, self.leg_robot, upcoming, r_all)
    sb_a = jnp.zeros((r_all, 2), jnp.float32)
    sb_ready = jnp.zeros(r_all, bool)
    sb_way = jnp.zeros(r_all, bool)
    sb_coll = jnp.zeros(r_all, bool)
    for j in range(1, n_legs):
      for rob in range(r_all):
        if rob not in [leg.robot for leg in self.legs[j:]]:
          continue  # this robot never waits for leg j
        g, o = self.standby_view(j, rob, data, active, prev)
        here = upcoming[rob] == j
        a = jnp.clip(act("standby", o, k_sb[j * r_all + rob]), -1.0, 1.0)
        sb_a = sb_a.at[rob].set(jnp.where(here, a, sb_a[rob]))
        sb_ready = sb_ready.at[rob].set(jnp.where(here, g["zone_dist"] <= self.config.radius,
                                                  sb_ready[rob]))
        sb_way = sb_way.at[rob].set(jnp.where(here, g["in_way"], sb_way[rob]))
        sb_coll = sb_coll.at[rob].set(jnp.where(here, g["collision"], sb_coll[rob]))
    # the handover: the parcel at leg k's goal and leg k+1's robot in place (or the same robot)
    nxt = jnp.minimum(k + 1, n_legs - 1)
    incoming = self.leg_robot[nxt]
    in_place = (incoming == active) | sb_ready[incoming]
    hand, waiting, forced = C.handover(at_goal, k >= n_legs - 1, in_place, state.waited,
                                       int(self.config.handover_patience))
    delivered = state.delivered | (at_goal & (k == n_legs - 1))
    # actions: the pusher pushes (holds while the parcel waits at the zone), standby robots
    # stand by, the rest hold still; nothing moves once delivered
    is_active = jnp.arange(r_all) == active
    robots_xy = data.qpos[self.scene.robot_qpos]
    parcel_xy = data.qpos[self.scene.parcel_qpos[:2]]
    hold_a = C.retreat(robots_xy, parcel_xy, self.config.clear_radius)
    world = jnp.where(is_active[:, None], jnp.where(waiting, 0.0, push_a[k])[None],
                      jnp.where((roles == C.STANDBY)[:, None], sb_a, hold_a))
    world = jnp.where(delivered, 0.0, world)
    ctrl = world.reshape(-1) * self.spec.max_speed
    ctrl = jnp.zeros(self.scene.mj_model.nu, jnp.float32).at[:2 * r_all].set(ctrl)
    new, _ = step_physics_guarded(self.scene.mjx_model, data, ctrl, self._substeps,
                                  self.scene.warp_data)
    given = jnp.where(is_active[:, None], push_raw[k][None], sb_a)
    live = ~state.delivered
    return state.replace(
        data=new,
        leg=jnp.where(hand, k + 1, k).astype(jnp.int32),
        prev_action=jnp.where(live, given, prev),
        steps=state.steps + 1,
        delivered=delivered,
        t_delivered=jnp.where(delivered & ~state.delivered, state.steps + 1, state.t_delivered),
        handovers=state.handovers + (hand & (incoming != active)).astype(jnp.int32),
        collisions=state.collisions + live * (collide.astype(jnp.int32) + jnp.sum(
            sb_coll & (roles == C.STANDBY)).astype(jnp.int32)),
        interference=state.interference + live * jnp.sum(
            sb_way & (roles == C.STANDBY)).astype(jnp.int32),
        wait_steps=state.wait_steps + (live & waiting).astype(jnp.int32),
        waited=jnp.where(waiting & live, state.waited + 1, 0).astype(jnp.int32),
        forced_handovers=state.forced_handovers + (live & forced).astype(jnp.int32),
        roles=roles, key=key)
