"""Preset experiments: the TOML files in ``experiments/``, looked up by name.

A preset name from a request is only ever used as a key into the listing of
the directory, never joined into a path.
"""

from __future__ import annotations

from pathlib import Path

from declab.spec import ExperimentSpec, load_spec

__all__ = ["PRESET_NAME_PATTERN", "PresetLibrary"]

PRESET_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,79}$"


class PresetLibrary:
    """The presets in one directory (re-listed on every call, so new files appear)."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory

    def listing(self) -> dict[str, Path]:
        """``{name: path}`` for every ``*.toml`` file (name: the file stem)."""
        if not self.directory.is_dir():
            return {}
        return {p.stem: p for p in sorted(self.directory.glob("*.toml")) if p.is_file()}

    def load(self, name: str) -> ExperimentSpec | None:
        """The preset's spec, or ``None`` if there is no such preset.

        Raises pydantic's ValidationError (or a TOML error) if the file is invalid.
        """
        path = self.listing().get(name)
        return None if path is None else load_spec(path)
