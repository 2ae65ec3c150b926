"""Build step of DEC Lab (the metadata is in pyproject.toml).

The dashboard (frontend/), the presets (experiments/) and the lessons (lessons/) live
at the repository root, where they are edited; a built package carries copies of
them under declab/_data/ (found at run time by declab._data.shipped_dir), so an
installed ``declab serve`` serves the dashboard and ``declab presets`` lists the
presets without a checkout. An sdist includes the folders through MANIFEST.in.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

SHIPPED = ("experiments", "frontend", "lessons")
ROOT = Path(__file__).resolve().parent


class BuildPyWithData(build_py):
    """``build_py`` that also copies the shipped folders into ``declab/_data/``."""

    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):  # an editable install reads the checkout
            return
        target = Path(self.build_lib) / "declab" / "_data"
        for name in SHIPPED:
            source = ROOT / name
            if not source.is_dir():
                raise SystemExit(f"setup.py: {source} is missing; build from a checkout or sdist")
            shutil.rmtree(target / name, ignore_errors=True)  # no stale files from a last build
            shutil.copytree(
                source,
                target / name,
                ignore=shutil.ignore_patterns("__pycache__", "*.py[cod]", ".*"),
            )


setup(cmdclass={"build_py": BuildPyWithData})
