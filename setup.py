"""Build hook: the wheel carries the shipped robots, stacks, behaviours and ROS interfaces.

They live at the top of the repository (``robots/``, ``stacks/``, ``behaviors/``,
``interfaces/``) so that a checkout reads naturally; a wheel gets copies under
``cartesio_cli/share/`` and :mod:`cartesio_cli.shipped` finds either. Everything else is in
``pyproject.toml``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

SHIPPED = ("robots", "stacks", "behaviors", "interfaces")
IGNORED = shutil.ignore_patterns("__pycache__", "*.pyc")


class BuildWithShippedFiles(build_py):
    """``build_py`` that also copies the shipped folders into ``cartesio_cli/share``."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:  # an editable install reads them from the checkout
            return
        root = Path(__file__).resolve().parent
        share = Path(self.build_lib) / "cartesio_cli" / "share"
        for folder in SHIPPED:
            shutil.copytree(root / folder, share / folder, ignore=IGNORED, dirs_exist_ok=True)


setup(cmdclass={"build_py": BuildWithShippedFiles})
