"""Token authentication and ownership: 401 without or with a wrong key, 403 on
another user's run or job, listing across the lab, and the admin command."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from declab.server import create_app
from declab.server.auth import ApiKeys
from declab.server.settings import Settings
from declab.store import Database
from serverproc import wait_for_jobs

from .conftest import lab_of, short_spec, subprocess_env


@pytest.fixture(scope="module")
def lab_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    root = tmp_path_factory.mktemp("auth")
    settings = Settings(data_root=root / "data", presets_dir=root, workers=1, auth="on")
    with TestClient(create_app(settings)) as client:
        yield client


@pytest.fixture(scope="module")
def tokens(lab_client: TestClient) -> dict[str, str]:
    keys = lab_of(lab_client).keys
    return {user: keys.create(user) for user in ("alice", "bob")}


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def test_auth_defaults_follow_the_bind_address() -> None:
    assert not Settings(host="127.0.0.1").auth_enabled
    assert not Settings(host="localhost").auth_enabled
    assert not Settings(host="::1").auth_enabled
    assert Settings(host="0.0.0.0").auth_enabled
    assert Settings(host="10.1.2.3").auth_enabled
    assert not Settings(host="0.0.0.0", auth="off").auth_enabled
    assert Settings(host="127.0.0.1", auth="on").auth_enabled


def test_no_token_and_wrong_token_are_401(lab_client: TestClient, tokens: dict[str, str]) -> None:
    spec = short_spec().model_dump(mode="json")
    r = lab_client.get("/api/runs")
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert lab_client.post("/api/runs", json=spec).status_code == 401
    wrong = "dl_" + tokens["alice"][3:19] + "_" + "x" * 43  # alice's key id, another secret
    for token in (wrong, "nonsense", tokens["alice"] + "x"):
        assert lab_client.get("/api/runs", headers=bearer(token)).status_code == 401
    assert lab_client.get("/api/health").status_code == 200  # the health check needs no key


def test_the_queue_of_mine_is_the_caller_s(lab_client: TestClient, tokens: dict[str, str]) -> None:
    """``GET /api/jobs?mine=true``: each user's own jobs (the dashboard's queue);
    without it, the lab's."""
    alice, bob = bearer(tokens["alice"]), bearer(tokens["bob"])
    spec = short_spec(duration_s=0.5, tags=["mine"]).model_dump(mode="json")
    job_id = lab_client.post("/api/runs", json=spec, headers=alice).json()["job_id"]
    try:
        mine = lab_client.get("/api/jobs", params={"mine": "true"}, headers=alice).json()
        assert job_id in [j["job_id"] for j in mine["items"]]
        assert {j["owner"] for j in mine["items"]} == {"alice"}
        theirs = lab_client.get("/api/jobs", params={"mine": "true"}, headers=bob).json()
        assert job_id not in [j["job_id"] for j in theirs["items"]]
        assert all(j["owner"] == "bob" for j in theirs["items"])
        everyone = lab_client.get("/api/jobs", headers=bob).json()
        assert job_id in [j["job_id"] for j in everyone["items"]]
    finally:
        lab_client.post(f"/api/jobs/{job_id}/cancel", headers=alice)


def test_owners_only_modify_their_own(lab_client: TestClient, tokens: dict[str, str]) -> None:
    alice, bob = bearer(tokens["alice"]), bearer(tokens["bob"])
    spec = short_spec(duration_s=0.5, tags=["auth"]).model_dump(mode="json")
    created = lab_client.post("/api/runs", json=spec, headers=alice).json()
    job_id, run_id = created["job_id"], created["run_id"]
    assert lab_client.post(f"/api/jobs/{job_id}/cancel", headers=bob).status_code == 403
    lab_client.headers.update(alice)
    try:
        wait_for_jobs(lab_client, [job_id])
    finally:
        lab_client.headers.pop("Authorization")
    job = lab_client.get(f"/api/jobs/{job_id}", headers=bob).json()
    assert job["owner"] == "alice" and job["state"] == "done"
    # listing and reading are allowed across the lab
    listed = lab_client.get("/api/runs", params={"tag": "auth"}, headers=bob).json()
    assert [r["run_id"] for r in listed["items"]] == [run_id]
    assert listed["items"][0]["owner"] == "alice"
    assert lab_client.get(f"/api/runs/{run_id}/traces", headers=bob).status_code == 200
    r = lab_client.delete(f"/api/runs/{run_id}", headers=bob)
    assert r.status_code == 403 and "alice" in r.json()["detail"]
    assert lab_client.get(f"/api/runs/{run_id}", headers=bob).status_code == 200
    assert lab_client.delete(f"/api/runs/{run_id}", headers=alice).status_code == 204


def test_revoked_keys_stop_working(tmp_path: Path) -> None:
    keys = ApiKeys(Database(tmp_path / "db.sqlite"))
    keys.create_schema()
    token = keys.create("carol")
    assert keys.verify(token) == "carol"
    (key,) = keys.list_keys()
    assert keys.revoke(key.key_id)
    assert keys.verify(token) is None
    with pytest.raises(ValueError, match="user"):
        keys.create("no spaces allowed")


def test_admin_command_creates_a_stored_hashed_key(tmp_path: Path) -> None:
    data = tmp_path / "data"

    def admin(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "declab.server.admin", "--data", str(data), *args],
            env=subprocess_env(),
            capture_output=True,
            text=True,
            check=False,
        )

    created = admin("create-key", "dave")
    assert created.returncode == 0, created.stderr
    token = created.stdout.strip()
    keys = ApiKeys(Database(data / "declab.sqlite"))
    assert keys.verify(token) == "dave"
    assert token not in (data / "declab.sqlite").read_bytes().decode(errors="replace")
    listed = admin("list-keys")
    assert "dave" in listed.stdout and "active" in listed.stdout
    key_id = listed.stdout.split()[0]
    assert admin("revoke-key", key_id).returncode == 0
    assert keys.verify(token) is None
    assert admin("create-key", "bad user!").returncode == 2


def test_failed_authentication_is_rate_limited(tmp_path: Path) -> None:
    settings = Settings(
        data_root=tmp_path / "data",
        presets_dir=tmp_path,
        workers=0,
        auth="on",
        max_failed_auth_per_minute=3,
    )
    with TestClient(create_app(settings)) as client:
        good = lab_of(client).keys.create("carol")
        wrong = bearer("dl_" + "0" * 16 + "_" + "x" * 43)
        statuses = [client.get("/api/jobs", headers=wrong).status_code for _ in range(5)]
        assert statuses == [401, 401, 401, 429, 429]
        limited = client.get("/api/jobs", headers=wrong)
        assert limited.status_code == 429 and int(limited.headers["Retry-After"]) >= 1
        # the limit is per presented key: another user's valid key still gets in
        # (tests/server/test_login_limiter.py)
        assert client.get("/api/jobs", headers=bearer(good)).status_code == 200
        assert client.get("/api/health").status_code == 200  # health needs no key


def test_api_keys_are_never_accepted_in_urls(
    lab_client: TestClient, tokens: dict[str, str]
) -> None:
    for params in ({"api_key": tokens["alice"]}, {"tag": tokens["alice"]}, {"token": "x"}):
        r = lab_client.get("/api/runs", params=params, headers=bearer(tokens["alice"]))
        assert r.status_code == 400 and "not accepted in URLs" in r.json()["detail"], params
    assert lab_client.get("/api/runs", headers=bearer(tokens["alice"])).status_code == 200


def test_admin_options_go_before_or_after_the_command(tmp_path: Path) -> None:
    from declab.server.admin import main as admin

    data = str(tmp_path / "d")
    assert admin(["create-key", "dave", "--data", data]) == 0
    assert admin(["--data", data, "create-key", "erin"]) == 0
    users = [k.user for k in ApiKeys(Database(Path(data) / "declab.sqlite")).list_keys()]
    assert users == ["dave", "erin"]
