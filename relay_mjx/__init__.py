"""relay_mjx: heterogeneous skill learning for asynchronous multi-robot relay pushing in JAX/MJX."""

import contextlib as _contextlib
import io as _io
import sys as _sys

# mujoco.mjx prints "Failed to import warp: ..." and "Failed to import mujoco_warp: ..." to stdout
# on import where warp is absent (CPU machines): noise in every command, and it broke the JSON the
# CLIs print with --json. Importing this package prints nothing: both streams are caught during
# that one import, those two lines dropped, and anything else passed on where it was going.
_WARP_LINES = ("Failed to import warp:", "Failed to import mujoco_warp:")


def _import_mjx_quietly():
  out, err = _io.StringIO(), _io.StringIO()
  try:
    with _contextlib.redirect_stdout(out), _contextlib.redirect_stderr(err):
      from mujoco import mjx  # noqa: F401
  finally:
    for text, stream in ((out.getvalue(), _sys.stdout), (err.getvalue(), _sys.stderr)):
      kept = [ln for ln in text.splitlines(keepends=True) if not ln.startswith(_WARP_LINES)]
      if kept and stream is not None:
        stream.write("".join(kept))


_import_mjx_quietly()

from relay_mjx.envs import default_config, make_env  # noqa: E402
from relay_mjx.maps.layout import Layout, MapError, load_map  # noqa: E402

__all__ = ["load_map", "make_env", "default_config", "Layout", "MapError"]
__version__ = "0.1.0"
