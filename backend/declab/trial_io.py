"""Reading and writing a :class:`~declab.trial.Trial` as one Parquet file.

The time series are the table (zstd-compressed); the metadata (spec, outcome,
versions, seed) is JSON in the Parquet schema metadata under ``declab``, so a
run is one self-describing file that pandas, polars and DuckDB read directly.
Writes are atomic: a temporary file in the same folder, fsync, then rename.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from declab.trial import Trial

__all__ = ["METADATA_KEY", "PARQUET_OPTIONS", "read_trial", "trial_table", "write_trial"]

METADATA_KEY = b"declab"
#: Float time series compress far better split by byte plane than dictionary
#: encoded (a 50 s four-link trial: 14 MB instead of 24 MB, written 4x faster).
PARQUET_OPTIONS: dict[str, Any] = {
    "compression": "zstd",
    "use_dictionary": False,
    "use_byte_stream_split": True,
}


def trial_table(trial: Trial) -> pa.Table:
    """The trial as an Arrow table with its metadata attached."""
    table = pa.Table.from_pandas(trial.data, preserve_index=False)
    meta: dict[bytes, bytes] = dict(table.schema.metadata or {})
    meta[METADATA_KEY] = json.dumps(trial.metadata, default=_jsonable).encode()
    return table.replace_schema_metadata(meta)


def write_trial(trial: Trial, path: str | Path) -> Path:
    """Write ``trial`` to ``path`` atomically; returns the path."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            pq.write_table(trial_table(trial), fh, **PARQUET_OPTIONS)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def read_trial(path: str | Path) -> Trial:
    """Read a trial written by :func:`write_trial`."""
    table = pq.read_table(path)
    raw = (table.schema.metadata or {}).get(METADATA_KEY, b"{}")
    return Trial(data=table.to_pandas(), metadata=json.loads(raw))


def _jsonable(value: Any) -> Any:
    if hasattr(value, "item"):
        return value.item()
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)
