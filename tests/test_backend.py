"""The physics backend switch (scene.impl): MJX-JAX by default, MJX-Warp on request, bad values
refused in one line. The Warp path's own agreement checks need warp-lang and run in
benchmarks/backend_agreement.py (CPU or GPU)."""

from __future__ import annotations

import importlib.util

import pytest

from relay_mjx.envs import make_env
from relay_mjx.sim import scene as S
from relay_mjx.training import config as C
from relay_mjx.training import loop


@pytest.fixture
def no_warp(monkeypatch):
  """A machine without warp-lang, whatever this one has."""
  real = importlib.util.find_spec
  monkeypatch.setattr(importlib.util, "find_spec",
                      lambda name, *a, **k: None if name == "warp" else real(name, *a, **k))


def test_an_unknown_impl_or_warp_without_warp_lang_is_one_clear_line(no_warp):
  with pytest.raises(ValueError, match=r"^scene.impl='cuda': choose one of 'jax', 'warp'$"):
    make_env("room", lesson=1, scene=dict(impl="cuda"))
  with pytest.raises(ValueError, match=r"needs warp-lang.*pip install -e '\.\[warp\]'"):
    make_env("room", lesson=1, scene=dict(impl="warp"))
  # train.py's config check says the same before anything is built, naming the key
  for value, match in [("cuda", r"^env.scene.impl='cuda': choose"), ("warp", r"needs warp-lang")]:
    cfg = C.load("room_l1")
    C.apply_overrides(cfg, [f"env.scene.impl={value}"])
    with pytest.raises(C.ConfigError, match=match):
      C.validate(cfg, num_devices=1)
  cfg = C.load("room_l1")
  C.apply_overrides(cfg, ["env.scene.njmax=-1"])
  with pytest.raises(C.ConfigError, match=r"env.scene.njmax=-1: must be >= 0"):
    C.validate(cfg, num_devices=1)


def test_the_default_scene_is_mjx_jax():
  env = make_env("room", lesson=1)
  assert env.scene.impl == "jax" and env.scene.warp_data is None
  assert type(env.world.data0).__name__ == "Data"  # the state is mjx.Data, as before the switch


def test_warp_buffers_are_sized_for_the_runs_largest_batch(monkeypatch):
  """Warp's contact buffer is one array over the batch: the loop sizes it for the most envs the
  run steps at once (training envs or an evaluation), and an explicit size wins."""
  seen = []

  def capture(kind, config, **batch):  # batch: a map batch's sizes and headroom
    seen.append(config)
    raise RuntimeError("captured")

  monkeypatch.setattr(loop, "make_env", capture)
  cfg = C.load("room_l1")
  C.apply_overrides(cfg, ["env.scene.impl=warp", "sac.num_envs=64", "train.eval_episodes=96",
                          "train.final_eval_episodes=80"])
  with pytest.raises(RuntimeError, match="captured"):
    loop.build(cfg)
  assert seen[-1].scene.warp_batch == 96
  spec = S.SceneSpec(**seen[-1].scene.to_dict())
  naconmax, njmax = S.warp_sizes(spec, nv=5)
  assert naconmax == 96 * S.contacts_per_env(spec) and njmax == 4 * S.contacts_per_env(spec) + 5
  C.apply_overrides(cfg, ["env.scene.warp_batch=7"])
  with pytest.raises(RuntimeError, match="captured"):
    loop.build(cfg)
  assert seen[-1].scene.warp_batch == 7
  assert S.warp_sizes(S.SceneSpec(naconmax=11, njmax=13), nv=5) == (11, 13)


def test_the_relay_runs_every_skill_on_the_chosen_backend(no_warp, capsys):
  from relay_mjx.relay.__main__ import main as relay_main
  from relay_mjx.relay.run import heuristic_skills, on_backend
  sk = heuristic_skills()
  assert on_backend(sk, None, 8) is sk  # the skills' own scenes
  with pytest.raises(ValueError, match=r"needs warp-lang.*pip install -e '\.\[warp\]'"):
    on_backend(sk, "warp", 8)
  # the CLI says so in one line, before anything is built or compiled
  assert relay_main(["--map", "corridor", "--heuristic", "--impl", "warp", "--steps", "2"]) == 2
  err = capsys.readouterr().err.strip().splitlines()
  assert len(err) == 1 and "needs warp-lang" in err[0], err


def test_the_relay_backend_reaches_every_skill_config(monkeypatch):
  from relay_mjx.relay.run import heuristic_skills, on_backend
  monkeypatch.setattr(S, "check_impl", lambda spec: None)  # a machine with warp-lang
  sk = heuristic_skills()
  w = on_backend(sk, "warp", 96)
  assert set(w.configs) == set(sk.configs) and w.policies is sk.policies
  for name, cfg in w.configs.items():
    assert cfg.scene.impl == "warp" and cfg.scene.warp_batch == 96, name
    assert sk.configs[name].scene.get("impl", "jax") == "jax"  # the originals are unchanged
    rest = lambda c: {k: v for k, v in c.scene.to_dict().items() if k not in ("impl", "warp_batch")}
    assert rest(cfg) == rest(sk.configs[name])
