"""A Python client of the DEC Lab server: runs, sweeps and the run catalog from a
script or a notebook, with the library's own specs and trials.

>>> from declab.client import Lab
>>> lab = Lab("http://127.0.0.1:8000")                  # key: api_key= or $DECLAB_API_KEY
>>> trial = lab.run(spec).trial()                      # the Trial run_experiment(spec) gives
>>> sweep = lab.sweep(spec, grid={"controller.modules.ankle.kp_mgh": [0.8, 1.0, 1.2]})
>>> sweep.results()                                    # one row per point: parameters, metrics

See ``docs/batch.md``.
"""

from declab.client.errors import (
    FieldError,
    JobCancelledError,
    JobFailedError,
    LabAuthError,
    LabConnectionError,
    LabError,
    LabHTTPError,
    LabNotFoundError,
    LabValidationError,
    WaitTimeoutError,
)
from declab.client.handles import RunHandle, Status, SweepHandle
from declab.client.lab import API_KEY_ENV, Comparison, Lab
from declab.client.progress import ProgressPrinter

__all__ = [
    "API_KEY_ENV",
    "Comparison",
    "FieldError",
    "JobCancelledError",
    "JobFailedError",
    "Lab",
    "LabAuthError",
    "LabConnectionError",
    "LabError",
    "LabHTTPError",
    "LabNotFoundError",
    "LabValidationError",
    "ProgressPrinter",
    "RunHandle",
    "Status",
    "SweepHandle",
    "WaitTimeoutError",
]
