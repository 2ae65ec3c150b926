"""A worker publishes a fresh run's preview before it stores the run file.

The run store is held in the middle of its write (a stand-in that waits on
an event before the real, fsync'd write): while it waits, ``GET
/api/runs/{id}/preview`` already answers the run's preview, equal to the one
made from the finished trial, with its columns' schema, and the file is not
there yet. Once written, the job is done with the same preview. A store that
fails withdraws the preview (404).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from declab.server import create_app
from declab.server import worker as worker_module
from declab.server.previews import make_preview
from declab.server.worker import execute_job
from declab.store.runs import RunStore

from .conftest import claimed_task, lab_of, short_spec


def _held_store(
    monkeypatch: pytest.MonkeyPatch, fail: bool = False
) -> tuple[threading.Event, threading.Event]:
    """Make every run store's write wait for ``release`` (after setting ``writing``)."""
    writing, release = threading.Event(), threading.Event()
    real: Callable[..., Any] = RunStore.write_checked

    def held(self: RunStore, *args: Any, **kwargs: Any) -> Any:
        writing.set()
        assert release.wait(120)
        if fail:
            raise OSError("the store failed")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(RunStore, "write_checked", held)
    worker_module._stores.clear()
    return writing, release


def test_the_preview_is_served_while_the_run_file_is_written(
    make_settings: Callable[..., Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = make_settings(workers=0)
    writing, release = _held_store(monkeypatch)
    with TestClient(create_app(settings)) as client:
        task = claimed_task(client)
        run_id = task.run_id
        results: list[Any] = []
        thread = threading.Thread(target=lambda: results.append(execute_job(task)))
        thread.start()
        try:
            while not writing.wait(1.0):
                assert thread.is_alive(), results
            job = lab_of(client).queue.get(task.job_id)  # progress 1 once the preview is out
            assert job is not None and job.progress == 1.0 and job.state == "running"
            r = client.get(f"/api/runs/{run_id}/preview", params={"format": "json"})
            assert r.status_code == 200, r.text
            early = r.json()
            assert not list(Path(settings.data_root).rglob(f"*{run_id}*.parquet"))
        finally:
            release.set()
            thread.join(300)
        (result,) = results
        assert result.state == "done" and result.record is not None
        want = make_preview(run_id, lab_of(client).store.read_frame(result.record.path))
        assert early["columns"] == want.columns and early["n_samples"] == want.n_samples
        assert early["schema"]["com_angle"]["unit"] == "rad"
        for i, column in enumerate(want.columns):
            got = np.array([np.nan if v is None else v for v in early["data"][column]])
            assert np.array_equal(got, want.values[i].astype(np.float64), equal_nan=True), column
        assert result.preview is not None and result.preview.columns == want.columns


def test_a_failed_store_withdraws_the_preview(
    make_settings: Callable[..., Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = make_settings(workers=0)
    _writing, release = _held_store(monkeypatch, fail=True)
    release.set()
    with TestClient(create_app(settings)) as client:
        task = claimed_task(client)
        result = execute_job(task)
        assert result.state == "failed" and "storing the run failed" in (result.error or ""), result
        assert client.get(f"/api/runs/{task.run_id}/preview").status_code == 404


def test_a_published_preview_is_served_with_its_schema_in_every_format(
    make_settings: Callable[..., Any],
) -> None:
    """The worker encodes the preview once, schema included: the route answers
    the whole preview in f32 with those bytes as they are, and decodes them
    for JSON or a choice of columns (with the schema still in the header)."""
    import json
    import struct

    import pandas as pd

    from declab.server.worker_preview import encode, publish

    settings = make_settings(workers=0)
    frame = pd.DataFrame({"time": np.arange(10) * 1e-3, "com_x": np.linspace(0, 1, 10)})
    run_id = "run_" + "c" * 32
    preview = make_preview(run_id, frame)
    spec = short_spec(duration_s=0.01).model_dump(mode="json")
    with TestClient(create_app(settings)) as client:
        lab = lab_of(client)
        with lab.db.session() as conn:  # the table is there from start-up
            publish(conn, preview, spec)
        body = encode(make_preview(run_id, frame), spec)
        assert preview.encoded[("f32", ("time", "com_x"), True)] == body  # kept for the server
        r = client.get(f"/api/runs/{run_id}/preview")
        assert r.status_code == 200 and r.content == body
        n = struct.unpack("<I", body[:4])[0]
        head = json.loads(body[4 : 4 + n])
        assert head["schema"]["com_x"]["unit"] == "m"
        as_json = client.get(f"/api/runs/{run_id}/preview", params={"format": "json"}).json()
        assert as_json["schema"] == head["schema"]
        assert as_json["data"]["com_x"] == preview.values[1].astype(np.float64).tolist()
        one = client.get(f"/api/runs/{run_id}/preview", params={"columns": "com_x"})
        n = struct.unpack("<I", one.content[:4])[0]
        assert json.loads(one.content[4 : 4 + n])["schema"] == head["schema"]


def test_the_preview_table_is_made_at_start_up(make_settings: Callable[..., Any]) -> None:
    """``fresh_previews`` is one of the job tables (no CREATE per publish)."""
    with (
        TestClient(create_app(make_settings(workers=0))) as client,
        lab_of(client).db.session() as conn,
    ):
        names = {r[0] for r in conn.execute("SELECT name FROM sqlite_master")}
    assert "fresh_previews" in names


def test_progress_reaches_one_only_once_the_preview_is_published(
    make_settings: Callable[..., Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A dashboard that sees progress 1 asks for the preview: it must be there."""
    seen: list[float] = []
    real = worker_module.publish

    def publish(conn: Any, preview: Any, spec: Any, *rest: Any) -> None:
        row = conn.execute("SELECT progress FROM jobs WHERE run_id = ?", (preview.run_id,))
        seen.append(float(row.fetchone()[0]))
        real(conn, preview, spec, *rest)

    monkeypatch.setattr(worker_module, "publish", publish)
    with TestClient(create_app(make_settings(workers=0))) as client:
        task = claimed_task(client)
        assert execute_job(task).state == "done"
        job = lab_of(client).queue.get(task.job_id)
    assert len(seen) == 1 and seen[0] < 1.0, seen
    assert job is not None and job.progress == 1.0
