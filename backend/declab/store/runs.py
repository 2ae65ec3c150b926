"""The run store: one Parquet file (zstd) per run, Hive-partitioned by protocol.

Layout under the store root::

    protocol=<label>/<run_id>.parquet

The file holds the trial's time series (plus a constant ``run_id`` column, so
that a whole-store query can group by run) and, in the Parquet schema metadata,
the full spec, the trial metadata, outcome, versions and seed: a run file is
self-describing and readable by pandas, pyarrow and DuckDB without the catalog.

Writes are atomic. On a local file system the table is written to a hidden
temporary file in the same directory, fsynced and moved into place with
``os.replace``; a crash leaves at most a hidden ``.*.tmp`` file, which no reader
lists and :meth:`RunStore.remove_partial_files` deletes at start-up. On object
stores (``s3://...``) the file is serialised in memory and uploaded in one
request, which the store makes visible only once complete.
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq

from declab.store.ids import validate_run_id
from declab.trial_io import (
    METADATA_PREFIX,
    TMP_SUFFIX,
    decode_metadata,
    trial_table,
    write_parquet,
    write_table_atomic,
)

__all__ = ["METADATA_PREFIX", "RunStore", "StoreError"]

_PROTOCOL = re.compile(r"^[a-z0-9_+]{1,200}$")
_RESERVED_COLUMNS = ("run_id",)


class StoreError(RuntimeError):
    """A run file is missing or unreadable."""


class RunStore:
    """Run files on a pyarrow file system (local path or a URI such as ``s3://b/p``)."""

    def __init__(self, uri: str | Path, filesystem: pafs.FileSystem | None = None) -> None:
        """``uri``: a local path or a pyarrow URI; with ``filesystem``, a path on it."""
        text = str(uri)
        if filesystem is not None:
            fs, root = filesystem, text
        elif "://" in text:
            fs, root = pafs.FileSystem.from_uri(text)
        else:
            fs, root = pafs.LocalFileSystem(), str(Path(text).expanduser().resolve())
        self.uri = text
        self.fs: pafs.FileSystem = fs
        self.root = root.rstrip("/")
        self.is_local = isinstance(fs, pafs.LocalFileSystem)
        if self.is_local:
            Path(self.root).mkdir(parents=True, exist_ok=True)

    # ------------------------------------------------------------- paths
    @staticmethod
    def relative_path(run_id: str, protocol: str) -> str:
        """Where a run lives, relative to the store root (both parts validated)."""
        validate_run_id(run_id)
        if not _PROTOCOL.fullmatch(protocol):
            raise ValueError(f"protocol = {protocol!r} is invalid: must match {_PROTOCOL.pattern}")
        return f"protocol={protocol}/{run_id}.parquet"

    def _full(self, relative: str) -> str:
        parts = relative.split("/")
        if len(parts) != 2 or not parts[0].startswith("protocol=") or ".." in relative:
            raise ValueError(f"not a run path: {relative!r}")
        return f"{self.root}/{relative}"

    # ------------------------------------------------------------- write
    def write(
        self,
        run_id: str,
        protocol: str,
        data: pd.DataFrame,
        metadata: Mapping[str, Any],
    ) -> str:
        """Write one run atomically and return its path relative to the root.

        ``metadata`` values are stored as JSON under ``declab.<key>`` in the
        Parquet schema metadata. Writing the same run again replaces it whole.
        """
        relative = self.relative_path(run_id, protocol)
        table = _to_table(run_id, data, metadata)
        final = self._full(relative)
        if self.is_local:
            write_table_atomic(table, final)
        else:
            sink = pa.BufferOutputStream()
            write_parquet(table, sink)
            payload = sink.getvalue()
            self.fs.create_dir(final.rsplit("/", 1)[0], recursive=True)
            with self.fs.open_output_stream(final) as out:
                out.write(payload)
        return relative

    # -------------------------------------------------------------- read
    def read_table(self, relative: str, columns: Sequence[str] | None = None) -> pa.Table:
        """The run's time series (without the ``run_id`` column)."""
        try:
            table = pq.read_table(self._full(relative), filesystem=self.fs, columns=columns)
        except (FileNotFoundError, OSError) as exc:
            raise StoreError(f"run file {relative} cannot be read: {exc}") from exc
        keep = [c for c in table.column_names if c not in _RESERVED_COLUMNS]
        return table.select(keep)

    def read_frame(self, relative: str, columns: Sequence[str] | None = None) -> pd.DataFrame:
        """The run's time series as a pandas DataFrame."""
        return self.read_table(relative, columns).to_pandas()

    def schema(self, relative: str) -> pa.Schema:
        """The Parquet schema (columns and metadata) without reading the data."""
        try:
            return pq.read_schema(self._full(relative), filesystem=self.fs)
        except (FileNotFoundError, OSError) as exc:
            raise StoreError(f"run file {relative} cannot be read: {exc}") from exc

    def columns(self, relative: str) -> list[str]:
        """The time-series columns of a run."""
        return [n for n in self.schema(relative).names if n not in _RESERVED_COLUMNS]

    def read_metadata(self, relative: str) -> dict[str, Any]:
        """DEC Lab's metadata of a run (``declab.*`` keys, JSON-decoded, prefix removed)."""
        return decode_metadata(self.schema(relative))

    def read_bytes(self, relative: str) -> bytes:
        """The run file as it is stored."""
        try:
            with self.fs.open_input_stream(self._full(relative)) as src:
                return bytes(src.read())
        except (FileNotFoundError, OSError) as exc:
            raise StoreError(f"run file {relative} cannot be read: {exc}") from exc

    def exists(self, relative: str) -> bool:
        """Whether the run file exists."""
        info = self.fs.get_file_info(self._full(relative))
        return info.type == pafs.FileType.File

    def iter_runs(self) -> Iterator[str]:
        """Relative paths of all run files (temporary files excluded)."""
        prefix = self.root.lstrip("/") + "/"
        for info in self._walk():
            name = info.base_name
            path = info.path.lstrip("/")  # some file systems list with a leading slash
            if name.endswith(".parquet") and not name.startswith(".") and path.startswith(prefix):
                yield path[len(prefix) :]

    # ------------------------------------------------------------ delete
    def delete(self, relative: str) -> bool:
        """Delete a run file; ``False`` if it was not there."""
        try:
            self.fs.delete_file(self._full(relative))
        except FileNotFoundError:
            return False
        return True

    def remove_partial_files(self) -> int:
        """Delete temporary files left by a crashed write; returns how many."""
        removed = 0
        for info in self._walk():
            if info.base_name.startswith(".") and info.base_name.endswith(TMP_SUFFIX):
                with contextlib.suppress(FileNotFoundError):
                    self.fs.delete_file(info.path)
                    removed += 1
        return removed

    def _walk(self) -> Iterator[pafs.FileInfo]:
        selector = pafs.FileSelector(self.root, recursive=True, allow_not_found=True)
        for info in self.fs.get_file_info(selector):
            if info.type == pafs.FileType.File:
                yield info


def _to_table(run_id: str, data: pd.DataFrame, metadata: Mapping[str, Any]) -> pa.Table:
    for name in _RESERVED_COLUMNS:
        if name in data.columns:
            raise ValueError(f"trial data must not contain the reserved column {name!r}")
    table = trial_table(data, metadata)
    ids = pa.DictionaryArray.from_arrays(
        pa.array([0] * table.num_rows, type=pa.int32()), pa.array([run_id])
    )
    return table.append_column("run_id", ids)
