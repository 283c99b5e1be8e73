"""Rendering: a relay episode's segments and picture from a hand-built trace, the GIF writer,
and an import that leaves matplotlib's backend alone."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from relay_mjx import render
from relay_mjx.maps.layout import load_map
from relay_mjx.relay import coordinator as C
from relay_mjx.relay.route import derive_route


def _trace():
  """Two legs (room by robot 0, corridor by robot 1) on the corridor map, 6 steps, the leg
  changing at step 3 and the parcel delivered at step 4 (step 5 is after delivery)."""
  A, S, H = C.ACTIVE, C.STANDBY, C.HOLD
  leg = np.array([[0, 0, 0, 1, 1, 1]])
  roles = np.array([[[A, S, H], [A, S, H], [A, S, H], [H, A, H], [H, A, H], [H, A, H]]])
  t = np.arange(6, dtype=np.float32)
  robots = np.stack([np.stack([t, 0 * t], -1), np.stack([t, 1 + 0 * t], -1),
                     np.stack([0 * t, 2 + 0 * t], -1)], 1)[None]  # (1, 6, 3, 2)
  return dict(leg=leg, roles=roles, robots_xy=robots, parcel_xy=robots[:, :, 0] + 0.5,
              delivered=np.array([[False, False, False, False, True, True]]))


def test_relay_segments_follow_roles_and_legs():
  route = derive_route(load_map("corridor"))  # legs: room, corridor, room
  segs, hand = render.relay_segments(_trace(), route)
  by_robot = {i: [(s, len(xy)) for j, s, xy in segs if j == i] for i in range(3)}
  # robot 0 pushes the room leg for steps 0-2, then holds for 3-4 (the segment joins the next
  # one's first point, so the path has no gap); steps after delivery are not drawn
  assert by_robot[0] == [("room", 4), ("hold", 2)]
  assert by_robot[1] == [("standby", 4), ("corridor", 2)]
  assert by_robot[2] == [("hold", 5)]
  assert [(t, k) for t, _, k in hand] == [(3, 1)]
  np.testing.assert_allclose(hand[0][1], [3.5, 0.5])


def test_plot_relay_marks_each_handover():
  import matplotlib.pyplot as plt
  route = derive_route(load_map("corridor"))
  fig, ax = plt.subplots()
  render.plot_relay(load_map("corridor"), _trace(), route, ax=ax)
  crosses = [ln for ln in ax.get_lines() if ln.get_marker() == "x"]
  assert len(crosses) == 1
  styles = {ln.get_linestyle() for ln in ax.get_lines() if ln.get_marker() in ("None", "")}
  assert {"-", "--", ":"} <= styles  # room, corridor and standby are told apart
  plt.close(fig)


def test_save_gif_keeps_every_frame(tmp_path):
  from PIL import Image
  frames = [np.full((8, 12, 3), 40 * i, np.uint8) for i in range(5)]
  path = render.save_gif(frames, str(tmp_path / "x.gif"), fps=5)
  im = Image.open(path)
  assert im.size == (12, 8) and im.n_frames == 5
  im.seek(3)
  assert abs(int(np.asarray(im.convert("RGB"))[0, 0, 0]) - 120) <= 2


def test_importing_render_leaves_the_matplotlib_backend_alone():
  code = ("import matplotlib; b = matplotlib.get_backend(); import relay_mjx.render; "
          "print(b, matplotlib.get_backend())")
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                       env=dict(os.environ, MPLBACKEND="svg")).stdout.split()
  assert out == ["svg", "svg"]


@pytest.mark.parametrize("sample", [False, True])
def test_trace_policy_returns_every_step_and_freezes_after_done(sample):
  import jax
  from relay_mjx.agents.heuristic import make_pusher
  from relay_mjx.envs import make_env
  from relay_mjx.training.rollout import evaluate_policy, trace_policy
  env = make_env("room", lesson=1)
  # sampled: the noisy pusher's draws, with the keys evaluate_policy gives them
  pusher = make_pusher("heuristic_walls_noisy" if sample else "heuristic", env)
  pol = pusher.sample if sample else pusher
  tr = trace_policy(env, pol, jax.random.PRNGKey(1), 3, 120, sample=sample,
                    metrics=("dist_to_goal",))
  assert tr["qpos"].shape[:2] == (3, 120) and tr["parcel_xy"].shape == (3, 120, 2)
  assert tr["dist_to_goal"].shape == (3, 120)
  d = tr["done"]
  assert np.all(d[:, 1:] >= d[:, :-1])  # once done, done
  for e in range(3):
    if d[e].any():  # nothing moves after the step that ended the episode
      t = int(np.argmax(d[e]))
      np.testing.assert_allclose(tr["qpos"][e, t:], np.broadcast_to(tr["qpos"][e, t],
                                                                   tr["qpos"][e, t:].shape))
      np.testing.assert_allclose(tr["dist_to_goal"][e, t:], tr["dist_to_goal"][e, t])
  assert np.linalg.norm(tr["parcel_xy"][:, -1] - tr["parcel_xy"][:, 0], axis=-1).max() > 0.1
  # the same episodes as evaluate_policy (same keys, same policy)
  ev = evaluate_policy(env, pol, jax.random.PRNGKey(1), 3, episode_length=120, sample=sample)
  np.testing.assert_array_equal(tr["success"], ev["success"] > 0)
  np.testing.assert_array_equal(np.where(d.any(1), d.argmax(1) + 1, 120), ev["length"])
