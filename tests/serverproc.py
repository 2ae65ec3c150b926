"""Running ``python -m declab.server`` as a child process, for the server and
UI tests: free ports, the child's environment, waiting until it answers,
stopping it. (``tests/`` is on ``sys.path``: pytest puts the root conftest's
folder there.)"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import httpx

__all__ = ["child_env", "free_port", "launch", "runs_done", "stop", "tail", "wait_for_jobs"]

#: The states a job ends in (``GET /api/jobs/{id}``).
ENDED = frozenset({"done", "failed", "cancelled"})


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nobody listens on (now)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def child_env(**extra: str) -> dict[str, str]:
    """The environment for a child Python that must import this ``declab``
    (first on ``PYTHONPATH``), without the parent's DECLAB_* settings."""
    import declab

    env = {k: v for k, v in os.environ.items() if not k.startswith("DECLAB_")}
    parent = str(Path(declab.__file__).resolve().parents[1])
    parts = [parent, *filter(None, env.get("PYTHONPATH", "").split(os.pathsep))]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(parts))
    env.update(extra)
    return env


def tail(log_path: Path, chars: int) -> str:
    """The last ``chars`` characters of a child's log (for failure messages)."""
    return log_path.read_text(errors="replace")[-chars:]


def launch(
    args: Sequence[str],
    log_path: Path,
    ready: Sequence[str],
    timeout_s: float,
    log: Callable[[], str],
    poll_s: float = 0.1,
) -> subprocess.Popen[bytes]:
    """Start ``python -m declab.server *args`` (output appended to
    ``log_path``) and wait until every URL in ``ready`` answers 200.

    Raises:
        RuntimeError: The server exited, or did not answer within
            ``timeout_s`` (the message carries ``log()``).
    """
    with log_path.open("ab") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "declab.server", *args],
            env=child_env(),
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited early:\n{log()}")
        try:
            if all(httpx.get(url, timeout=1.0).status_code == 200 for url in ready):
                return proc
        except httpx.HTTPError:
            pass
        time.sleep(poll_s)
    stop(proc)
    raise RuntimeError(f"server did not start in {timeout_s} s:\n{log()}")


def stop(proc: subprocess.Popen[bytes] | None) -> None:
    """Terminate ``proc`` if it still runs (kill it after 15 s)."""
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


def wait_for_jobs(
    client: httpx.Client, job_ids: list[str], timeout_s: float = 120.0
) -> dict[str, dict[str, Any]]:
    """Poll until every job has ended (done, failed or cancelled); returns the
    final job documents, ``{job_id: job}``."""
    deadline = time.monotonic() + timeout_s
    final: dict[str, dict[str, Any]] = {}
    while time.monotonic() < deadline:
        for job_id in job_ids:
            if job_id in final:
                continue
            job = client.get(f"/api/jobs/{job_id}").json()
            if job["state"] in ENDED:
                final[job_id] = job
        if len(final) == len(job_ids):
            return final
        time.sleep(0.2)
    pending = [j for j in job_ids if j not in final]
    raise AssertionError(f"{len(pending)} jobs did not end in {timeout_s} s: {pending[:5]}")


def runs_done(
    client: httpx.Client,
    specs: Sequence[dict[str, Any]],
    timeout_s: float = 180.0,
    log: Callable[[], str] | None = None,
) -> list[str]:
    """Submit each spec (``POST /api/runs``), wait until every job is done and
    return the run ids in the specs' order. A refused spec or a job that failed
    or was cancelled fails at once, with its error and the server's log tail."""
    created = []
    for spec in specs:
        r = client.post("/api/runs", json=spec)
        assert r.status_code == 202, r.text
        created.append(r.json())
    jobs = wait_for_jobs(client, [c["job_id"] for c in created], timeout_s)
    for job in jobs.values():
        assert job["state"] == "done", (job, log() if log else "")
    return [str(c["run_id"]) for c in created]
