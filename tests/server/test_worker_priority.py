"""An interactive job stores its run at a lower CPU priority, only after its preview is out.

The preview and the ``/traces`` block are published (and progress 1 written)
by the job's own thread at the worker's priority; the run's analysis, file and
metrics are made by a store thread whose niceness is :data:`STORE_NICE` higher
(Linux, where the niceness is per thread). A sweep point (no preview, nobody drawing) stores
at the worker's priority. The job's thread keeps its priority afterwards.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from typing import Any

import pytest
from fastapi.testclient import TestClient

from declab.server import create_app, worker_priority
from declab.server import worker as worker_module
from declab.server.worker import execute_job
from declab.server.worker_priority import STORE_NICE, niceness, run_low
from declab.store.runs import RunStore

from .conftest import claimed_task

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="the niceness is per thread on Linux only"
)


def _expected_low(base: int) -> int:
    return min(19, base + STORE_NICE)


@pytest.fixture
def base_nice() -> int:
    base = niceness()
    assert base is not None
    if base >= 19:
        pytest.skip("this process already runs at the lowest priority")
    return base


def test_run_low_runs_in_a_lowered_thread_and_hands_back_results_and_errors(
    base_nice: int,
) -> None:
    seen = run_low(lambda: (niceness(), threading.get_native_id()))
    assert seen[0] == _expected_low(base_nice)
    assert seen[1] != threading.get_native_id()
    assert niceness() == base_nice  # the caller keeps its priority

    def fail() -> None:
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        run_low(fail)
    # concurrent callers each get a store thread (no queue behind one job's write)
    gate = threading.Barrier(3, timeout=30)
    out: list[int | None] = []
    callers = [
        threading.Thread(target=lambda: out.append(run_low(lambda: (gate.wait(), niceness())[1])))
        for _ in range(3)
    ]
    for t in callers:
        t.start()
    for t in callers:
        t.join(60)
    assert out == [_expected_low(base_nice)] * 3


def _record_priorities(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, int | None]]:
    """Log (stage, niceness of the thread doing it) for the preview, the
    ``/traces`` block and the run file's write, in order."""
    events: list[tuple[str, int | None]] = []
    real_publish = worker_module.publish
    real_traces = worker_module.publish_traces
    real_write: Callable[..., Any] = RunStore.write_checked

    def publish(*args: Any) -> None:
        events.append(("preview", niceness()))
        real_publish(*args)

    def publish_traces(*args: Any) -> None:
        events.append(("traces", niceness()))
        real_traces(*args)

    def write_checked(self: RunStore, *args: Any, **kwargs: Any) -> Any:
        events.append(("write", niceness()))
        return real_write(self, *args, **kwargs)

    monkeypatch.setattr(worker_module, "publish", publish)
    monkeypatch.setattr(worker_module, "publish_traces", publish_traces)
    monkeypatch.setattr(RunStore, "write_checked", write_checked)
    worker_module._stores.clear()
    return events


def test_an_interactive_job_stores_below_its_own_priority_after_the_preview(
    make_settings: Callable[..., Any], monkeypatch: pytest.MonkeyPatch, base_nice: int
) -> None:
    events = _record_priorities(monkeypatch)
    with TestClient(create_app(make_settings(workers=0))) as client:
        result = execute_job(claimed_task(client))
    assert result.state == "done", result
    low = _expected_low(base_nice)
    # the preview and the /traces block (a client may wait for either) at the
    # worker's priority, then the run file below it
    assert events == [("preview", base_nice), ("traces", base_nice), ("write", low)]
    assert niceness() == base_nice


def test_a_sweep_point_stores_at_the_workers_priority(
    make_settings: Callable[..., Any], monkeypatch: pytest.MonkeyPatch, base_nice: int
) -> None:
    events = _record_priorities(monkeypatch)
    with TestClient(create_app(make_settings(workers=0))) as client:
        result = execute_job(claimed_task(client, sweep_id="sweep_" + "a" * 32))
    assert result.state == "done", result
    assert events == [("write", base_nice)]


def test_a_forked_child_starts_its_own_store_threads() -> None:
    run_low(lambda: None)  # this process has a pool now
    parent = worker_priority._pool
    assert parent is not None
    worker_priority._forget_pool()  # what a child runs after a fork
    parent.shutdown()
    assert worker_priority._pool is None
    assert run_low(lambda: 42) == 42
