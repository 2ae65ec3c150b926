"""Live mode: a running job exposes the body's latest pose at ``/api/jobs/{id}/latest``.

A real job in a real worker process. The simulation is fast (a few
microseconds a step), so the trial is long enough (120 s of simulated time,
about half a second of computing) for a poll to catch it while it runs.
"""

from __future__ import annotations

import math
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from declab.server import create_app
from declab.server.jobs import JobQueue
from declab.server.settings import Settings
from declab.store.sqlite import Database
from serverproc import wait_for_jobs

DURATION_S = 120.0
AMPLITUDE_DEG = 2.0
FREQUENCY_HZ = 0.5
SPEC: dict[str, Any] = {
    "name": "live-test",
    "duration_s": DURATION_S,
    "seed": 1,
    "body": {"chain": "humanoid"},
    "stimuli": [
        {
            "protocol": "support_tilt_sine",
            "amplitude_deg": AMPLITUDE_DEG,
            "frequency_hz": FREQUENCY_HZ,
        }
    ],
    "tags": ["live-test"],
}
POSE_KEYS = {
    "time",
    "support_tilt",
    "support_translation",
    "ankle_angle",
    "knee_angle",
    "hip_angle",
}


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    root = tmp_path_factory.mktemp("live")
    (root / "presets").mkdir()
    settings = Settings(
        data_root=root / "data",
        presets_dir=root / "presets",
        workers=1,
        auth="off",
        max_duration_s=DURATION_S,
    )
    with TestClient(create_app(settings)) as c:
        yield c


def commanded_tilt(t: float) -> float:
    """The support tilt the spec commands at time ``t`` (rad)."""
    return math.radians(AMPLITUDE_DEG) * math.sin(2.0 * math.pi * FREQUENCY_HZ * t)


def test_a_running_job_exposes_its_latest_pose(client: TestClient) -> None:
    created = client.post("/api/runs", json=SPEC)
    assert created.status_code == 202, created.text
    job_id = created.json()["job_id"]
    mid: dict[str, Any] | None = None
    deadline = time.monotonic() + 120.0
    while mid is None and time.monotonic() < deadline:
        r = client.get(f"/api/jobs/{job_id}/latest")
        assert r.status_code == 200, r.text
        latest = r.json()
        assert set(latest) >= {"job_id", "state", "progress", "pose"}
        assert latest["job_id"] == job_id
        pose = latest["pose"]
        if pose is not None and 0.0 < pose["time"] < DURATION_S:
            assert latest["state"] == "running"
            mid = latest
        elif latest["state"] in {"done", "failed", "cancelled"}:
            break
        time.sleep(0.005)
    assert mid is not None, "no pose was seen while the job ran"
    pose = mid["pose"]
    assert set(pose) == POSE_KEYS
    assert all(math.isfinite(v) for v in pose.values())
    assert abs(pose["support_tilt"] - commanded_tilt(pose["time"])) < 1e-3
    assert mid["progress"] == pytest.approx(pose["time"] / DURATION_S, abs=0.02)

    final = wait_for_jobs(client, [job_id])[job_id]
    assert final["state"] == "done", final
    done = client.get(f"/api/jobs/{job_id}/latest").json()
    assert done["state"] == "done" and done["progress"] == 1.0
    assert done["pose"]["time"] == pytest.approx(DURATION_S, abs=1e-6)
    assert abs(done["pose"]["support_tilt"] - commanded_tilt(DURATION_S)) < 1e-3


def test_latest_of_an_unknown_job_is_404(client: TestClient) -> None:
    r = client.get("/api/jobs/job_" + "0" * 32 + "/latest")
    assert r.status_code == 404
    assert client.get("/api/jobs/not-a-job/latest").status_code == 422


def test_an_old_database_gains_the_pose_column(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite"
    conn = sqlite3.connect(path)
    conn.executescript(  # the jobs table as the first release created it
        "CREATE TABLE jobs (seq INTEGER PRIMARY KEY AUTOINCREMENT, job_id TEXT NOT NULL UNIQUE, "
        "run_id TEXT NOT NULL UNIQUE, owner TEXT NOT NULL, kind TEXT NOT NULL, sweep_id TEXT, "
        "priority INTEGER NOT NULL, state TEXT NOT NULL, progress REAL NOT NULL DEFAULT 0, "
        "attempt INTEGER NOT NULL DEFAULT 0, cancel_requested INTEGER NOT NULL DEFAULT 0, "
        "spec TEXT NOT NULL, outcome TEXT, error TEXT, created_at REAL NOT NULL, "
        "started_at REAL, finished_at REAL, updated_at REAL NOT NULL);"
    )
    conn.close()
    queue = JobQueue(Database(path))
    queue.create_schema()
    queue.create_schema()  # idempotent
    with Database(path).session() as c:
        columns = {r["name"] for r in c.execute("PRAGMA table_info(jobs)")}
    assert "latest_pose" in columns


def test_only_the_current_attempt_stores_a_pose(tmp_path: Path) -> None:
    from declab.spec import ExperimentSpec

    queue = JobQueue(Database(tmp_path / "q.sqlite"))
    queue.create_schema()
    (job_id,) = queue.submit([ExperimentSpec.model_validate(SPEC)], owner="t")
    job = queue.claim()
    assert job is not None and job.latest_pose is None
    queue.set_progress(job_id, job.attempt, 0.5, pose={"time": 1.0})
    assert queue.get(job_id).latest_pose == {"time": 1.0}  # type: ignore[union-attr]
    queue.set_progress(job_id, job.attempt - 1, 0.7, pose={"time": 9.0})  # a stale attempt
    latest = queue.get(job_id)
    assert latest is not None and latest.latest_pose == {"time": 1.0} and latest.progress == 0.5
