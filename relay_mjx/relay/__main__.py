"""python -m relay_mjx.relay --map FILE [--runs DIR] [--episodes N] [--impl jax|warp] [--json] [--out FILE] [--video OUT]

Runs the asynchronous relay on a map with the trained skills (found by name under ``--runs``)
and, on the same episode starts, its baselines; reports delivery success with its 95% CI, time to
delivery, handovers, collisions and interference. A map with no valid relay is reported in one
line (exit code 2).
"""

from __future__ import annotations

import argparse
import json
import sys

from relay_mjx.relay import BASELINES, DEFAULT_SKILLS


class ResumeError(Exception):
  """--resume found a report that is not of this run."""


def run_identity(a, skills, route: str) -> dict:
  """What a report's rows depend on beyond the code: the map and its route, the skills by name
  and by their policy files' digests, sampled or mean actions, the seed, the episode length,
  the physics backend and the relay's whole config. Written into the report; a resume keeps
  earlier rows only when every item matches (`_earlier_rows`)."""
  from relay_mjx.relay.run import relay_env_config
  cfg = relay_env_config(a.patience)  # what this run's relay runs with
  return dict(map=a.map, route=route, skills=skills.sources, policy_digests=skills.digests,
              sample=skills.sample, seeds=[a.seed],
              episode_steps=int(a.steps or cfg.episode_length), impl=a.impl,
              handover_patience=int(cfg.handover_patience),
              relay_config=json.loads(json.dumps(cfg.to_dict())))


# reports before --impl ran on jax; before the handover patience, a parcel waited for ever
_BEFORE = dict(impl="jax", handover_patience=0)


def _earlier_rows(a, want: dict) -> dict:
  """The finished rows of ``a.out`` when it is a report of this very run (every item of
  ``want``, a `run_identity`, and the episodes); none when there is no file yet; `ResumeError`
  otherwise, and for a report written before an item was recorded (its rows cannot be checked
  against this run)."""
  import os
  if not os.path.exists(a.out):
    return {}
  try:
    with open(a.out, encoding="utf-8") as f:
      old = json.load(f)
  except (OSError, json.JSONDecodeError) as e:
    raise ResumeError(f"--resume: {a.out} is not a readable report ({e}); move it away or "
                      "drop --resume") from None
  for k, v in want.items():
    if k not in old and k not in _BEFORE:
      raise ResumeError(f"--resume: {a.out} was written before reports recorded {k}, so its "
                        "rows cannot be checked against this run; choose another --out or "
                        "drop --resume")
    if old.get(k, _BEFORE.get(k)) != v:
      raise ResumeError(f"--resume: {a.out} is of another run ({k} {old.get(k)!r}, this run "
                        f"{v!r}); choose another --out or drop --resume")
  rows = {k: v for k, v in old.items() if isinstance(v, dict) and "success" in v}
  for k, v in rows.items():
    if v.get("episodes") != a.episodes:
      raise ResumeError(f"--resume: {a.out}'s {k} row has {v.get('episodes')} episodes, this "
                        f"run {a.episodes}; choose another --out or drop --resume")
    v.setdefault("commit", old.get("commit"))  # a kept row names the code that ran it
    v.setdefault("device", old.get("device"))
    v.setdefault("date", old.get("date"))
  return rows


def main(argv=None) -> int:
  p = argparse.ArgumentParser(prog="python -m relay_mjx.relay",
                              description=__doc__.split("\n\n", 1)[1].strip())
  p.add_argument("--map", required=True, help="a shipped map name or a map file")
  p.add_argument("--runs", default="results/policies",
                 help="where the skill policies are, by name (default: results/policies)")
  for skill, what in (("room", "room skill"), ("corridor", "corridor skill"),
                      ("standby", "standby skill (standby, standby_gen)")):
    p.add_argument(f"--{skill}", default=DEFAULT_SKILLS[skill],
                   help=f"{what}: a policy name or 'heuristic'"
                        + (" or 'heuristic_walls' (the pusher that slides along walls)"
                           if skill != "standby" else "")
                        + f" (default: {DEFAULT_SKILLS[skill]})")
  p.add_argument("--heuristic", action="store_true", help="the heuristic in every role")
  p.add_argument("--mean", action="store_true",
                 help="trained skills act with their mean action (default: sampled, as SAC's "
                      "policy is; the report's relay_policy_mean row shows the mean beside it)")
  p.add_argument("--episodes", type=int, default=1000, help="episodes (default: 1000)")
  p.add_argument("--steps", type=int, default=None, help="episode length (default: 2500)")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--patience", type=int, default=None, metavar="STEPS",
                 help="steps a parcel at a zone waits for its next robot before that robot "
                      "takes it over from wherever it is (default: the relay config's, 150; 0: "
                      "wait for ever)")
  p.add_argument("--no-baselines", action="store_true", help="the relay alone")
  p.add_argument("--baselines", default=",".join(BASELINES),
                 help="comma-separated baselines to run beside the relay (default: all, "
                      f"{','.join(BASELINES)})")
  p.add_argument("--json", action="store_true", help="print the report as JSON")
  p.add_argument("--out", default=None, help="also write the report here, with provenance")
  p.add_argument("--resume", action="store_true",
                 help="with --out: keep the rows an earlier run of the same map, skills, seed, "
                      "episodes and length wrote there (a run cut short), run the rest")
  p.add_argument("--impl", default="jax", choices=("jax", "warp"),
                 help="MJX implementation of the relay's physics, every row (default: jax; warp "
                      "needs warp-lang: pip install -e '.[warp]')")
  p.add_argument("--video", default=None, metavar="OUT",
                 help="also draw the relay's first episode: OUT.png from above (paths by robot "
                      "and skill, handovers marked) and OUT.gif (MuJoCo frames; set "
                      "MUJOCO_GL=egl on a machine with no display)")
  a = p.parse_args(argv)
  if a.episodes < 1:
    p.error("--episodes must be at least 1")
  if a.resume and not a.out:
    p.error("--resume needs --out (the report to continue)")
  if a.patience is not None and a.patience < 0:
    p.error("--patience must be at least 0 (0: a parcel waits at a zone for ever)")
  from relay_mjx import compile_cache, provenance, xla_flags
  xla_flags.apply_defaults()
  compile_cache.enable()
  from relay_mjx.maps.layout import MapError, load_map
  from relay_mjx.relay.route import NoRelay, derive_route
  from relay_mjx.relay.run import heuristic_skills, relay_media, relay_report, trained_skills
  from relay_mjx.training.checkpoint import CheckpointError
  # provenance as the run starts: the commit of the code that runs, not of the tree when it ends
  prov = provenance.provenance(" ".join(["python -m relay_mjx.relay"] + (
      argv if argv is not None else sys.argv[1:])))
  try:
    layout = load_map(a.map)
    # a map with no valid relay fails here, before anything compiles
    route = derive_route(layout).describe()
    skills = heuristic_skills() if a.heuristic else trained_skills(
        a.runs, dict(room=a.room, corridor=a.corridor, standby=a.standby), sample=not a.mean)
    ident = run_identity(a, skills, route)
    done = _earlier_rows(a, ident) if a.resume else None

    def report(rep, **more):
      return dict(name="relay", **{**ident, **rep}, **more, **prov)

    def on_row(rep, pending):  # the file after each row: a run cut short keeps what it finished
      if a.out:  # the last row too, before anything else can fail (the video)
        provenance.write_json(a.out, report(rep, **(dict(rows_pending=pending) if pending
                                                    else {})))

    rep = relay_report(layout, skills, a.episodes, a.seed, a.steps,
                       baselines=() if a.no_baselines else [
                           b for b in a.baselines.split(",") if b],
                       log=(lambda *_: None) if a.json else print, on_row=on_row, done=done,
                       impl=a.impl, patience=a.patience)
  except NoRelay as e:
    print(f"relay_mjx.relay: no valid relay: {e}", file=sys.stderr)
    return 2
  except (MapError, FileNotFoundError, CheckpointError, ValueError, ResumeError) as e:
    print(f"relay_mjx.relay: error: {e}", file=sys.stderr)
    return 2
  if a.video:
    media = relay_media(layout, skills, a.video, a.seed, a.steps, impl=a.impl,
                        patience=a.patience)
    rep["media"] = media
    if not a.json:
      print(f"[relay] episode 0 drawn: {media['picture']}, {media['video']} "
            f"({media['frames']} frames)")
  rep = report(rep)
  if a.out:
    provenance.write_json(a.out, rep)
  if a.json:
    print(json.dumps(rep, indent=2, default=float))
  return 0


if __name__ == "__main__":
  sys.exit(main())
