"""Run storage: Parquet run files (:class:`RunStore`) and the SQLite run catalog
(:class:`RunCatalog`).

The store knows nothing of HTTP or of the simulation; the lab server and the
worker processes use it to record trials, and anyone may read the files
directly with pandas, pyarrow or DuckDB.
"""

from declab.store.catalog import Filter, RunCatalog, RunQuery, RunRecord, parse_filter
from declab.store.flatten import flatten
from declab.store.ids import RUN_ID_PATTERN, InvalidIdError, validate_run_id
from declab.store.runs import RunStore, StoreError
from declab.store.sqlite import Database

__all__ = [
    "RUN_ID_PATTERN",
    "Database",
    "Filter",
    "InvalidIdError",
    "RunCatalog",
    "RunQuery",
    "RunRecord",
    "RunStore",
    "StoreError",
    "flatten",
    "parse_filter",
    "validate_run_id",
]
