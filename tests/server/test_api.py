"""The REST API through the real app (FastAPI TestClient) with real worker processes."""

from __future__ import annotations

import io
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest
from fastapi.testclient import TestClient

from declab.server import create_app
from declab.server.settings import Settings, default_presets_dir
from serverproc import wait_for_jobs

from .conftest import lab_of, short_spec

PRESET = """
description = "a quick sine"
duration_s = 1.0
tags = ["preset"]
[[stimuli]]
protocol = "support_tilt_sine"
amplitude_deg = 1.0
frequency_hz = 0.5
"""


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    root = tmp_path_factory.mktemp("api")
    (root / "presets").mkdir()
    (root / "presets" / "quick_sine.toml").write_text(PRESET)
    settings = Settings(
        data_root=root / "data",
        presets_dir=root / "presets",
        workers=2,
        auth="off",
        max_duration_s=120.0,
        max_sweep_size=20,
        max_request_bytes=64_000,
    )
    with TestClient(create_app(settings)) as c:
        yield c


def submit(client: TestClient, spec: dict[str, Any]) -> dict[str, Any]:
    r = client.post("/api/runs", json=spec)
    assert r.status_code == 202, r.text
    created: dict[str, Any] = r.json()
    return created


@pytest.fixture(scope="module")
def two_runs(client: TestClient) -> list[dict[str, Any]]:
    """Two finished runs that differ in the ankle gain."""
    created = [
        submit(
            client,
            short_spec(
                seed=5, controller={"modules": {"ankle": {"kp_mgh": kp}}}, tags=["api", f"kp{kp}"]
            ).model_dump(mode="json"),
        )
        for kp in (1.0, 1.5)
    ]
    jobs = wait_for_jobs(client, [c["job_id"] for c in created])
    assert {j["state"] for j in jobs.values()} == {"done"}, jobs
    return created


def test_health(client: TestClient) -> None:
    body = client.get("/api/health").json()
    assert body["status"] == "ok" and body["executor"] == "local" and body["workers"] == 2
    assert body["versions"]["declab"] and body["versions"]["mujoco"]
    assert body["auth"] is False
    # The form offers the server's limits, not the spec's own (3600 s).
    settings = lab_of(client).settings
    assert body["limits"]["max_duration_s"] == settings.max_duration_s
    assert body["limits"]["max_steps"] == settings.max_steps_per_job


def test_openapi_docs(client: TestClient) -> None:
    assert client.get("/docs").status_code == 200
    paths = client.get("/openapi.json").json()["paths"]
    for path in ("/api/runs", "/api/sweeps", "/api/jobs/{job_id}/events", "/api/compare"):
        assert path in paths


def test_invalid_spec_is_422_naming_the_field_and_nothing_is_queued(client: TestClient) -> None:
    before = client.get("/api/jobs").json()["total"]
    bad = short_spec().model_dump(mode="json")
    bad["controller"] = {"modules": {"ankle": {"kp_mgh": -1}}}
    r = client.post("/api/runs", json=bad)
    assert r.status_code == 422
    assert ["body", "controller", "modules", "ankle", "kp_mgh"] in [
        e["loc"] for e in r.json()["detail"]
    ]
    too_long = short_spec(duration_s=500.0).model_dump(mode="json")
    r = client.post("/api/runs", json=too_long)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "duration_s"]
    assert client.get("/api/jobs").json()["total"] == before


def test_progress_streams_as_server_sent_events(client: TestClient) -> None:
    created = submit(client, short_spec(duration_s=2.0).model_dump(mode="json"))
    events: list[tuple[str, dict[str, Any]]] = []
    with client.stream("GET", created["links"]["events"]) as stream:
        assert stream.headers["content-type"].startswith("text/event-stream")
        name = None
        for line in stream.iter_lines():
            if line.startswith("event: "):
                name = line[len("event: ") :]
            elif line.startswith("data: "):
                assert name is not None
                events.append((name, json.loads(line[len("data: ") :])))
    assert events[-1][0] == "end" and events[-1][1]["state"] == "done"
    progress = [data["progress"] for name, data in events if name == "progress"]
    assert progress == sorted(progress) and progress[-1] == 1.0


def test_run_documents(client: TestClient, two_runs: list[dict[str, Any]]) -> None:
    run_id = two_runs[0]["run_id"]
    run = client.get(f"/api/runs/{run_id}").json()
    assert run["outcome"] in {"completed", "fell", "unstable"}
    assert run["params"]["controller.modules.ankle.kp_mgh"] == 1.0
    assert run["versions"]["mujoco"] and run["n_samples"] > 0
    spec = client.get(f"/api/runs/{run_id}/spec").json()
    assert spec["controller"]["modules"]["ankle"]["kp_mgh"] == 1.0 and spec["seed"] == 5
    metrics = client.get(f"/api/runs/{run_id}/metrics").json()
    assert metrics["outcome"] == run["outcome"] and metrics["metrics"]


def test_traces_in_three_formats(client: TestClient, two_runs: list[dict[str, Any]]) -> None:
    run_id = two_runs[0]["run_id"]
    full = client.get(f"/api/runs/{run_id}/traces").json()
    n = full["n_samples"]
    assert full["every"] == 1 and len(full["data"]["time"]) == n
    assert {"time", "support_tilt", "com_angle"} <= set(full["columns"])
    some = client.get(
        f"/api/runs/{run_id}/traces", params={"columns": "com_angle,support_tilt", "every": 10}
    ).json()
    assert some["columns"] == ["time", "com_angle", "support_tilt"]
    assert some["data"]["com_angle"] == full["data"]["com_angle"][::10]
    capped = client.get(f"/api/runs/{run_id}/traces", params={"max_points": 50}).json()
    assert len(capped["data"]["time"]) <= 50
    csv = client.get(f"/api/runs/{run_id}/traces", params={"format": "csv", "columns": "cop_x"})
    assert csv.headers["content-type"].startswith("text/csv")
    assert csv.text.splitlines()[0] == "time,cop_x" and len(csv.text.splitlines()) == n + 1
    raw = client.get(f"/api/runs/{run_id}/traces", params={"format": "parquet"})
    table = pq.read_table(io.BytesIO(raw.content))
    assert (
        table.num_rows == n and table.column("com_angle").to_pylist() == full["data"]["com_angle"]
    )
    assert b"declab.spec" in (table.schema.metadata or {})
    r = client.get(f"/api/runs/{run_id}/traces", params={"columns": "no_such_column"})
    assert r.status_code == 422 and "no_such_column" in r.text


def test_search(client: TestClient, two_runs: list[dict[str, Any]]) -> None:
    ids = {r["run_id"] for r in two_runs}

    def found(**params: Any) -> set[str]:
        r = client.get("/api/runs", params=params)
        assert r.status_code == 200, r.text
        return {item["run_id"] for item in r.json()["items"]} & ids

    assert found(tag="api") == ids
    assert found(tag="kp1.5") == {two_runs[1]["run_id"]}
    assert found(protocol="support_tilt_sine") == ids
    assert found(where="controller.modules.ankle.kp_mgh>1.2") == {two_runs[1]["run_id"]}
    assert found(where=["controller.modules.ankle.kp_mgh>=1", "seed=5"]) == ids
    assert found(protocol="push") == set()
    r = client.get("/api/runs", params={"where": "kp_mgh>>1"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "where"]


def test_compare(client: TestClient, two_runs: list[dict[str, Any]]) -> None:
    ids = [r["run_id"] for r in two_runs]
    r = client.post(
        "/api/compare", json={"run_ids": ids, "columns": ["com_angle"], "max_points": 100}
    )
    assert r.status_code == 200, r.text
    body = r.json()
    assert 2 <= len(body["time"]) <= 100
    for run_id in ids:
        assert len(body["runs"][run_id]["com_angle"]) == len(body["time"])
    differing = body["parameters"]["differing"]
    assert differing["controller.modules.ankle.kp_mgh"] == {ids[0]: 1.0, ids[1]: 1.5}
    assert "seed" not in differing and body["parameters"]["n_common"] > 5
    r = client.post("/api/compare", json={"run_ids": ids, "columns": ["nope"]})
    assert r.status_code == 422


def test_sweep(client: TestClient) -> None:
    base = short_spec(duration_s=0.5, tags=["sweep-test"]).model_dump(mode="json")
    too_big = {"base": base, "grid": {"seed": list(range(21))}}
    r = client.post("/api/sweeps", json=too_big)
    assert r.status_code == 422 and "at most 20" in r.text
    invalid_point = {"base": base, "grid": {"controller.modules.ankle.kp_mgh": [1.0, 50.0]}}
    r = client.post("/api/sweeps", json=invalid_point)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "points", 1]
    ok = {
        "base": base,
        "grid": {"controller.modules.ankle.kp_mgh": [0.9, 1.1]},
        "random": {
            "n": 2,
            "seed": 1,
            "parameters": {"stimuli.0.amplitude_deg": {"low": 0.5, "high": 1.5}},
        },
    }
    r = client.post("/api/sweeps", json=ok)
    assert r.status_code == 202, r.text
    sweep = r.json()
    assert sweep["n_points"] == 4
    jobs = wait_for_jobs(client, sweep["job_ids"])
    assert {j["state"] for j in jobs.values()} == {"done"}
    assert {j["kind"] for j in jobs.values()} == {"sweep_point"}
    doc = client.get(f"/api/sweeps/{sweep['sweep_id']}").json()
    assert doc["counts"]["done"] == 4 and doc["n_points"] == 4
    runs = client.get("/api/runs", params={"sweep_id": sweep["sweep_id"]}).json()
    assert runs["total"] == 4
    kps = sorted(r["params"]["controller.modules.ankle.kp_mgh"] for r in runs["items"])
    assert kps == [0.9, 0.9, 1.1, 1.1]


def test_cancel_queued_and_ended_jobs(client: TestClient, two_runs: list[dict[str, Any]]) -> None:
    r = client.post(f"/api/jobs/{two_runs[0]['job_id']}/cancel")
    assert r.status_code == 409
    assert client.post("/api/jobs/job_" + "0" * 32 + "/cancel").status_code == 404


def test_delete_run(client: TestClient) -> None:
    created = submit(client, short_spec(duration_s=0.5).model_dump(mode="json"))
    wait_for_jobs(client, [created["job_id"]])
    run_id = created["run_id"]
    path = client.get(f"/api/runs/{run_id}").json()["path"]
    lab = lab_of(client)
    assert lab.store.exists(path)
    assert client.delete(f"/api/runs/{run_id}").status_code == 204
    assert client.get(f"/api/runs/{run_id}").status_code == 404
    assert not lab.store.exists(path)
    assert client.delete(f"/api/runs/{run_id}").status_code == 404


def test_presets(client: TestClient) -> None:
    listing = client.get("/api/presets").json()
    assert [p["name"] for p in listing["items"]] == ["quick_sine"] and listing["errors"] == []
    spec = client.get("/api/presets/quick_sine").json()
    assert spec["name"] == "quick_sine" and spec["stimuli"][0]["protocol"] == "support_tilt_sine"
    assert client.get("/api/presets/nope").status_code == 404
    assert client.get("/api/presets/..%2F..%2Fpyproject").status_code in {404, 422}


def test_repository_presets_all_load() -> None:
    """Every preset shipped in experiments/ is a valid spec (an empty folder passes)."""
    from declab.spec import load_spec

    for path in sorted(Path(default_presets_dir()).glob("*.toml")):
        load_spec(path)


def test_ids_are_validated_by_pattern(client: TestClient) -> None:
    for url in ("/api/runs/run_123", "/api/runs/..%2Fx/spec", "/api/jobs/job_zz", "/api/sweeps/x"):
        assert client.get(url).status_code in {404, 422}, url
    assert client.get("/api/runs/run_" + "f" * 32).status_code == 404


def test_request_size_limit(client: TestClient) -> None:
    huge = short_spec().model_dump(mode="json")
    huge["description"] = "x" * 70_000
    r = client.post("/api/runs", json=huge)
    assert r.status_code == 413 and "too large" in r.text

    def chunks() -> Iterator[bytes]:  # no Content-Length: counted as it streams
        yield b'{"duration_s": 1, "description": "'
        for _ in range(100):
            yield b"y" * 1_000
        yield b'"}'

    r = client.post("/api/runs", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413


def test_a_fall_is_a_recorded_outcome_and_a_core_error_a_failed_job(client: TestClient) -> None:
    push = {"protocol": "push", "amplitude_n": 2000, "duration_ms": 500, "start_s": 0.2}
    fell = submit(client, short_spec(duration_s=3.0, stimuli=[push]).model_dump(mode="json"))
    bad_link = {**push, "amplitude_n": 10, "link": "nolink"}
    refused = client.post("/api/runs", json=short_spec(stimuli=[bad_link]).model_dump(mode="json"))
    assert refused.status_code == 422, refused.text
    error = refused.json()["detail"][0]
    assert error["loc"] == ["body", "stimuli", 0, "link"] and "hat" in error["allowed"]
    # A spec that gets past the door (queued directly) fails in the worker, recorded.
    (job_id,) = lab_of(client).queue.submit([short_spec(stimuli=[bad_link])], owner="local")
    failed = {"job_id": job_id, "run_id": "run_" + job_id[len("job_") :]}
    jobs = wait_for_jobs(client, [fell["job_id"], failed["job_id"]])
    assert jobs[fell["job_id"]]["state"] == "done" and jobs[fell["job_id"]]["outcome"] == "fell"
    run = client.get(f"/api/runs/{fell['run_id']}").json()
    assert run["outcome"] == "fell" and 0.2 < run["fall_time"] < 3.0
    assert client.get("/api/runs", params={"outcome": "fell"}).json()["total"] >= 1
    job = jobs[failed["job_id"]]
    assert job["state"] == "failed" and "nolink" in job["error"] and "link" in job["error"]
    assert client.get(f"/api/runs/{failed['run_id']}").status_code == 404


def test_cancel_a_sweep(client: TestClient) -> None:
    base = short_spec(duration_s=60.0).model_dump(mode="json")
    created = client.post("/api/sweeps", json={"base": base, "grid": {"seed": list(range(8))}})
    assert created.status_code == 202
    sweep_id = created.json()["sweep_id"]
    r = client.post(f"/api/sweeps/{sweep_id}/cancel")
    assert r.status_code == 200
    jobs = wait_for_jobs(client, created.json()["job_ids"])
    assert "cancelled" in {j["state"] for j in jobs.values()}
    assert {j["state"] for j in jobs.values()} <= {"cancelled", "done"}
    counts = client.get(f"/api/sweeps/{sweep_id}").json()["counts"]
    assert counts["queued"] == counts["running"] == 0
    assert client.post("/api/sweeps/sweep_" + "0" * 32 + "/cancel").status_code == 404


def test_oversized_trace_answers_are_refused(
    client: TestClient, two_runs: list[dict[str, Any]], monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = lab_of(client).settings
    monkeypatch.setattr(settings, "max_trace_points", 1_000)
    url = f"/api/runs/{two_runs[0]['run_id']}/traces"
    r = client.get(url)
    assert r.status_code == 422 and "max_points" in r.text
    assert client.get(url, params={"columns": "com_angle", "max_points": 400}).status_code == 200
    assert client.get(url, params={"format": "parquet"}).status_code == 200


def test_a_prts_run_has_its_frf_and_human_likeness(client: TestClient) -> None:
    raw = short_spec(duration_s=40.0).model_dump(mode="json")
    raw["stimuli"] = [{"protocol": "support_tilt_prts", "peak_to_peak_deg": 1.0, "cycles": 2}]
    created = submit(client, raw)
    job = wait_for_jobs(client, [created["job_id"]])[created["job_id"]]
    assert job["state"] == "done", job
    run_id = created["run_id"]
    frf = client.get(f"/api/runs/{run_id}/frf").json()
    assert frf["run_id"] == run_id and len(frf["frf"]) == 1
    tilt = frf["frf"][0]
    assert tilt["stimulus"] == "support_tilt_prts" and "leg" in tilt["segments"]
    score = frf["human_likeness"]["scores"]
    assert set(score) >= {"leg", "trunk"} and all(v > 0 for v in score.values())
    metrics = client.get(f"/api/runs/{run_id}/metrics").json()["metrics"]
    assert metrics["human_likeness_leg"] == pytest.approx(score["leg"])
    assert client.get(f"/api/runs/{run_id}/analysis").json()["sway"]


def test_a_run_without_prts_has_an_empty_frf(client: TestClient) -> None:
    created = submit(client, short_spec().model_dump(mode="json"))
    assert wait_for_jobs(client, [created["job_id"]])[created["job_id"]]["state"] == "done"
    frf = client.get(f"/api/runs/{created['run_id']}/frf").json()
    assert frf["frf"] == []
    assert client.get("/api/runs/run_" + "0" * 32 + "/frf").status_code == 404
