"""Relay episodes, batched and jitted, with trained skills or the heuristics; their report.

`evaluate_relay(env, act, key, episodes)` runs ``episodes`` relay episodes at once (vmapped
`RelayEnv.step` in a `lax.scan`) and returns per-episode numpy arrays. `relay_report` runs the
relay with the chosen skills and, on the same episode starts, the two baselines: the relay with
the heuristic in every role, and one robot pushing the whole way with the room policy (no
relay).
"""

from __future__ import annotations

import dataclasses
import functools
import os
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from relay_mjx.agents.heuristic import PUSHERS, is_noisy, make_pusher, make_standby_heuristic
from relay_mjx.envs import default_config
from relay_mjx.envs.relay import RelayEnv
from relay_mjx.envs.relay import default_config as relay_config
from relay_mjx.envs.standby import StandbyEnv
from relay_mjx.envs.standby import default_config as standby_config
from relay_mjx.relay import BASELINES, DEFAULT_SKILLS
from relay_mjx.relay.route import ROOM, START, TARGET, Leg, Route, derive_route
from relay_mjx.training.rollout import wilson_ci

SKILLS = tuple(DEFAULT_SKILLS)  # ("room", "corridor", "standby")


def _outcome(s) -> dict[str, jax.Array]:
  """An episode's outcome from its last `RelayState`."""
  return dict(delivered=s.delivered, t_delivered=s.t_delivered, handovers=s.handovers,
              collisions=s.collisions, interference=s.interference, wait_steps=s.wait_steps,
              forced_handovers=s.forced_handovers)


# jaxlib's batched LAPACK kernels (the Cholesky of MJX's Newton solver) run a call inline below
# about 2e5 FLOP; above it they split the batch over XLA's CPU thread pool and wait for it, from
# a thread of that same pool. Two such calls at once in one program fill a 2-core machine's pool
# of two and wait for ever: a 1000-episode relay hung so, at 256 episodes it ran. On a CPU the
# relay steps its episodes in chunks whose Cholesky calls stay under that size.
CPU_CHOLESKY_FLOP = 150_000


def cpu_chunk(env: RelayEnv) -> int:
  """Episodes per compiled call on a CPU: the batched nv x nv Cholesky stays inline."""
  nv = int(env.scene.mj_model.nv)
  return max(1, CPU_CHOLESKY_FLOP // nv ** 3)


def evaluate_relay(env: RelayEnv, act: Callable, key, episodes: int,
                   steps: int | None = None, compiler_options: dict | None = None,
                   stop_early: bool = True, chunk: int | None = None) -> dict[str, np.ndarray]:
  """``episodes`` relay episodes of ``steps`` steps (batched, jitted) -> their `_outcome`s.
  ``stop_early``: stop stepping once every episode has delivered. Nothing of an episode's
  outcome changes after its delivery (`RelayEnv.step`), so the outcomes are those of all
  ``steps`` steps; False runs them all (the same compiled program). `trace_relay` is another
  program (a scan): its float rounding may differ, so with sampled actions an episode of the
  same key can end otherwise (docs/relay.md, "Held-out maps"). ``compiler_options`` go to
  the rollout's jit (speed only, e.g. XLA's optimisation level). ``chunk``: episodes per call
  of the compiled program, one call after another (None: `cpu_chunk` on a CPU, every episode
  in one call elsewhere); an episode's key, hence its outcome, does not depend on it."""
  steps = int(steps or env.config.episode_length)
  step = jax.vmap(lambda s: env.step(s, act))
  if chunk is None:
    chunk = cpu_chunk(env) if jax.default_backend() == "cpu" else episodes
  chunk = max(1, min(int(chunk), episodes))

  @functools.partial(jax.jit, compiler_options=compiler_options)
  def run(keys, early):
    def more(c):
      t, s = c
      return (t < steps) & ~(early & jnp.all(s.delivered))
    s = jax.lax.while_loop(more, lambda c: (c[0] + 1, step(c[1])),
                           (jnp.int32(0), jax.vmap(env.reset)(keys)))[1]
    return _outcome(s)
  keys = jax.random.split(key, episodes)
  n = -(-episodes // chunk)
  # the last chunk padded with its own last key: every call has one shape, one compile
  keys = jnp.concatenate([keys, jnp.repeat(keys[-1:], n * chunk - episodes, axis=0)])
  outs = [jax.device_get(run(keys[i * chunk:(i + 1) * chunk], jnp.bool_(stop_early)))
          for i in range(n)]
  return {k: np.concatenate([np.asarray(o[k]) for o in outs])[:episodes] for k in outs[0]}


def trace_relay(env: RelayEnv, act: Callable, key, episodes: int,
                steps: int | None = None, compiler_options: dict | None = None
                ) -> dict[str, np.ndarray]:
  """Like `evaluate_relay`, and also every step's poses (batched, jitted): ``qpos`` (E, T, nq),
  ``parcel_xy`` (E, T, 2), ``robots_xy`` (E, T, R, 2), ``leg`` (E, T), ``roles`` (E, T, R) and
  ``delivered`` (E, T), for pictures, videos and diagnosis."""
  steps = int(steps or env.config.episode_length)
  sc = env.scene

  @functools.partial(jax.jit, compiler_options=compiler_options)
  def run(keys):
    def one(k):
      def body(s, _):
        s = env.step(s, act)
        q = s.data.qpos
        return s, dict(qpos=q, parcel_xy=q[sc.parcel_qpos[:2]],
                       robots_xy=q[sc.robot_qpos].reshape(-1, 2), leg=s.leg, roles=s.roles,
                       delivered=s.delivered)
      s0 = env.reset(k)
      s, tr = jax.lax.scan(body, s0, None, length=steps)
      return tr | dict(final=_outcome(s), start_qpos=s0.data.qpos)
    return jax.vmap(one)(keys)
  return jax.tree.map(np.asarray, jax.device_get(run(jax.random.split(key, episodes))))


def summarise(r: dict[str, np.ndarray]) -> dict[str, Any]:
  n = len(r["delivered"])
  ok = r["delivered"].astype(bool)
  lo, hi = wilson_ci(float(ok.sum()), n)
  mean = lambda x: float(np.mean(x)) if len(x) else None
  return dict(success=float(ok.mean()), success_ci95=[lo, hi], episodes=n,
              time_to_delivery_steps=mean(r["t_delivered"][ok]),
              handovers=mean(r["handovers"]), collisions=mean(r["collisions"]),
              interference=mean(r["interference"]), wait_steps=mean(r["wait_steps"]),
              forced_handovers=mean(r["forced_handovers"]))


@dataclasses.dataclass
class Skills:
  """Per skill: (env config its observation is built with, obs -> action, where it came from).

  ``sample``: trained policies draw their action from their tanh-Gaussian (SAC's own policy);
  False takes its mean. The mean has dead-locks: states where it is zero, or pushes a wedged
  parcel, so nothing moves and the observation, hence the action, never changes again. On the
  maze map 5 of 32 relay episodes ended in one during the first room leg (docs/relay.md).
  Heuristics are deterministic either way."""
  configs: dict[str, Any]
  policies: dict[str, Callable]
  sources: dict[str, str]
  sample: bool = True
  digests: dict[str, str] = dataclasses.field(default_factory=dict)  # skill -> policy_digest

  def act(self, skill, obs, key):
    pol = self.policies[skill]
    if self.sample and hasattr(pol, "sample"):
      return pol.sample(obs, key)
    return pol(obs)


def heuristic_skills(**standby) -> Skills:
  """The heuristic in every role (``standby``: `make_standby_heuristic`'s options). The
  standby heuristic reads only its observation's layout, which no map changes: it is built on
  the shipped corridor map's standby env."""
  configs = dict(room=default_config("room"), corridor=default_config("corridor", 1))
  sb = StandbyEnv(standby_config())
  return Skills(configs, dict(standby=make_standby_heuristic(sb, **standby)),
                dict(room="heuristic", corridor="heuristic", standby="heuristic"))


def trained_skills(runs: str, names: dict[str, str] | None = None, sample: bool = True) -> Skills:
  """Policies ``runs/NAME``, or the heuristic, per skill: ``names`` (skill -> policy name or
  'heuristic'; a pushing skill also takes any heuristic pusher of `PUSHERS`, e.g.
  'heuristic_walls') over `DEFAULT_SKILLS`. ``sample``: see `Skills`."""
  from relay_mjx.agents.policy import load_policy, policy_digest
  unknown = sorted(set(names or {}) - set(SKILLS))
  if unknown:
    raise ValueError(f"trained_skills: unknown skill(s) {unknown}; the skills are {list(SKILLS)}")
  chosen = {**DEFAULT_SKILLS, **(names or {})}
  sk = dataclasses.replace(heuristic_skills(), sample=sample)
  for skill in SKILLS:
    name = chosen[skill]
    if name == "heuristic":
      continue
    if name in PUSHERS:
      if skill == "standby":
        raise ValueError(f"{name} pushes; the standby skill is a policy or 'heuristic'")
      sk.sources[skill] = name  # built per leg env by `_bind_heuristics`
      continue
    path = os.path.join(runs, name) if not os.path.isdir(name) else name
    pol = load_policy(path)
    if pol.env_kind != skill:
      raise ValueError(f"{name}: a {pol.env_kind} policy, not a {skill} one")
    sk.configs[skill] = pol.config.env
    sk.policies[skill] = pol
    sk.sources[skill] = name
    sk.digests[skill] = policy_digest(path)
  return sk


def on_backend(sk: Skills, impl: str | None, episodes: int) -> Skills:
  """``sk`` with every skill's scene on MJX implementation ``impl`` ("jax" or "warp"; None:
  the skills' own), its Warp contact buffer sized for ``episodes`` envs stepped at once. The
  policies are unchanged: the backend changes the physics, not what a policy observes."""
  if impl is None:
    return sk
  from relay_mjx.sim.scene import SceneSpec, check_impl, size_warp_batch
  configs = {}
  for name, cfg in sk.configs.items():
    cfg = cfg.copy_and_resolve_references()
    with cfg.unlocked():
      cfg.scene.impl = impl
    configs[name] = size_warp_batch(cfg, episodes)
  check_impl(SceneSpec(**configs["room"].scene.to_dict()))  # one clear line, before any build
  return dataclasses.replace(sk, configs=configs)


@dataclasses.dataclass(frozen=True)
class ResidualSkill:
  """A policy trained with ``env.residual`` as the relay runs it: its leg env's
  `residual_action` (the heuristic's action plus the policy's, scaled) of the policy's action,
  as in training."""
  policy: Any
  env: Any  # a leg env of the skill: its observation layout and residual settings

  def __call__(self, obs):
    return self.env.residual_action(obs, self.policy(obs))

  def sample(self, obs, key):
    draw = getattr(self.policy, "sample", None)
    return self.env.residual_action(obs, draw(obs, key) if draw else self.policy(obs))


def _bind_heuristics(env: RelayEnv, sk: Skills) -> Skills:
  """Heuristic pushers read the obs layout of the leg env they push in (same for every leg of
  a skill); so does the heuristic inside a residual policy (`ResidualSkill`)."""
  pol = dict(sk.policies)
  for leg, lenv in zip(env.legs, env.leg_envs):
    if sk.sources[leg.skill] in PUSHERS and leg.skill not in pol:
      pol[leg.skill] = make_pusher(sk.sources[leg.skill], lenv)
    elif (sk.configs[leg.skill].get("residual", "") and leg.skill in pol
          and not isinstance(pol[leg.skill], ResidualSkill)):
      pol[leg.skill] = ResidualSkill(pol[leg.skill], lenv)
  return dataclasses.replace(sk, policies=pol)


def _draws(source: str) -> bool:
  """Whether the skill ``source`` (a `Skills.sources` value) has a sampled action other than
  its action: a trained policy, a noisy pusher."""
  return source not in PUSHERS or is_noisy(source)


def relay_report(layout, skills: Skills, episodes: int, seed: int = 0,
                 steps: int | None = None, baselines=BASELINES, log=print,
                 on_row=None, done: dict[str, Any] | None = None,
                 impl: str | None = None, patience: int | None = None) -> dict[str, Any]:
  """The relay with ``skills`` and the ``baselines`` (a subset of `BASELINES`; True: all of
  them, False: none) on the same episode starts, every row on MJX implementation ``impl``
  (`on_backend`; None: the skills' own scenes). ``patience``: the relay's
  ``handover_patience`` (None: its default; 0: a parcel waits at a zone for ever).
  ``on_row(report, pending)``, if given, is
  called after each row with the report so far and the names of the rows still to run (the
  CLI writes its file then, so a run cut short keeps the rows it finished). Rows named in
  ``done`` (name -> row, from an earlier report of the same map, skills, seed, episodes and
  length: the caller checks that) are kept as they are, not run again."""
  baselines = BASELINES if baselines is True else () if not baselines else tuple(baselines)
  unknown = sorted(set(baselines) - set(BASELINES))
  if unknown:
    raise ValueError(f"unknown baseline(s) {unknown}: choose from {list(BASELINES)}")
  route = derive_route(layout)
  key = jax.random.PRNGKey(seed)
  rcfg = relay_env_config(patience)
  out = dict(route=route.describe(), legs=[dataclasses.asdict(l) for l in route.legs],
             skills=skills.sources, episode_steps=int(steps or rcfg.episode_length),
             impl=impl or skills.configs["room"].scene.get("impl", "jax"),
             handover_patience=int(rcfg.handover_patience))
  runs = [("relay", skills, route)]
  trained = any(map(_draws, skills.sources.values()))
  if "relay_policy_mean" in baselines and trained and skills.sample:  # their mean actions
    runs.append(("relay_policy_mean", dataclasses.replace(skills, sample=False), route))
  if "relay_heuristic" in baselines:
    runs.append(("relay_heuristic", heuristic_skills(), route))
  if "single_robot_room" in baselines:
    runs.append(("single_robot_room", skills, Route(
        legs=(Leg(ROOM, START, TARGET, route.legs[0].robot),), zones=(), path=route.path)))
  runs = [(name, on_backend(sk, impl, episodes), rt) for name, sk, rt in runs]
  for i, (name, sk, rt) in enumerate(runs):
    if name in (done or {}):
      out[name] = done[name]
      log(f"[relay] {name}: kept from the earlier report (success {done[name]['success']:.3f})")
      continue
    t = time.time()
    env = RelayEnv(layout, rt, sk.configs, rcfg)
    sk = _bind_heuristics(env, sk)
    used = {l.skill for l in rt.legs} | {"standby"}
    fixed = not any(_draws(sk.sources[s]) for s in used)
    res = summarise(evaluate_relay(env, sk.act, key, episodes, steps))
    res.update(wall_time_s=time.time() - t, route=rt.describe(),
               actions="heuristic" if fixed else "sampled" if sk.sample else "mean",
               skills={s: sk.sources[s] for s in sorted(used)})
    out[name] = res
    log(f"[relay] {name}: success {res['success']:.3f} ({res['success_ci95'][0]:.3f}-"
        f"{res['success_ci95'][1]:.3f}), {res['episodes']} episodes, delivery "
        f"{res['time_to_delivery_steps'] or float('nan'):.0f} steps, handovers "
        f"{res['handovers']:.2f} ({time.time() - t:.0f} s)")
    if on_row is not None:
      on_row(out, [n for n, _, _ in runs[i + 1:]])
  return out


def relay_env_config(patience: int | None = None):
  """The relay env's config, with ``handover_patience`` set (None: its default)."""
  cfg = relay_config()
  if patience is not None:
    if int(patience) < 0:
      raise ValueError(f"handover patience {patience}: give a number of steps >= 0 "
                       "(0: a parcel waits at a zone for ever)")
    cfg.handover_patience = int(patience)
  return cfg


def relay_media(layout, skills: Skills, out: str, seed: int = 0, steps: int | None = None,
                every: int = 5, height: int = 240, impl: str | None = None,
                patience: int | None = None) -> dict[str, Any]:
  """One relay episode (the first of ``seed``'s key, run alone, on ``impl``: `on_backend`) as
  a top-down picture (``out`` with suffix .png) and a MuJoCo GIF (``out`` with suffix .gif,
  every ``every``-th step). Returns the paths and the episode's outcome."""
  from relay_mjx import render
  skills = on_backend(skills, impl, 1)
  route = derive_route(layout)
  env = RelayEnv(layout, route, skills.configs, relay_env_config(patience))
  sk = _bind_heuristics(env, skills)
  tr = trace_relay(env, sk.act, jax.random.PRNGKey(seed), 1, steps)
  stem = os.path.splitext(out)[0]
  fin = {k: v[0].item() for k, v in tr["final"].items()}
  import matplotlib.pyplot as plt
  h, w = layout.shape
  fig, ax = plt.subplots(figsize=(7.5, 5.5 * h / w + 0.6))
  render.plot_relay(layout, tr, route, 0, ax, title=(
      f"{os.path.basename(layout.source)}: " + ("delivered at step "
      f"{fin['t_delivered']}" if fin["delivered"] else "not delivered") +
      f", {fin['handovers']} handovers"))
  fig.tight_layout()
  fig.savefig(stem + ".png", dpi=110)
  plt.close(fig)
  t_end = int(fin["t_delivered"]) + 10 if fin["delivered"] else tr["qpos"].shape[1]
  frames = render.render_frames(env.scene, tr["qpos"][0][:t_end], every=every, height=height)
  render.save_gif(frames, stem + ".gif", fps=10)  # every 5th step of 0.1 s: 5x real time
  return dict(picture=stem + ".png", video=stem + ".gif", frames=len(frames),
              episode=dict(fin, seed=seed))


__all__ = ["on_backend", "relay_media", "evaluate_relay", "trace_relay", "relay_report", "trained_skills",
           "heuristic_skills", "summarise", "DEFAULT_SKILLS"]
