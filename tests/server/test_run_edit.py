"""Tags and notes edited after a run is stored: ``PATCH /api/runs/{id}``, its
limits and ownership, the search that finds them, and the catalog migration
that adds the notes column to an older database."""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from declab.server.app import create_app
from declab.server.lab import Lab
from declab.server.settings import Settings
from declab.store.catalog import RunCatalog, RunQuery, RunRecord
from declab.store.sqlite import Database


def record(index: int, owner: str = "alice", **overrides: Any) -> RunRecord:
    """A catalog row (no run file: annotations touch the catalog only)."""
    values: dict[str, Any] = {
        "run_id": f"run_{index:032x}",
        "owner": owner,
        "name": f"trial{index}",
        "protocol": "push",
        "outcome": "completed",
        "seed": index,
        "duration_s": 1.0,
        "n_samples": 1000,
        "path": f"protocol=push/run_{index:032x}.parquet",
        "created_at": 1_000.0 + index,
        "declab_version": "t",
        "mujoco_version": "t",
        "spec": {"duration_s": 1.0},
        "params": {"seed": index},
        "tags": ["launch-tag"],
    }
    values.update(overrides)
    return RunRecord(**values)


def open_lab(root: Path, auth: str) -> Lab:
    settings = Settings(data_root=root / "data", presets_dir=root, workers=0, auth=auth)
    return Lab.open(settings, run_jobs=False)


@pytest.fixture
def local(tmp_path: Path) -> Iterator[tuple[Lab, TestClient]]:
    """Auth off: the caller is the local admin."""
    lab = open_lab(tmp_path, "off")
    with TestClient(create_app(lab.settings, lab=lab)) as client:
        yield lab, client


@pytest.fixture
def shared(tmp_path: Path) -> Iterator[tuple[Lab, TestClient, dict[str, dict[str, str]]]]:
    """Auth on, with keys for alice and bob."""
    lab = open_lab(tmp_path, "on")
    with TestClient(create_app(lab.settings, lab=lab)) as client:
        keys = {u: {"Authorization": f"Bearer {lab.keys.create(u)}"} for u in ("alice", "bob")}
        yield lab, client, keys


def found(client: TestClient, **params: Any) -> list[str]:
    r = client.get("/api/runs", params=params)
    assert r.status_code == 200, r.text
    return [item["run_id"] for item in r.json()["items"]]


def test_tags_and_notes_are_edited_and_searchable(local: tuple[Lab, TestClient]) -> None:
    lab, client = local
    a, b = record(1), record(2, name="other")
    lab.catalog.upsert(a)
    lab.catalog.upsert(b)
    assert client.get(f"/api/runs/{a.run_id}").json()["notes"] == ""

    note = "Ankle gain 1.2: sways LESS than the human mean at 0.05 Hz (50% of runs)"
    r = client.patch(f"/api/runs/{a.run_id}", json={"tags": ["reviewed", "fig3"], "notes": note})
    assert r.status_code == 200, r.text
    assert r.json()["tags"] == ["reviewed", "fig3"] and r.json()["notes"] == note
    stored = client.get(f"/api/runs/{a.run_id}").json()
    assert stored["tags"] == ["reviewed", "fig3"] and stored["notes"] == note

    assert found(client, tag="reviewed") == [a.run_id]
    assert found(client, tag="launch-tag") == [b.run_id]  # the old tag was replaced
    assert found(client, q="sways less") == [a.run_id]  # note text, any case
    assert found(client, q="FIG") == [a.run_id]  # part of a tag
    assert found(client, q="other") == [b.run_id]  # the name
    assert found(client, q="50%") == [a.run_id]  # literal, not a LIKE pattern
    assert found(client, q="5_%") == []
    assert found(client, q="sways", tag="fig3") == [a.run_id]
    assert found(client, q="nowhere") == []

    # one field alone leaves the other as it was; repeated tags are kept once
    r = client.patch(f"/api/runs/{a.run_id}", json={"tags": ["x", "x", "y"]})
    assert r.json()["tags"] == ["x", "y"] and r.json()["notes"] == note
    r = client.patch(f"/api/runs/{a.run_id}", json={"notes": ""})
    assert r.json()["tags"] == ["x", "y"] and r.json()["notes"] == ""
    assert found(client, q="sways") == []


def test_edits_are_validated_naming_the_field_and_its_limits(
    local: tuple[Lab, TestClient],
) -> None:
    lab, client = local
    run = record(3)
    lab.catalog.upsert(run)
    url = f"/api/runs/{run.run_id}"

    def refused(body: Any) -> dict[str, Any]:
        r = client.patch(url, json=body)
        assert r.status_code == 422, (body, r.text)
        (error,) = r.json()["detail"][:1]
        return error

    long_tag = refused({"tags": ["ok", "t" * 65]})
    assert long_tag["loc"] == ["body", "tags", 1] and "64" in long_tag["msg"]
    assert "at most 64 characters" in long_tag["allowed"]
    too_many = refused({"tags": [f"t{i}" for i in range(33)]})
    assert too_many["loc"] == ["body", "tags"] and "32" in too_many["msg"]
    assert "0 to 32 items" in too_many["allowed"]
    long_notes = refused({"notes": "n" * 10_001})
    assert long_notes["loc"] == ["body", "notes"] and "10000" in long_notes["msg"]
    assert "at most 10000 characters" in long_notes["allowed"]
    assert refused({"tags": [""]})["loc"] == ["body", "tags", 0]
    blank = refused({"tags": ["   "]})
    assert blank["loc"] == ["body", "tags", 0] and "other than spaces" in blank["msg"]
    assert refused({"tags": "one"})["loc"][:2] == ["body", "tags"]
    assert refused({"notes": 5})["loc"] == ["body", "notes"]  # strict: no number for text
    assert refused({"owner": "bob"})["loc"] == ["body", "owner"]  # only tags and notes
    # the limits themselves are accepted
    ok = client.patch(url, json={"tags": ["t" * 64] * 1 + [f"t{i}" for i in range(31)]})
    assert ok.status_code == 200 and len(ok.json()["tags"]) == 32
    assert client.patch(url, json={"notes": "n" * 10_000}).status_code == 200
    # nothing changed by the refusals
    assert client.get(url).json()["owner"] == "alice"


def test_unknown_runs_are_404_and_bad_ids_422(local: tuple[Lab, TestClient]) -> None:
    _lab, client = local
    r = client.patch(f"/api/runs/run_{'f' * 32}", json={"notes": "x"})
    assert r.status_code == 404 and "not found" in r.json()["detail"]
    assert client.patch("/api/runs/nonsense", json={"notes": "x"}).status_code == 422


def test_only_the_owner_or_an_admin_edits(
    shared: tuple[Lab, TestClient, dict[str, dict[str, str]]], local: tuple[Lab, TestClient]
) -> None:
    lab, client, keys = shared
    run = record(4, owner="alice")
    lab.catalog.upsert(run)
    url = f"/api/runs/{run.run_id}"
    assert client.patch(url, json={"notes": "anonymous"}).status_code == 401
    r = client.patch(url, json={"notes": "bob was here"}, headers=keys["bob"])
    assert r.status_code == 403 and "alice" in r.json()["detail"]
    r = client.patch(url, json={"notes": "mine", "tags": ["a"]}, headers=keys["alice"])
    assert r.status_code == 200
    seen = client.get(url, headers=keys["bob"]).json()  # everyone reads
    assert seen["notes"] == "mine" and seen["tags"] == ["a"]
    # with auth off the caller is the local admin, who may edit anyone's run
    local_lab, local_client = local
    local_lab.catalog.upsert(record(5, owner="alice"))
    r = local_client.patch(f"/api/runs/{record(5).run_id}", json={"notes": "by the admin"})
    assert r.status_code == 200 and r.json()["owner"] == "alice"


def test_a_re_recorded_run_keeps_its_notes(tmp_path: Path) -> None:
    catalog = RunCatalog(Database(tmp_path / "db.sqlite"))
    catalog.create_schema()
    run = record(6)
    catalog.upsert(run)
    catalog.annotate(run.run_id, notes="keep me")
    catalog.upsert(record(6, outcome="fell"))  # the job ran again after a crash
    again = catalog.get(run.run_id)
    assert again is not None and again.outcome == "fell" and again.notes == "keep me"
    assert catalog.annotate(f"run_{'e' * 32}", notes="x") is None
    with pytest.raises(ValueError, match="at most 32 tags"):
        catalog.annotate(run.run_id, tags=[str(i) for i in range(33)])
    with pytest.raises(ValueError, match="10000"):
        catalog.annotate(run.run_id, notes="n" * 10_001)


def test_an_older_database_gains_the_notes_column(tmp_path: Path) -> None:
    """A catalog made before notes (and checksums) existed: its rows open with
    empty notes, and can be annotated and searched."""
    path = tmp_path / "old.sqlite"
    old_columns = (
        "run_id TEXT PRIMARY KEY, job_id TEXT, sweep_id TEXT, owner TEXT NOT NULL, "
        "name TEXT NOT NULL, protocol TEXT NOT NULL, outcome TEXT NOT NULL, fall_time REAL, "
        "seed INTEGER NOT NULL, duration_s REAL NOT NULL, n_samples INTEGER NOT NULL, "
        "path TEXT NOT NULL, created_at REAL NOT NULL, declab_version TEXT NOT NULL, "
        "mujoco_version TEXT NOT NULL, spec TEXT NOT NULL, params TEXT NOT NULL, "
        "tags TEXT NOT NULL, metrics TEXT NOT NULL"
    )
    old = record(7)
    row = {k: v for k, v in old.as_row().items() if k not in {"checksum", "file_bytes", "notes"}}
    with sqlite3.connect(path) as conn:
        conn.execute(f"CREATE TABLE runs ({old_columns})")
        conn.execute(
            f"INSERT INTO runs ({', '.join(row)}) VALUES ({', '.join('?' for _ in row)})",
            list(row.values()),
        )
    conn.close()

    catalog = RunCatalog(Database(path))
    catalog.create_schema()
    catalog.create_schema()  # twice is harmless
    got = catalog.get(old.run_id)
    assert got is not None and got.notes == "" and got.tags == ["launch-tag"]
    updated = catalog.annotate(old.run_id, tags=["migrated"], notes="Found after the upgrade")
    assert updated is not None and updated.notes == "Found after the upgrade"
    _total, hits = catalog.search(RunQuery(text="after the UPGRADE"))
    assert [h.run_id for h in hits] == [old.run_id]
    _total, hits = catalog.search(RunQuery(tags=["migrated"]))
    assert [h.run_id for h in hits] == [old.run_id]
    with sqlite3.connect(path) as conn:
        stored = conn.execute("SELECT tags, notes FROM runs").fetchone()
    conn.close()
    assert json.loads(stored[0]) == ["migrated"] and stored[1] == "Found after the upgrade"
