"""relay_mjx: heterogeneous skill learning for asynchronous multi-robot relay pushing in JAX/MJX."""

import contextlib as _contextlib
import sys as _sys

# mujoco.mjx prints "Failed to import warp: ..." to stdout on import where warp is absent (CPU
# machines); that broke the JSON the CLIs print with --json (`python -m relay_mjx.evaluate --json`
# imports this package first). Send it to stderr.
with _contextlib.redirect_stdout(_sys.stderr):
  from mujoco import mjx as _mjx  # noqa: F401

from relay_mjx.envs import default_config, make_env
from relay_mjx.maps.layout import Layout, MapError, load_map

__all__ = ["load_map", "make_env", "default_config", "Layout", "MapError"]
__version__ = "0.1.0"
