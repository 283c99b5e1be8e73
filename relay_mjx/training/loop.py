"""The training loop: SAC on a named config, with evals, logs, checkpoints and resume.

Impure boundary: this module does the I/O (files, TensorBoard, progress bar, clocks); everything
it calls per step (`SAC.train_steps`, `evaluate_policy`) is a pure jitted function.

A workdir holds::

    config.json            the resolved config
    metrics.csv            one row per evaluation (success, CI, return, env steps, wall time)
    events.out.tfevents.*  TensorBoard scalars (training and eval)
    checkpoints/           complete TrainingState checkpoints (see training.checkpoint)
    policy/                the newest policy (normalizer, policy, Q params) for evaluation
    eval.json              the final evaluation, in the results format of DESIGN.md
    affordance/            the pre-trained affordance net (configs with affordance.enabled)
    affordance.json        its held-out metrics and the harvest's class counts
"""

from __future__ import annotations

import csv
import functools
import json
import os
import shutil
import time
from typing import Any

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

from relay_mjx import provenance
from relay_mjx.agents.sac import SAC, make_mesh, relayout_replay
from relay_mjx.envs import lesson_config, make_env
from relay_mjx.envs.wrappers import TrainingEnv
from relay_mjx.training import checkpoint as ckpt
from relay_mjx.training.config import REPO
from relay_mjx.training.rollout import evaluate_policy, wilson_ci

CSV_FIELDS = ["lesson", "env_steps", "grad_steps", "wall_time_s", "train_time_s", "success",
              "success_ci95_low", "success_ci95_high", "return", "length", "episodes",
              "nonfinite", "confirm"]  # confirm: 1 on the eval that checks a reached target


def build(cfg: ml_collections.ConfigDict, lesson: int | None = None):
  """-> (env, training env, SAC learner) for ``cfg`` (at ``lesson`` if given: the env's lesson
  table decides what else that lesson changes, `relay_mjx.envs.lesson_config`)."""
  from relay_mjx.agents.policy import make_affordance
  env_cfg = cfg.env if lesson is None else lesson_config(cfg.env_kind, cfg.env, lesson)
  env = make_env(cfg.env_kind, config=env_cfg)
  tenv = TrainingEnv(env, env_cfg.episode_length)
  # configs written before data parallelism (published policies) have no 'parallel' group
  devices = int(cfg.get("parallel", {}).get("devices", 0))
  return env, tenv, SAC(tenv, cfg.sac, mesh=make_mesh(devices), aux=make_affordance(cfg, {}, env))


def policy_payload(ts) -> dict[str, Any]:
  """What evaluation and warm starts need: normalizer, policy and Q parameters."""
  return dict(normalizer_params=ts.normalizer_params, policy_params=ts.policy_params,
              q_params=ts.q_params, log_alpha=ts.log_alpha, aux_params=ts.aux_params)


def load_policy_dir(run: str, agent: SAC) -> tuple[dict[str, Any], dict[str, Any]]:
  """Loads the policy of ``run`` (a workdir or results/policies/NAME) for ``agent``'s networks."""
  path = os.path.join(run, "policy") if os.path.isdir(os.path.join(run, "policy")) else run
  ts, _, _ = jax.eval_shape(agent.init, jax.random.PRNGKey(0))
  target = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), policy_payload(ts))
  return ckpt.load_policy(path, target)


class _Logger:
  def __init__(self, workdir: str):
    self.csv_path = os.path.join(workdir, "metrics.csv")
    new = not os.path.exists(self.csv_path)
    self._csv = open(self.csv_path, "a", newline="", encoding="utf-8")
    self._writer = csv.DictWriter(self._csv, fieldnames=CSV_FIELDS)
    if new:
      self._writer.writeheader()
    try:
      from tensorboardX import SummaryWriter
      self.tb = SummaryWriter(workdir)
    except ImportError:  # TensorBoard logging is optional
      self.tb = None

  def scalars(self, prefix: str, metrics: dict[str, float], step: int):
    if self.tb is not None:
      for k, v in metrics.items():
        self.tb.add_scalar(f"{prefix}/{k}", float(v), step)

  def eval_row(self, row: dict[str, Any]):
    self._writer.writerow({k: row.get(k) for k in CSV_FIELDS})
    self._csv.flush()

  def close(self):
    self._csv.close()
    if self.tb is not None:
      self.tb.close()


def _evaluate(env, agent, ts, key, episodes) -> dict[str, Any]:
  # params as an argument: every eval of the run reuses one compiled rollout (a policy closing
  # over its params recompiled the env rollout at each eval)
  r = evaluate_policy(env, agent.policy_apply, key, episodes, params=agent.policy_params(ts))
  s = float(r["success"].mean())
  lo, hi = wilson_ci(float(r["success"].sum()), len(r["success"]))
  return dict(success=s, success_ci95=[lo, hi], episodes=int(len(r["success"])),
              **{"return": float(r["return"].mean())}, length=float(r["length"].mean()),
              nonfinite=int(r["nonfinite"].sum()))


def train(cfg: ml_collections.ConfigDict, workdir: str, resume: bool = False,
          command: str | None = None) -> dict[str, Any]:
  """Trains ``cfg`` in ``workdir``; returns the final evaluation record."""
  t_start = time.time()
  os.makedirs(workdir, exist_ok=True)
  ckpt_dir = os.path.join(workdir, "checkpoints")
  cfg_path = os.path.join(workdir, "config.json")
  if resume and os.path.exists(cfg_path):
    with open(cfg_path, encoding="utf-8") as f:
      saved = json.load(f)
    now = json.loads(cfg.to_json_best_effort())
    # the device layout may change between the processes of one run; nothing else may
    if {k: v for k, v in saved.items() if k != "parallel"} != {
        k: v for k, v in now.items() if k != "parallel"}:
      raise ValueError(f"--resume: {cfg_path} differs from this run's config; resume with the "
                       "same config and overrides, or use a fresh --workdir")
  with open(cfg_path, "w", encoding="utf-8") as f:
    f.write(cfg.to_json_best_effort(indent=2))
  lessons = tuple(cfg.curriculum.lessons) or (cfg.env.lesson,)
  budgets = tuple(cfg.curriculum.budget_s) or tuple(
      cfg.train.max_wall_time_s / len(lessons) for _ in lessons)
  log = _Logger(workdir)
  key = jax.random.PRNGKey(cfg.seed)
  env, tenv, agent = build(cfg, lessons[0])
  ts, env_state, buffer_state = agent.init(key)
  lesson_idx, restored_from, need_fill, train_time0 = 0, None, True, 0.0
  if resume:
    # a checkpoint's replay has the layout of the device count that wrote it (its marker says)
    target = lambda meta: _payload(ts, env_state, agent.replay_shapes(
        int(meta.get("devices", agent.num_devices))), cfg)
    got = ckpt.restore_latest(ckpt_dir, target)
    if got is not None:
      step, payload = got
      meta = ckpt.read_meta(ckpt_dir, step)
      lesson_idx = int(meta.get("lesson_idx", 0))
      # wall time and train time accumulate over the processes of one run
      t_start -= float(meta.get("wall_time_s", 0.0))
      train_time0 = float(meta.get("train_time_s", 0.0))
      if lesson_idx != 0:
        env, tenv, agent = build(cfg, lessons[lesson_idx])
      ts = jax.tree.map(jnp.asarray, payload["ts"])
      if "buffer" in payload:
        env_state = jax.tree.map(jnp.asarray, payload["env"])
        buffer_state = payload["buffer"]
        if buffer_state.data.shape[0] != agent.num_devices:
          print(f"[resume] replay of {buffer_state.data.shape[0]} device(s) re-split over "
                f"{agent.num_devices}", flush=True)
          buffer_state = relayout_replay(buffer_state, agent.num_devices)
        buffer_state = jax.tree.map(jnp.asarray, buffer_state)
        need_fill = False
      else:  # fresh env starts from the saved key; the buffer refills with the current policy
        env_state = agent.reset_envs(jax.random.fold_in(ts.key, 1))
      restored_from = step
  elif cfg.init_from:
    params, _ = load_policy_dir(_resolve(cfg.init_from), agent)
    ts = ts.replace(policy_params=params["policy_params"], q_params=params["q_params"],
                    target_q_params=params["q_params"],
                    normalizer_params=params["normalizer_params"])
  if agent.aux is not None and restored_from is None:
    ts = _prepare_affordance(cfg, env, agent, ts, workdir, jax.random.fold_in(key, 0xAF))
  ts, env_state, buffer_state = agent.shard(ts, env_state, buffer_state)
  prov = provenance.provenance(command)
  history: list[dict[str, Any]] = []
  train_time = train_time0
  compile_s = None
  eval_key = jax.random.PRNGKey(10_000 + cfg.seed)
  final_key = jax.random.PRNGKey(20_000 + cfg.seed)  # the final eval's (and confirmations')
  final_ev = None
  while lesson_idx < len(lessons):
    lesson = lessons[lesson_idx]
    t_lesson = time.time()
    n_call = int(cfg.train.steps_per_call)
    per_call = n_call * cfg.sac.num_envs
    if need_fill:
      fill = max(1, -(-int(cfg.sac.min_replay_size) // cfg.sac.num_envs))
      ts, env_state, buffer_state, _ = agent.collect(ts, env_state, buffer_state, fill,
                                                     restored_from is not None
                                                     or bool(cfg.init_from))
    need_fill = False
    next_eval = (int(ts.env_steps) // cfg.train.eval_every + 1) * cfg.train.eval_every
    bar = _progress(cfg, int(ts.env_steps))
    while int(ts.env_steps) < cfg.train.num_timesteps:
      t0 = time.time()
      ts, env_state, buffer_state, m = agent.train_steps(ts, env_state, buffer_state, n_call)
      m = jax.device_get(m)
      dt = time.time() - t0
      if compile_s is None:
        compile_s = dt
      train_time += dt
      steps = int(ts.env_steps)
      eps = max(float(m["episodes"]), 1.0)
      train_m = {k: float(v) for k, v in m.items() if not k.endswith("_sum")}
      train_m.update(sps=per_call / dt, episode_return=float(m["episode_return_sum"]) / eps,
                     episode_success=float(m["episode_success_sum"]) / eps,
                     episode_length=float(m["episode_length_sum"]) / eps)
      log.scalars("train", train_m, steps)
      if bar is not None:
        bar.update(steps - bar.n)
        bar.set_postfix(sps=f"{per_call / dt:,.0f}", succ=f"{train_m['episode_success']:.2f}",
                        lesson=lesson)
      out_of_time = time.time() - t_lesson > budgets[lesson_idx]
      if steps >= next_eval or out_of_time or steps >= cfg.train.num_timesteps:
        next_eval += cfg.train.eval_every
        ev = _evaluate(env, agent, ts, eval_key, cfg.train.eval_episodes)
        row = _eval_row(lesson, ts, ev, t_start, train_time, confirm=0)
        history.append(row)
        log.eval_row(row)
        log.scalars("eval", {k: row[k] for k in ("success", "return", "length")}, steps)
        _save(ckpt_dir, ts, env_state, buffer_state, cfg, lesson_idx, prov,
              (time.time() - t_start, train_time))
        _save_policy(workdir, ts, cfg, lesson, prov, env)
        say = bar.write if bar is not None else functools.partial(print, flush=True)
        say(f"[eval] lesson {lesson} env_steps {steps:,} success {ev['success']:.3f} "
            f"return {ev['return']:.1f} length {ev['length']:.0f} sps {per_call / dt:,.0f} "
            f"wall {row['wall_time_s']:.0f}s")
        goal = cfg.curriculum.advance_at if len(lessons) > 1 else cfg.train.target_success
        stop = ev["success"] >= goal and (cfg.train.stop_at_target or len(lessons) > 1)
        if stop and cfg.train.confirm_at_target:
          fin = _evaluate(env, agent, ts, final_key, cfg.train.final_eval_episodes)
          row = _eval_row(lesson, ts, fin, t_start, train_time, confirm=1)
          history.append(row)
          log.eval_row(row)
          stop = fin["success"] >= goal
          say(f"[confirm] lesson {lesson} success {fin['success']:.3f} over {fin['episodes']} "
              f"episodes: {'target confirmed' if stop else 'below the target, training on'}")
          if stop and lesson_idx == len(lessons) - 1:
            final_ev = fin  # the final eval: same episodes, same parameters
        if stop or out_of_time:
          break
    if bar is not None:
      bar.close()
    lesson_idx += 1
    if lesson_idx < len(lessons):
      env, tenv, agent = build(cfg, lessons[lesson_idx])
      env_state = agent.reset_envs(jax.random.fold_in(ts.key, lesson_idx))
      _save(ckpt_dir, ts, env_state, buffer_state, cfg, lesson_idx, prov,
              (time.time() - t_start, train_time))
  ev = final_ev if final_ev is not None else _evaluate(env, agent, ts, final_key,
                                                       cfg.train.final_eval_episodes)
  wall = time.time() - t_start
  final = dict(
      name=cfg.name, **ev, env_steps=int(ts.env_steps), grad_steps=int(ts.grad_steps),
      wall_time_s=wall, train_time_s=train_time, compile_s=compile_s,
      first_success_at_target=_first_at_target(history, cfg.train.target_success,
                                               bool(cfg.train.confirm_at_target)),
      lesson=lessons[-1], seeds=[int(cfg.seed)], resumed_from_step=restored_from,
      config=json.loads(cfg.to_json_best_effort()), **prov)
  provenance.write_json(os.path.join(workdir, "eval.json"), final)
  _save_policy(workdir, ts, cfg, lessons[-1], prov, env)
  if cfg.train.publish:
    publish(workdir, final)
  log.close()
  return final


def _prepare_affordance(cfg, env, agent, ts, workdir, key):
  """f_psi before SAC starts: loaded from ``affordance.init_from``, or harvested and pre-trained
  here (saved to WORKDIR/affordance/, metrics in WORKDIR/affordance.json)."""
  from relay_mjx.training import harvest as H
  aff, ac = agent.aux, cfg.affordance
  if ac.init_from:
    params, _ = H.load_net(_resolve(ac.init_from), ts.aux_params)
    print(f"[affordance] loaded the pre-trained net of {ac.init_from}", flush=True)
  else:
    t0 = time.time()
    data, counts = H.harvest(env, aff, ac, jax.random.fold_in(key, 1), resolve=_resolve,
                             log=functools.partial(print, flush=True))
    t_harvest = time.time() - t0
    params, rep = H.pretrain(aff, jax.device_get(ts.aux_params), data, ac,
                             jax.random.fold_in(key, 2), log=functools.partial(print, flush=True))
    rep.update(name=cfg.name, harvest=counts, harvest_s=t_harvest, horizon=int(ac.horizon),
               margin=float(ac.margin), config=json.loads(cfg.to_json_best_effort()),
               **provenance.provenance())
    H.save_net(os.path.join(workdir, "affordance"), params, dict(name=cfg.name))
    provenance.write_json(os.path.join(workdir, "affordance.json"), rep)
  params = jax.tree.map(jnp.asarray, params)
  opt = aff.optimizer.init(params) if aff.trainable else {}
  return ts.replace(aux_params=params, aux_optimizer_state=opt)


def _eval_row(lesson, ts, ev, t_start, train_time, confirm):
  return dict(lesson=lesson, env_steps=int(ts.env_steps), grad_steps=int(ts.grad_steps),
              wall_time_s=time.time() - t_start, train_time_s=train_time,
              success_ci95_low=ev["success_ci95"][0], success_ci95_high=ev["success_ci95"][1],
              confirm=confirm, **ev)


def _first_at_target(history, target, confirmed):
  """The first eval at ``target`` (with ``confirmed``: the first confirmation at it)."""
  for row in history:
    if row["success"] >= target and (row["confirm"] or not confirmed):
      return dict(env_steps=row["env_steps"], wall_time_s=row["wall_time_s"],
                  episodes=row["episodes"])
  return None


def _resolve(path: str) -> str:
  return path if os.path.isabs(path) or os.path.exists(path) else os.path.join(REPO, path)


def _payload(ts, env_state, buffer_state, cfg):
  p = {"ts": ts}
  if cfg.checkpoint.save_replay:
    p.update(env=env_state, buffer=buffer_state)
  return p


def _save(ckpt_dir, ts, env_state, buffer_state, cfg, lesson_idx, prov, times):
  meta = dict(env_steps=int(ts.env_steps), grad_steps=int(ts.grad_steps), lesson_idx=lesson_idx,
              wall_time_s=times[0], train_time_s=times[1], devices=buffer_state.data.shape[0],
              commit=prov["commit"], name=cfg.name)
  ckpt.save(ckpt_dir, int(ts.env_steps) * 10 + lesson_idx,
            _payload(ts, env_state, buffer_state, cfg), meta, cfg.checkpoint.keep)


def _save_policy(workdir, ts, cfg, lesson, prov, env=None):
  meta = dict(name=cfg.name, env_kind=cfg.env_kind, lesson=lesson, env_steps=int(ts.env_steps),
              commit=prov["commit"], config=json.loads(cfg.to_json_best_effort()))
  if env is not None:  # what `load_policy` needs to rebuild the networks without an env
    meta.update(obs_size=int(env.observation_size), action_size=int(env.action_size),
                obs_layout={k: [s.start, s.stop] for k, s in env.obs_layout.items()})
  ckpt.save_policy(os.path.join(workdir, "policy"), policy_payload(ts), meta)


def _progress(cfg, start):
  if not cfg.train.progress_bar:
    return None
  from tqdm.auto import tqdm
  return tqdm(total=int(cfg.train.num_timesteps), initial=start, unit="step", unit_scale=True,
              dynamic_ncols=True, desc=cfg.name)


def publish(workdir: str, final: dict[str, Any]) -> None:
  """Copies a finished run into results/: NAME.json, NAME_curve.{csv,png}, policies/NAME/."""
  name = final["name"]
  res = os.path.join(REPO, "results")
  provenance.write_json(os.path.join(res, f"{name}.json"), final)
  shutil.copyfile(os.path.join(workdir, "metrics.csv"), os.path.join(res, f"{name}_curve.csv"))
  dst = os.path.join(res, "policies", name)
  if os.path.exists(dst):
    shutil.rmtree(dst)
  shutil.copytree(os.path.join(workdir, "policy"), dst)
  aff = os.path.join(workdir, "affordance.json")
  if os.path.exists(aff):  # the pre-trained net's metrics (f_psi itself is in the policy)
    shutil.copyfile(aff, os.path.join(res, f"{name}_affordance.json"))
  try:
    from relay_mjx.render import plot_curve
    plot_curve(os.path.join(res, f"{name}_curve.csv"), os.path.join(res, f"{name}_curve.png"),
               title=name)
  except ImportError:
    pass
