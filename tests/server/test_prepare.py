"""No compile in a user's path: ``declab prepare`` and a server that prepares its
workers (and itself) before ``/api/health`` reports ready."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from fastapi.testclient import TestClient

from declab.server import create_app
from declab.server.settings import Settings
from serverproc import wait_for_jobs

from .conftest import lab_of, short_spec, subprocess_env


def test_declab_prepare_reports_its_stages() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "declab.cli", "prepare"],
        env=subprocess_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout
    assert "preparing the controller" in out and "controller ready" in out
    assert "numba cache:" in out


def test_health_says_preparing_until_every_worker_is_warm(tmp_path: Path) -> None:
    settings = Settings(
        data_root=tmp_path / "data", presets_dir=tmp_path, workers=2, auth="off", viewer=False
    )
    with TestClient(create_app(settings)) as client:
        first = client.get("/api/health").json()
        assert first["status"] == "ok"
        assert first["ready"] is False and "preparing the controller" in first["preparing"]
        deadline = time.monotonic() + 180.0
        health = first
        while not health["ready"] and time.monotonic() < deadline:
            time.sleep(0.2)
            health = client.get("/api/health").json()
        assert health["ready"] is True and health["preparing"] is None
        dispatcher = lab_of(client).dispatcher
        assert dispatcher is not None and dispatcher.warm_up_s is not None
        assert len(dispatcher._warm_pids) == 2  # both processes answered, warm
        job_id = client.post("/api/runs", json=short_spec().model_dump(mode="json")).json()[
            "job_id"
        ]
        (job,) = wait_for_jobs(client, [job_id]).values()
        assert job["state"] == "done", job
