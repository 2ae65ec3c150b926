"""``declab.client`` shows a server that is still preparing its controller
(``/api/health`` ``ready: false``, ``preparing: ...``) while a job waits to start,
and stops saying so once the server is ready. Mock transport, no server."""

from __future__ import annotations

import io
import types
from typing import Any

import httpx
import pytest

from declab.client import Lab
from declab.client import handles as handles_module
from declab.client.handles import Status, server_preparing

PREPARING = "preparing the controller..."


@pytest.fixture(autouse=True)
def _fake_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    """The wait's pauses advance a fake clock instead of sleeping."""
    now = [0.0]

    def sleep(seconds: float) -> None:
        now[0] += seconds

    monkeypatch.setattr(
        handles_module, "time", types.SimpleNamespace(monotonic=lambda: now[0], sleep=sleep)
    )


class FakeServer:
    """Not ready for the first ``preparing_polls`` health answers, then the job runs."""

    def __init__(self, preparing_polls: int, health: dict[str, Any] | None = None) -> None:
        self.preparing_polls = preparing_polls
        self.health_answer = health
        self.health_calls = 0
        self.job_polls = 0

    def __call__(self, request: httpx.Request) -> httpx.Response:
        path = request.url.path
        if path == "/api/runs" and request.method == "POST":
            return httpx.Response(201, json={"job_id": "job_1", "run_id": "run_" + "a" * 32})
        if path == "/api/health":
            self.health_calls += 1
            if self.health_answer is not None:
                return httpx.Response(200, json=self.health_answer)
            ready = self.health_calls > self.preparing_polls
            said = None if ready else PREPARING
            return httpx.Response(200, json={"status": "ok", "ready": ready, "preparing": said})
        if path == "/api/jobs/job_1":
            self.job_polls += 1
            ready = self.health_calls > self.preparing_polls
            state = "done" if ready and self.job_polls > 3 else "queued"
            return httpx.Response(
                200,
                json={"job_id": "job_1", "state": state, "progress": 0.0, "outcome": "completed"},
            )
        return httpx.Response(404, json={"detail": f"not found: {path}"})


def _wait(server: FakeServer) -> list[Status]:
    seen: list[Status] = []
    with Lab("http://lab.test", api_key="", transport=httpx.MockTransport(server)) as lab:
        handle = lab.run({"duration_s": 1.0}, wait=False)
        handle.wait(progress=seen.append)
    return seen


def test_a_waiting_job_says_the_server_is_preparing_until_it_is_ready() -> None:
    server = FakeServer(preparing_polls=3)
    seen = _wait(server)
    texts = [s.describe() for s in seen]
    assert texts[0] == f"queued (server: {PREPARING})"
    assert sum(s.preparing == PREPARING for s in seen) >= 3
    # once ready, the line says only what the job does, and the end is plain
    first_ready = next(i for i, s in enumerate(seen) if s.preparing is None)
    assert all(s.preparing is None for s in seen[first_ready:])
    assert texts[-1] == "completed" and seen[-1].ended
    # health is asked at most once a second of waiting, not on every poll
    assert server.health_calls < server.job_polls


def test_the_progress_bar_prints_the_preparing_status() -> None:
    out = io.StringIO()
    bar = handles_module.ProgressPrinter("paper_fig3_tilt", stream=out)
    bar.update(0.0, Status("queued", 0.0, 0, 1, preparing=PREPARING).describe())
    bar.close()
    assert out.getvalue().rstrip().endswith(f"0%  queued (server: {PREPARING})")


def test_a_ready_or_older_server_adds_nothing() -> None:
    assert server_preparing({"status": "ok"}) is None  # a server without the field
    assert server_preparing({"ready": True, "preparing": None}) is None
    assert server_preparing({"ready": False}) == PREPARING
    assert server_preparing({"ready": False, "preparing": "warming 2 workers"}) == (
        "warming 2 workers"
    )
    seen = _wait(FakeServer(preparing_polls=0, health={"status": "ok"}))
    assert all(s.preparing is None for s in seen)


def test_an_ended_status_never_says_preparing() -> None:
    status = Status("done", 1.0, 1, 1, outcome="fell", preparing=PREPARING)
    assert status.describe() == "fell"
