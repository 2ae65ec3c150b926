"""The persistent job queue: priorities, cancellation, recovery, attempt fencing."""

from __future__ import annotations

from pathlib import Path

import pytest

from declab.server.jobs import (
    PRIORITY_INTERACTIVE,
    PRIORITY_SWEEP,
    JobQueue,
    new_sweep_id,
    run_id_for_job,
)
from declab.store import Database

from .conftest import short_spec


@pytest.fixture
def queue(tmp_path: Path) -> JobQueue:
    q = JobQueue(Database(tmp_path / "db.sqlite"), max_attempts=2)
    q.create_schema()
    return q


def test_interactive_runs_overtake_queued_sweep_points(queue: JobQueue) -> None:
    sweep = queue.submit(
        [short_spec(seed=i) for i in range(5)],
        owner="a",
        kind="sweep_point",
        priority=PRIORITY_SWEEP,
        sweep_id=new_sweep_id(),
    )
    (single,) = queue.submit([short_spec()], owner="b", priority=PRIORITY_INTERACTIVE)
    claimed = [queue.claim() for _ in range(6)]
    assert [j.job_id for j in claimed if j] == [single, *sweep]
    assert queue.claim() is None


def test_run_id_is_fixed_per_job(queue: JobQueue) -> None:
    (job_id,) = queue.submit([short_spec()], owner="a")
    job = queue.get(job_id)
    assert job is not None and job.run_id == run_id_for_job(job_id)


def test_cancel_queued_ends_at_once_running_is_flagged(queue: JobQueue) -> None:
    a, b = queue.submit([short_spec(), short_spec()], owner="a")
    claimed = queue.claim()
    assert claimed is not None and claimed.job_id == a
    running = queue.request_cancel(a)
    queued = queue.request_cancel(b)
    assert running is not None and running.state == "running" and running.cancel_requested
    assert queued is not None and queued.state == "cancelled"
    assert queue.claim() is None


def test_recover_requeues_running_jobs_and_fences_stale_attempts(queue: JobQueue) -> None:
    (job_id,) = queue.submit([short_spec()], owner="a")
    first = queue.claim()
    assert first is not None and first.attempt == 1
    assert queue.recover() == 1  # the server was killed; the job runs again
    second = queue.claim()
    assert second is not None and second.attempt == 2
    with queue.db.transaction() as conn:  # the stale first attempt reports late
        assert not queue.finish(conn, job_id, 1, "done")
    with queue.db.transaction() as conn:
        assert queue.finish(conn, job_id, 2, "done")
    with queue.db.transaction() as conn:  # and no job ends twice
        assert not queue.finish(conn, job_id, 2, "failed")
    job = queue.get(job_id)
    assert job is not None and job.state == "done" and job.progress == 1.0


def test_jobs_that_keep_dying_fail_after_max_attempts(queue: JobQueue) -> None:
    (job_id,) = queue.submit([short_spec()], owner="a")
    job = queue.claim()
    assert job is not None
    assert queue.release(job_id, job.attempt, "worker died") == "queued"
    job = queue.claim()
    assert job is not None
    assert queue.release(job_id, job.attempt, "worker died") == "failed"
    final = queue.get(job_id)
    assert final is not None and final.error is not None and "worker died" in final.error


def test_counts(queue: JobQueue) -> None:
    queue.submit([short_spec(), short_spec()], owner="a")
    queue.claim()
    assert queue.counts() == {"queued": 1, "running": 1, "done": 0, "failed": 0, "cancelled": 0}


def test_restarts_and_bystanders_do_not_use_up_attempts(queue: JobQueue) -> None:
    """max_attempts is 2 here: three restarts and a pool broken by another job
    leave the job queued; only its own crashes count."""
    (job_id,) = queue.submit([short_spec()], owner="a")
    for _ in range(3):
        assert queue.claim() is not None
        assert queue.recover() == 1
    job = queue.claim()
    assert job is not None and job.attempt == 4
    assert queue.requeue(job_id, job.attempt)  # another job's worker broke the pool
    job = queue.claim()
    assert job is not None
    assert queue.release(job_id, job.attempt, "worker died") == "queued"  # its own crash: 1
    job = queue.claim()
    assert job is not None
    assert queue.release(job_id, job.attempt, "worker died") == "failed"  # 2 of 2


def test_a_requeue_waits_before_the_job_is_claimed_again(queue: JobQueue) -> None:
    (job_id,) = queue.submit([short_spec()], owner="a")
    job = queue.claim()
    assert job is not None
    assert queue.requeue(job_id, job.attempt, delay_s=60.0, error="the disk is full")
    assert queue.claim() is None  # not before a minute
    waiting = queue.get(job_id)
    assert waiting is not None and waiting.state == "queued" and waiting.error == "the disk is full"
