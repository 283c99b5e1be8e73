"""A newcomer's first minutes, timed: clone, install as the README says, run the quickstart notebook.

  python benchmarks/newcomer.py [--repo URL_OR_PATH] [--out results/newcomer_quickstart.json]

Clones the repository (default: this checkout's committed HEAD) into a fresh temporary folder,
makes a fresh virtual environment there, runs the README's install (``pip install -e .``, with
the notebook runner added) and executes ``notebooks/01_quickstart.ipynb`` at its full defaults
(not the test suite's small sizes). Writes each phase's wall time, whether the notebook showed a
trained policy pushing a parcel as a video (an inline GIF from `mujoco.Renderer`) and as a
picture, and how many files pip downloaded from the machine's package index and how many it
took from its cache (over a slower connection the downloads take longer). The issue's bar: a video
of a trained policy within 10 minutes of cloning, on a laptop CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from relay_mjx import provenance  # noqa: E402

BAR_S = 600.0  # the bar: a video of a trained policy within 10 minutes of cloning


def _run(args, cwd, env, log):
  t = time.time()
  p = subprocess.run(args, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                     text=True)
  log.write(f"$ {' '.join(args)}\n{p.stdout}\n")
  if p.returncode:
    raise SystemExit(f"newcomer: `{' '.join(args)}` failed ({p.returncode}); see {log.name}")
  return time.time() - t, p.stdout


def main() -> int:
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--repo", default=ROOT, help="what to clone (default: this checkout)")
  ap.add_argument("--out", default=os.path.join(ROOT, "results", "newcomer_quickstart.json"))
  ap.add_argument("--keep", action="store_true", help="keep the temporary folder")
  a = ap.parse_args()
  prov = provenance.provenance("python benchmarks/newcomer.py" + (
      f" --repo {a.repo}" if a.repo != ROOT else ""))
  tmp = tempfile.mkdtemp(prefix="relay_mjx_newcomer_")
  env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV",
                                                                   "XLA_", "JAX_"))}
  env.update(MUJOCO_GL=env.get("MUJOCO_GL", "egl"))
  log_path = os.path.join(tmp, "newcomer.log")
  phases = {}
  t0 = time.time()
  try:
    with open(log_path, "w", encoding="utf-8") as log:
      phases["clone_s"], _ = _run(["git", "clone", "-q", a.repo, "relay_mjx"], tmp, env, log)
      repo = os.path.join(tmp, "relay_mjx")
      phases["venv_s"], _ = _run([sys.executable, "-m", "venv", "venv"], tmp, env, log)
      py = os.path.join(tmp, "venv", "bin", "python")
      env["PATH"] = os.path.join(tmp, "venv", "bin") + os.pathsep + env.get("PATH", "")
      # the README's install; nbclient and a kernel run the notebook as Jupyter or Colab would
      phases["install_s"], out = _run([py, "-m", "pip", "install", "-e", ".", "nbclient",
                                       "nbformat", "ipykernel"], repo, env, log)
      downloaded = len(re.findall(r"^\s*Downloading ", out, re.M))
      cached = len(re.findall(r"Using cached", out))
      code = ("import nbformat, json, sys\nfrom nbclient import NotebookClient\n"
              "nb = nbformat.read('notebooks/01_quickstart.ipynb', as_version=4)\n"
              "NotebookClient(nb, timeout=1800, kernel_name='python3', resources={'metadata': "
              "{'path': 'notebooks'}}).execute()\n"
              "outs = [o for c in nb.cells if c.cell_type == 'code' for o in c.get('outputs', [])]\n"
              "kinds = sorted({k for o in outs for k in o.get('data', {})})\n"
              "text = ''.join(o.get('text', '') for o in outs)\n"
              "print(json.dumps(dict(kinds=kinds, text=text)))\n")
      t_nb = time.time()
      _, out = _run([py, "-c", code], repo, env, log)
      phases["notebook_s"] = time.time() - t_nb
    shown = json.loads(out.strip().splitlines()[-1])
    total = time.time() - t0
    video = "image/gif" in shown["kinds"]
    res = dict(
        name="newcomer_quickstart", **{k: round(v, 1) for k, v in phases.items()},
        total_s=round(total, 1), bar_s=BAR_S,
        video_shown=video, picture_shown="image/png" in shown["kinds"],
        met=bool(video and total <= BAR_S),
        pip_downloads=downloaded, pip_cached=cached,
        notebook_printed=[l for l in shown["text"].splitlines() if "success" in l],
        index=subprocess.run([sys.executable, "-m", "pip", "config", "list"],
                             capture_output=True, text=True).stdout.strip() or "pypi.org",
        note="install_s is pip installing from this machine's package index (pip_downloads "
             "files fetched, pip_cached taken from pip's cache); over a slower connection the "
             "downloads take longer", **prov)
    provenance.write_json(a.out, res)
    print(json.dumps({k: res[k] for k in ("clone_s", "install_s", "notebook_s", "total_s",
                                          "video_shown", "met")}))
  finally:
    if not a.keep:
      shutil.rmtree(tmp, ignore_errors=True)
  return 0


if __name__ == "__main__":
  sys.exit(main())
