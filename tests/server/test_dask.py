"""Scale-out: the same queue dispatches to a local Dask cluster, and a sweep gives
bit-identical traces to the local process pool."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pandas as pd
from distributed import LocalCluster
from fastapi.testclient import TestClient

from declab.server import create_app
from declab.server.settings import Settings
from serverproc import wait_for_jobs

from .conftest import lab_of, short_spec

SWEEP = {
    "base": short_spec(
        duration_s=1.0, noise={"vestibular_angle_deg": 0.05, "joint_torque_nm": 0.5}
    ).model_dump(mode="json"),
    "grid": {"seed": [11, 12], "controller.modules.ankle.kp_mgh": [1.0, 1.3]},
}


@contextmanager
def lab(data_root: Path, **settings: Any) -> Iterator[TestClient]:
    values: dict[str, Any] = {"data_root": data_root, "presets_dir": data_root, "auth": "off"}
    values.update(settings)
    with TestClient(create_app(Settings(**values))) as client:
        yield client


def run_sweep(client: TestClient) -> dict[tuple[Any, ...], pd.DataFrame]:
    """Run SWEEP; traces keyed by (seed, kp)."""
    r = client.post("/api/sweeps", json=SWEEP)
    assert r.status_code == 202, r.text
    jobs = wait_for_jobs(client, r.json()["job_ids"], timeout_s=120)
    assert {j["state"] for j in jobs.values()} == {"done"}, jobs
    store = lab_of(client).store
    out = {}
    for job in jobs.values():
        run = client.get(f"/api/runs/{job['run_id']}").json()
        key = (run["params"]["seed"], run["params"]["controller.modules.ankle.kp_mgh"])
        out[key] = store.read_frame(run["path"])
    return out


def test_dask_cluster_matches_the_local_pool(tmp_path: Path) -> None:
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        lab(tmp_path / "dask", dask_scheduler=cluster.scheduler_address) as client,
    ):
        health = client.get("/api/health").json()
        assert health["executor"] == "dask" and health["dispatcher_running"]
        assert health["workers"] == 2
        on_dask = run_sweep(client)
    with lab(tmp_path / "local", workers=2) as client:
        on_pool = run_sweep(client)
    assert sorted(on_dask) == sorted(on_pool) and len(on_pool) == 4
    for key, frame in on_pool.items():
        pd.testing.assert_frame_equal(on_dask[key], frame, check_exact=True)
    # different seeds really give different traces (the comparison is not vacuous)
    assert not on_pool[(11, 1.0)].equals(on_pool[(12, 1.0)])
