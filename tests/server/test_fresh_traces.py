"""A fresh run's ``/traces?max_points=2000`` from the values its worker publishes.

The worker publishes, before storing the run file, every ``ceil(n / 2000)``-th
row of every column as the file will hold it (the compact grid applied for a
compact store). The JSON answer made from it while the file is written (the
store held in the middle of its write) and after, from memory, is the answer
the file gives, byte for byte, in both precisions; the catalog has no row and
the file does not exist while the answer is already given (durability as
before). ``wait_s`` makes a request for a running job's run wait for it; a
failed store withdraws the published values.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from fastapi.testclient import TestClient

from declab.server import create_app
from declab.server.previews import make_trace_block, stored_values
from declab.server.worker import execute_job
from declab.server.worker_preview import traces_dir, withdraw_traces
from declab.store.compact import grid_frame

from .conftest import claimed_task, lab_of
from .test_worker_preview import _held_store

TRACES = {"max_points": 2000}


def _awkward(n: int = 9_001) -> pd.DataFrame:
    """Columns that take every branch of the compact grid."""
    rng = np.random.default_rng(25)
    gaps = rng.standard_normal(n)
    gaps[::97] = np.nan
    gaps[5] = np.inf
    late = rng.standard_normal(n).astype(np.float32).astype(np.float64)
    late[n - 2] += 1e-9  # exact in float32 but for a row the decimation skips
    return pd.DataFrame(
        {
            "time": np.arange(n) * 1e-3,
            "negative_zero": -np.abs(rng.standard_normal(n)) * 1e-9
            + np.r_[np.ones(1), np.zeros(n - 1)],
            "sway": 0.05 * np.sin(np.arange(n) / 300.0) + 1e-7 * rng.standard_normal(n),
            "zeros": np.zeros(n),
            "const": np.full(n, 0.1),
            "single": rng.standard_normal(n).astype(np.float32).astype(np.float64),
            "late": late,
            "tiny": rng.standard_normal(n) * 1e-120,
            "gaps": gaps,
            "nan": np.full(n, np.nan),
            "count": np.arange(n, dtype=np.int64),
            "flag": np.arange(n) % 3 == 0,
        }
    )


@pytest.mark.parametrize("every", [1, 5, 7, 4_000])
def test_stored_values_are_the_compact_grid_of_the_whole_table(every: int) -> None:
    data = _awkward()
    grid, _steps, scaled = grid_frame(data)
    for name, step in scaled.items():  # what the store reads back: index * step
        grid[name] = grid[name].to_numpy(dtype=np.float64) * step
    want = grid.iloc[::every].to_numpy(dtype=np.float64).T
    got = stored_values(data, every, "compact")
    assert got.shape == want.shape
    assert got.tobytes() == want.tobytes()  # bit for bit, NaN and -0.0 included
    exact = stored_values(data, every, "exact")
    assert exact.tobytes() == data.iloc[::every].to_numpy(dtype=np.float64).T.tobytes()


def test_a_table_with_a_text_column_publishes_no_block() -> None:
    frame = pd.DataFrame({"time": [0.0, 1e-3], "phase": ["a", "b"]})
    assert make_trace_block("run_" + "d" * 32, frame, "exact") is None


def _no_file_read(*_args: Any, **_kwargs: Any) -> Any:
    raise AssertionError("the run file was read")


def _forget(client: TestClient, run_id: str) -> None:
    """Drop what the server keeps of a run and its published values: the next
    answer comes from the file."""
    lab = lab_of(client)
    lab.previews.drop(run_id)
    withdraw_traces(traces_dir(lab.settings.db_path), run_id)


@pytest.mark.parametrize("precision", ["exact", "compact"])
def test_traces_answer_while_the_file_is_written_and_equal_the_file_byte_for_byte(
    make_settings: Callable[..., Any], monkeypatch: pytest.MonkeyPatch, precision: str
) -> None:
    settings = make_settings(workers=0)
    writing, release = _held_store(monkeypatch)
    with TestClient(create_app(settings)) as client:
        lab = lab_of(client)
        task = claimed_task(client, store_precision=precision)
        run_id = task.run_id
        url = f"/api/runs/{run_id}/traces"
        results: list[Any] = []
        thread = threading.Thread(target=lambda: results.append(execute_job(task)))
        thread.start()
        try:
            while not writing.wait(1.0):
                assert thread.is_alive(), results
            early = client.get(url, params=TRACES)
            assert early.status_code == 200, early.text
            one = client.get(url, params={**TRACES, "columns": "com_angle"})
            assert one.status_code == 200 and one.json()["columns"] == ["time", "com_angle"]
            bad = client.get(url, params={**TRACES, "columns": "nope"})
            assert bad.status_code == 422 and "nope" in bad.text
            # durability as before: no catalog row, no file, while the traces are out
            assert lab.catalog.get(run_id) is None
            assert not list(Path(settings.data_root).rglob(f"*{run_id}*.parquet"))
            # another decimation needs the file: not there yet
            assert client.get(url, params={"every": 2}).status_code == 404
        finally:
            release.set()
            thread.join(300)
        (result,) = results
        assert result.state == "done" and result.record is not None
        lab.catalog.upsert(result.record)  # what the dispatcher commits
        stored = client.get(url, params=TRACES)  # from memory (the answer made early)
        lab.previews.drop(run_id)  # nothing in memory: from the published values, no file read
        with monkeypatch.context() as patch:
            patch.setattr(lab.store, "read_frame", _no_file_read)
            published = client.get(url, params=TRACES)
        assert published.status_code == 200 and published.content == stored.content
        _forget(client, run_id)
        from_file = client.get(url, params=TRACES)
        assert from_file.status_code == 200
        assert early.content == from_file.content  # byte for byte
        assert stored.content == from_file.content
        _forget(client, run_id)
        one_file = client.get(url, params={**TRACES, "columns": "com_angle"})
        assert one.content == one_file.content


def test_a_request_with_wait_s_waits_for_the_running_job(
    make_settings: Callable[..., Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = make_settings(workers=0)
    _writing, release = _held_store(monkeypatch)
    with TestClient(create_app(settings)) as client:
        task = claimed_task(client, store_precision="exact")
        url = f"/api/runs/{task.run_id}/traces"
        refused = client.get(url, params=TRACES)  # a running job without wait_s: 404
        assert refused.status_code == 404 and "wait_s" in refused.text
        answers: list[Any] = []
        asking = threading.Thread(
            target=lambda: answers.append(client.get(url, params={**TRACES, "wait_s": 30}))
        )
        asking.start()  # asks before the job has even started
        results: list[Any] = []
        worker = threading.Thread(target=lambda: results.append(execute_job(task)))
        worker.start()
        try:
            asking.join(120)
            assert not asking.is_alive()
            (answer,) = answers
            assert answer.status_code == 200, answer.text
            # answered before the run is stored: the store is held until release (the
            # values are published before it starts, so `writing` may not be set yet)
            assert not release.is_set()
            assert lab_of(client).catalog.get(task.run_id) is None
            got = answer.json()
            assert len(got["data"]["com_angle"]) == -(-got["n_samples"] // got["every"])
        finally:
            release.set()
            worker.join(300)
        assert results[0].state == "done"


def test_a_failed_store_withdraws_the_traces_and_a_waiting_request_gets_404(
    make_settings: Callable[..., Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = make_settings(workers=0)
    _writing, release = _held_store(monkeypatch, fail=True)
    release.set()
    with TestClient(create_app(settings)) as client:
        lab = lab_of(client)
        task = claimed_task(client, store_precision="exact")
        result = execute_job(task)
        assert result.state == "failed"
        url = f"/api/runs/{task.run_id}/traces"
        assert client.get(url, params=TRACES).status_code == 404  # withdrawn
        with lab.db.transaction() as conn:
            lab.queue.finish(conn, task.job_id, task.attempt, "failed", error=result.error)
        waited = client.get(url, params={**TRACES, "wait_s": 30})  # an ended job: no wait
        assert waited.status_code == 404
        unknown = client.get(f"/api/runs/run_{'e' * 32}/traces", params={"wait_s": 30})
        assert unknown.status_code == 404
