"""Job functions injected into the worker pool to test failure handling.

They stand in for :func:`declab.server.worker.execute_job` only where a test
needs a worker to die; every other test runs the real simulation.
"""

from __future__ import annotations

import os

from declab.server.worker import JobResult, JobTask


def die(task: JobTask) -> JobResult:
    """The worker process dies as if the physics had segfaulted."""
    os._exit(11)


def explode(task: JobTask) -> JobResult:
    """The job function raises (the dispatcher must record, not lose, the job)."""
    raise RuntimeError(f"boom in {task.job_id}")
