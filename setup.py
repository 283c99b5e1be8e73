"""Build hook: a wheel carries the shipped maps and configs as package data.

``maps/`` and ``configs/`` stay at the top of the repository (the README's paths); building a
wheel copies them into ``relay_mjx/_shipped/``, where `relay_mjx.shipped` finds them when the
package is installed without its source tree. Everything else is in pyproject.toml.
"""

import glob
import os
import shutil

from setuptools import setup
from setuptools.command.build_py import build_py

SHIPPED = {"maps": "*.txt", "configs": "*.py"}


class BuildPyWithShipped(build_py):
  def run(self):
    super().run()
    if getattr(self, "editable_mode", False):
      return  # an editable install reads the source tree's folders
    here = os.path.dirname(os.path.abspath(__file__))
    for kind, pattern in SHIPPED.items():
      dst = os.path.join(self.build_lib, "relay_mjx", "_shipped", kind)
      os.makedirs(dst, exist_ok=True)
      for src in sorted(glob.glob(os.path.join(here, kind, pattern))):
        shutil.copy2(src, dst)


setup(cmdclass={"build_py": BuildPyWithShipped})
