"""The GPU-call helpers under scripts/: `device_common.sh` takes the commit the result files name
from .devcmd/COMMIT (or RELAY_MJX_COMMIT) and refuses anything but a full sha; its `step` logs
one command and packs the results/ files written since the call began; `device_prep.sh` refuses
a tree with uncommitted code (`provenance.git_commit`'s "+dirty")."""

from __future__ import annotations

import os
import shutil
import subprocess
import tarfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHA = "0123456789abcdef0123456789abcdef01234567"
CALL = """LOGDIR=results/logs/gpu_test source scripts/device_common.sh
step first 30 python -c "open('results/new.json', 'w').write('{}'); print('made it')"
echo "commit=$RELAY_MJX_COMMIT"
"""


def _tree(tmp_path: Path, commit: str | None) -> Path:
  """A copy of what a call needs: scripts/, an old results file, .devcmd/COMMIT if given."""
  root = tmp_path / "tree"
  shutil.copytree(REPO / "scripts", root / "scripts")
  (root / "results").mkdir()
  (root / "results" / "old.json").write_text("{}")
  if commit is not None:
    (root / ".devcmd").mkdir()
    (root / ".devcmd" / "COMMIT").write_text(commit + "\n")
  (root / "call.sh").write_text(CALL)
  (tmp_path / "out").mkdir()
  return root


def _call(root: Path, **env):
  e = {k: v for k, v in os.environ.items() if k != "RELAY_MJX_COMMIT"}
  e.update(OUT=str(root.parent / "out"), **env)
  return subprocess.run(["bash", "call.sh"], cwd=root, env=e, capture_output=True, text=True,
                        timeout=60)


def test_a_call_takes_its_commit_from_devcmd_and_packs_only_what_it_wrote(tmp_path):
  """... and its step logs go to LOGDIR, given before `source` (an assignment that lasts only
  while the source runs: the logs once went to /NAME.log)."""
  root = _tree(tmp_path, SHA)
  r = _call(root)
  assert r.returncode == 0, r.stderr
  assert f"commit={SHA}" in r.stdout and "=== first rc=0" in r.stdout and "made it" in r.stdout
  assert "made it" in (root / "results" / "logs" / "gpu_test" / "first.log").read_text()
  with tarfile.open(root.parent / "out" / "results.tar.gz") as t:
    names = sorted(t.getnames())
  assert "results/new.json" in names and "results/old.json" not in names, names


def test_a_call_without_a_full_commit_stops_before_running_anything(tmp_path):
  for commit, env in ((None, {}), ("cb6d699", {}), (SHA, {"RELAY_MJX_COMMIT": "cb6d699"})):
    root = _tree(tmp_path / str(len(list(tmp_path.iterdir()))), commit)
    r = _call(root, **env)
    assert r.returncode == 2 and "device_common.sh: no commit" in r.stderr, (commit, r)
    assert "=== first" not in r.stdout and not (root / "results" / "new.json").exists()


def test_prep_writes_the_head_commit_and_refuses_uncommitted_code(tmp_path):
  repo = tmp_path / "repo"
  shutil.copytree(REPO / "scripts", repo / "scripts")
  # the package too: the prep asks its provenance (imported from the working directory) for the
  # commit, as every result file does
  shutil.copytree(REPO / "relay_mjx", repo / "relay_mjx",
                  ignore=shutil.ignore_patterns("__pycache__"))
  (repo / "results").mkdir()
  git = lambda *a: subprocess.run(["git", *a], cwd=repo, check=True, capture_output=True,
                                  text=True).stdout.strip()
  git("init", "-q")
  git("-c", "user.email=t@t", "-c", "user.name=t", "add", ".")
  git("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "x")
  (repo / "results" / "r.json").write_text("{}")  # results/ may differ
  r = subprocess.run(["bash", "scripts/device_prep.sh"], cwd=repo, capture_output=True,
                     text=True)
  assert r.returncode == 0, r.stderr
  assert (repo / ".devcmd" / "COMMIT").read_text().strip() == git("rev-parse", "HEAD")
  (repo / "scripts" / "device_common.sh").write_text("# changed\n")  # code may not
  r = subprocess.run(["bash", "scripts/device_prep.sh"], cwd=repo, capture_output=True,
                     text=True)
  assert r.returncode == 1 and "uncommitted changes outside results/" in r.stderr, r
