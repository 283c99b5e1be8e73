"""relay_mjx: heterogeneous skill learning for asynchronous multi-robot relay pushing in JAX/MJX."""

from relay_mjx.envs import default_config, make_env
from relay_mjx.maps.layout import Layout, MapError, load_map

__all__ = ["load_map", "make_env", "default_config", "Layout", "MapError"]
__version__ = "0.1.0"
