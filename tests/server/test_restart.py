"""A real server process: kill -9 while jobs run, restart, and every job ends done
exactly once, with no run lost or duplicated and no partial file; 50 concurrent
submissions, none lost."""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import psutil

from serverproc import wait_for_jobs

from .conftest import ServerProcess, short_spec


def run_files(data_root: Path) -> tuple[list[Path], list[Path]]:
    """(visible run files, everything else) under the run store."""
    files = [p for p in (data_root / "runs").rglob("*") if p.is_file()]
    visible = [p for p in files if p.suffix == ".parquet" and not p.name.startswith(".")]
    return visible, [p for p in files if p not in visible]


def test_kill_9_with_jobs_running_then_restart(server_process: ServerProcess) -> None:
    server = server_process
    server.start()
    n_jobs = 10
    with httpx.Client(base_url=server.url, timeout=30) as client:
        specs = [
            short_spec(seed=s, duration_s=40.0, tags=["restart"]).model_dump(mode="json")
            for s in range(n_jobs)
        ]
        created = [client.post("/api/runs", json=spec).json() for spec in specs]
        job_ids = [c["job_id"] for c in created]
        # Wait until jobs are running and at least one has finished: kill mid-flight.
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:
            counts = client.get("/api/health").json()["queue"]
            if counts["done"] >= 1 and counts["running"] >= 1:
                break
            time.sleep(0.05)
        else:
            raise AssertionError(f"jobs never got going: {counts}\n{server.log()}")
    assert server.proc is not None
    workers = psutil.Process(server.proc.pid).children(recursive=True)
    assert workers, "the server has worker processes"
    server.kill()
    _, still_alive = psutil.wait_procs(workers, timeout=10)
    assert not still_alive, "worker processes exit when their server dies"

    restarted = ServerProcess(server.data_root)
    try:
        restarted.start()
        with httpx.Client(base_url=restarted.url, timeout=30) as client:
            jobs = wait_for_jobs(client, job_ids, timeout_s=150)
            assert {j["state"] for j in jobs.values()} == {"done"}, jobs
            assert max(j["attempt"] for j in jobs.values()) >= 2, "some job was interrupted"
            runs = client.get("/api/runs", params={"tag": "restart", "limit": 100}).json()
            run_ids = [r["run_id"] for r in runs["items"]]
            assert runs["total"] == n_jobs and len(set(run_ids)) == n_jobs
            assert set(run_ids) == {j["run_id"] for j in jobs.values()}
            assert client.get("/api/jobs").json()["total"] == n_jobs
    finally:
        restarted.stop()
    visible, other = run_files(server.data_root)
    assert len(visible) == n_jobs and other == []
    assert {p.stem for p in visible} == set(run_ids)


def test_fifty_concurrent_submissions_none_lost(server_process: ServerProcess) -> None:
    server = server_process
    server.start()
    spec = short_spec(duration_s=0.2, tags=["burst"]).model_dump(mode="json")
    with httpx.Client(base_url=server.url, timeout=60) as client:

        def post(i: int) -> str:
            r = client.post("/api/runs", json={**spec, "seed": i})
            assert r.status_code == 202, r.text
            return str(r.json()["job_id"])

        with ThreadPoolExecutor(max_workers=50) as pool:
            job_ids = list(pool.map(post, range(50)))
        assert len(set(job_ids)) == 50
        jobs = wait_for_jobs(client, job_ids, timeout_s=150)
        assert {j["state"] for j in jobs.values()} == {"done"}
        runs = client.get("/api/runs", params={"tag": "burst", "limit": 100}).json()
        assert runs["total"] == 50
        assert sorted(r["seed"] for r in runs["items"]) == list(range(50))
    visible, other = run_files(server.data_root)
    assert len(visible) == 50 and other == []
