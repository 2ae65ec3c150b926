"""Integrity check of a data root: every catalog row decodes, every run file is
there, reads as Parquet and matches the checksum recorded when it was written.

Damaged runs are reported and, with ``quarantine``, moved out of the way: the
file (if any) to ``<data root>/quarantine/<run_id>.parquet`` and the catalog
row, as stored, to ``<data root>/quarantine/<run_id>.row.json``, then the row
is deleted, so listings and the dashboard no longer show a run that cannot be
read. Run files that no catalog row names (orphans) and temporary files left by
a crashed write are reported too (temporary files are removed).
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from declab.store.catalog import DamagedRowError, RunCatalog
from declab.store.runs import RunStore, StoreError

__all__ = ["CheckReport", "DamagedRun", "check_data"]


@dataclass(frozen=True)
class DamagedRun:
    """One run that failed the check, and why."""

    run_id: str
    problem: str
    quarantined: bool = False


@dataclass
class CheckReport:
    """What :func:`check_data` found."""

    checked: int = 0
    damaged: list[DamagedRun] = field(default_factory=list)
    orphans: list[str] = field(default_factory=list)
    partial_files_removed: int = 0

    @property
    def ok(self) -> bool:
        """Whether every run passed."""
        return not self.damaged

    def lines(self) -> list[str]:
        """The report as text, one finding a line."""
        out = [f"checked {self.checked} runs: {len(self.damaged)} damaged"]
        for run in self.damaged:
            state = " (quarantined)" if run.quarantined else ""
            out.append(f"DAMAGED {run.run_id}{state}: {run.problem}")
        out.extend(f"ORPHAN {path} (a run file no catalog row names)" for path in self.orphans)
        if self.partial_files_removed:
            out.append(f"removed {self.partial_files_removed} temporary files of crashed writes")
        return out


def check_data(
    catalog: RunCatalog, store: RunStore, data_root: Path, *, quarantine: bool = False
) -> CheckReport:
    """Check every run of the catalog against its file (see the module docstring)."""
    report = CheckReport(partial_files_removed=store.remove_partial_files())
    named: set[str] = set()
    for run_id in catalog.all_run_ids():
        report.checked += 1
        path: str | None = None
        try:
            record = catalog.get(run_id)
            if record is None:  # deleted meanwhile
                continue
            path = record.path
            named.add(path)
            store.verify(path, record.checksum)
        except (DamagedRowError, StoreError) as exc:
            if path is None:
                path = _path_of_row(catalog, run_id)
            moved = quarantine and _quarantine(catalog, store, data_root, run_id, path)
            report.damaged.append(DamagedRun(run_id, str(exc), quarantined=moved))
    report.orphans = sorted(p for p in store.iter_runs() if p not in named)
    return report


def _path_of_row(catalog: RunCatalog, run_id: str) -> str | None:
    row = catalog.raw_row(run_id) or {}
    path = row.get("path")
    return path if isinstance(path, str) else None


def _quarantine(
    catalog: RunCatalog, store: RunStore, data_root: Path, run_id: str, path: str | None
) -> bool:
    target = data_root / "quarantine"
    target.mkdir(parents=True, exist_ok=True)
    row = catalog.raw_row(run_id)
    (target / f"{run_id}.row.json").write_text(json.dumps(row, default=str, indent=1))
    if path is not None and store.is_local:
        try:
            source = Path(store._full(path))
        except ValueError:
            source = None
        if source is not None and source.is_file():
            shutil.move(str(source), target / f"{run_id}.parquet")
    catalog.delete(run_id)
    return True
