"""chromium: the Results view plots a run from its binary preview
(``GET /api/runs/{id}/preview``, float32) in one request, decodes it to the
same values as the JSON form, and falls back to ``/traces`` where a server has
no preview (an older server: the route answers 404)."""

from __future__ import annotations

import contextlib
import json
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
from playwright.sync_api import Browser, Page
from playwright.sync_api import Error as PlaywrightError

from serverproc import runs_done

pytestmark = pytest.mark.timeout(180)

SPEC: dict[str, Any] = {
    "name": "preview-e2e",
    "duration_s": 3.0,
    "tags": ["preview-e2e"],
    "stimuli": [{"protocol": "support_tilt_sine", "amplitude_deg": 2, "frequency_hz": 0.5}],
}


@pytest.fixture(scope="module")
def run_id(lab: Any) -> str:
    with lab.api() as api:
        (run,) = runs_done(api, [SPEC], 120, lab.log)
    return run


@dataclass
class Tab:
    """A browser page with the URLs it requested and the script errors it raised."""

    page: Page
    requests: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)


@pytest.fixture()
def tab(browser: Browser) -> Iterator[Tab]:
    context = browser.new_context(viewport={"width": 1440, "height": 1000})
    tab = Tab(context.new_page())
    tab.page.set_default_timeout(60_000)
    tab.page.on("request", lambda r: tab.requests.append(r.url))
    tab.page.on("pageerror", lambda e: tab.errors.append(str(e)))
    yield tab
    context.close()


def _open(page: Page, lab: Any, run_id: str) -> None:
    page.goto(f"{lab.url}/runs/{run_id}")
    page.wait_for_function(
        "() => document.querySelectorAll('#trace-cards .plot canvas').length >= 3"
    )


def test_results_are_drawn_from_the_binary_preview(tab: Tab, lab: Any, run_id: str) -> None:
    page = tab.page
    _open(page, lab, run_id)
    assert page.locator("#trace-cards").get_attribute("data-source") == "preview"
    urls = tab.requests
    assert sum(f"/api/runs/{run_id}/preview" in u for u in urls) == 1
    assert not any(f"/api/runs/{run_id}/traces" in u for u in urls), urls
    note = page.locator("#trace-source").inner_text()
    # 3 s at 1 kHz: every 2nd sample kept
    assert "one sample in 2" in note and "(1500 of 3000)" in note
    samples = page.locator("#trace-cards .plot").first.get_attribute("data-samples")
    assert samples == "1500"
    assert tab.errors == []


def test_the_decoded_preview_matches_its_json_form(tab: Tab, lab: Any, run_id: str) -> None:
    page = tab.page
    _open(page, lab, run_id)
    result = page.evaluate(
        """async (runId) => {
        const { loadPreview } = await import('/js/results.js');
        const bin = await loadPreview(runId);
        const json = await (await fetch(`/api/runs/${runId}/preview?format=json`)).json();
        let worst = 0, count = 0;
        for (const c of json.columns) {
          json.data[c].forEach((v, i) => {
            const w = bin.data[c][i];
            const tol = 1e-6 * Math.max(1, Math.abs(v));
            const same = v === null ? Number.isNaN(w) : Math.abs(w - v) <= tol;
            if (!same) worst++;
            count++;
          });
        }
        return { worst, count, columns: bin.columns.length, jsonColumns: json.columns.length,
                 rows: bin.data.time.length, every: bin.every, n: bin.n_samples };
    }""",
        run_id,
    )
    assert result["columns"] == result["jsonColumns"] > 20
    assert result["rows"] == 1500 and result["every"] == 2 and result["n"] == 3000
    assert result["count"] > 20 * 1500 and result["worst"] == 0, result


def test_without_a_preview_the_traces_are_read_instead(tab: Tab, lab: Any, run_id: str) -> None:
    page = tab.page
    page.route("**/preview*", lambda route: route.fulfill(status=404, body='{"detail":"no"}'))
    _open(page, lab, run_id)
    assert page.locator("#trace-cards").get_attribute("data-source") == "traces"
    urls = tab.requests
    assert any(f"/api/runs/{run_id}/traces" in u for u in urls)
    assert page.locator("#trace-cards .plot").first.get_attribute("data-samples") == "3000"
    assert "up to 15000" in page.locator("#trace-source").inner_text()
    assert tab.errors == []


def test_a_run_being_stored_is_plotted_from_its_preview_first(
    tab: Tab, lab: Any, run_id: str
) -> None:
    """While the catalog has no record of the run (its file is being written:
    ``GET /api/runs/{id}`` answers 404, here held by the test), the Results view
    already draws every plot from the preview the worker published; the header
    and the metrics follow once the record answers."""
    page = tab.page
    held = {"on": True}

    def record(route: Any) -> None:
        if held["on"]:
            route.fulfill(status=404, content_type="application/json", body='{"detail":"no"}')
        else:
            route.continue_()

    page.route(f"**/api/runs/{run_id}", record)
    _open(page, lab, run_id)
    assert page.locator(".run-header[data-storing]").count() == 1
    assert run_id in page.locator(".run-header code").inner_text()
    assert page.locator("#trace-cards").get_attribute("data-source") == "preview"
    assert page.locator("#metrics-title").count() == 0
    held["on"] = False
    page.wait_for_selector("#metrics-title")
    assert page.locator(".run-header[data-storing]").count() == 0
    assert "preview-e2e" in page.locator("#run-title").inner_text()
    assert sum(f"/api/runs/{run_id}/preview" in u for u in tab.requests) == 1
    assert tab.errors == []


# ------------------------------------------------- a run launched from the page
SHORT = 'input[type=number][data-path="duration_s"]'
PLOTTED = """() => {
  const plots = [...document.querySelectorAll('#trace-cards .plot')];
  const drawn = (p) => p.dataset.points || p.querySelector('.platform-still');
  return plots.length >= 3 && plots.every(drawn);
}"""
KEEP_CANVASES_JS = (
    "() => { window.__canvases = [...document.querySelectorAll('#trace-cards canvas')]; }"
)


def _quiet(handler: Callable[[Any], None]) -> Callable[[Any], None]:
    """``handler`` for a route that may still be answering as its page closes."""

    def run(route: Any) -> None:
        with contextlib.suppress(PlaywrightError):  # the page is gone: nobody waits
            handler(route)

    return run


@dataclass
class HeldJob:
    """Routes that show the page a launched job as simulated but not ended: its
    event stream says ``running``, progress 1 (sent once the real job is done, so
    its preview is there), the queue's polls say the same, and the run's record
    answers 404, as while the worker stores the run file. ``release()`` lets the
    real answers through, or (``fail``) ends the job as failed instead."""

    lab: Any
    held: bool = True
    fail: str = ""
    jobs: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)

    def install(self, page: Page) -> None:
        page.route(re.compile(r"/api/runs$"), _quiet(self._post))
        page.route(re.compile(r"/api/jobs/[^/?]+/events"), _quiet(self._events))
        page.route(re.compile(r"/api/jobs\?"), _quiet(self._poll))
        page.route(re.compile(r"/api/runs/run_[^/?]+$"), _quiet(self._record))
        page.on("request", lambda r: self.requests.append(r.url))

    def _post(self, route: Any) -> None:
        response = route.fetch()
        if route.request.method == "POST" and response.ok:
            self.jobs.append(response.json()["job_id"])
        route.fulfill(response=response)

    def _job(self, job_id: str) -> dict[str, Any]:
        with self.lab.api() as api:
            deadline = time.monotonic() + 120
            while (job := api.get(f"/api/jobs/{job_id}").json())["state"] != "done":
                assert time.monotonic() < deadline, "the job did not end"
                time.sleep(0.1)
        return dict(job)

    def _shown(self, job: dict[str, Any]) -> dict[str, Any]:
        # Only a job that is really done (its preview published) is shown as
        # simulated: before that the page sees its real state and progress.
        if job["job_id"] not in self.jobs or job["state"] != "done":
            return job
        if self.held:
            return {**job, "state": "running", "progress": 1.0, "outcome": None}
        if self.fail:
            return {**job, "state": "failed", "error": self.fail, "outcome": None}
        return job

    def _events(self, route: Any) -> None:
        job_id = route.request.url.split("/api/jobs/")[1].split("/")[0]
        if job_id not in self.jobs or not self.held:
            route.continue_()
            return
        body = f"event: progress\ndata: {json.dumps(self._shown(self._job(job_id)))}\n\n"
        route.fulfill(status=200, content_type="text/event-stream", body=body)

    def _poll(self, route: Any) -> None:
        response = route.fetch()
        page = response.json()
        page["items"] = [self._shown(j) for j in page.get("items", [])]
        route.fulfill(status=response.status, json=page)

    def _record(self, route: Any) -> None:
        if self.held or self.fail:
            route.fulfill(status=404, content_type="application/json", body='{"detail":"no"}')
        else:
            route.continue_()

    def release(self, fail: str = "") -> None:
        self.fail = fail
        self.held = False


def _launch(page: Page, lab: Any, hold: HeldJob) -> str:
    """Open the dashboard, launch a 2 s run of the default experiment; its run id
    once every trace card is drawn."""
    hold.install(page)
    page.goto(lab.url + "/")
    page.wait_for_selector("body[data-ready='1']")
    page.locator(SHORT).fill("2")
    page.click("#launch")
    page.wait_for_function(PLOTTED, timeout=120_000)
    return str(page.locator(".run-header code").inner_text())


def test_a_launched_run_is_plotted_from_its_preview_before_its_job_ends(tab: Tab, lab: Any) -> None:
    """Once the job's stream says progress 1, the Results view draws every plot
    from the published preview while the job is still running (the record
    404s); the header, metrics and Bode plot follow the job's end, and the plots
    drawn first stay (the same canvases: nothing is drawn again or rebuilt)."""
    page = tab.page
    hold = HeldJob(lab)
    run_id = _launch(page, lab, hold)
    job = hold.jobs[0]
    assert page.locator(f'#queue li.job[data-job="{job}"]').get_attribute("data-state") == "running"
    assert page.locator(".run-header[data-storing]").count() == 1
    assert page.locator("#trace-cards").get_attribute("data-source") == "preview"
    assert page.locator("#metrics-title").count() == 0
    preview = f"/api/runs/{run_id}/preview"
    assert sum(preview in u for u in hold.requests) == 1
    page.evaluate(KEEP_CANVASES_JS)

    hold.release()
    page.wait_for_selector("#metrics-title", timeout=60_000)
    assert page.locator(".run-header[data-storing]").count() == 0
    # the record may answer the view's own wait before the queue's next poll says done
    page.wait_for_selector(f'#queue li.job[data-job="{job}"][data-state="done"]')
    assert page.locator("#run-title .badge").inner_text() in ("completed", "fell", "unstable")
    same = page.evaluate(
        """() => { const now = [...document.querySelectorAll('#trace-cards canvas')];
                   return now.length === window.__canvases.length
                          && now.every((c, i) => c === window.__canvases[i] && c.isConnected); }"""
    )
    assert same, "the plots drawn from the preview were rebuilt when the record came"
    assert sum(preview in u for u in hold.requests) == 1
    assert not any(f"/api/runs/{run_id}/traces" in u for u in hold.requests)
    page.locator("#bode .note, #bode canvas").first.wait_for()
    assert tab.errors == []


def test_a_job_that_fails_after_its_preview_shows_as_failed(tab: Tab, lab: Any) -> None:
    """A job that ends failed after its preview was plotted (its run file was
    not stored): the Results view says so instead of waiting for a record."""
    page = tab.page
    hold = HeldJob(lab)
    run_id = _launch(page, lab, hold)
    assert page.locator(".run-header[data-storing]").count() == 1
    hold.release(fail="storing the run failed: no space left on device (test)")
    header = page.locator(".run-header[data-not-stored]")
    header.wait_for(timeout=60_000)
    text = header.inner_text()
    assert "not stored" in text and "job failed" in text and "no space left" in text
    assert run_id in text
    assert page.locator("#metrics-title").count() == 0
    assert page.locator("#trace-cards .plot canvas").count() >= 3  # what was simulated stays
    assert tab.errors == []


# ------------------------------------------------------------- reused plots
OPEN_JS = """(runId) => new Promise((resolve) => {
  const done = () => {
    const code = document.querySelector('.run-header code');
    const plots = [...document.querySelectorAll('#trace-cards .plot')];
    return code && code.textContent === runId && plots.length
      && plots.every((p) => p.dataset.points || p.querySelector('.platform-still'));
  };
  const observer = new MutationObserver(() => {
    if (done()) { observer.disconnect(); requestAnimationFrame(() => resolve(true)); }
  });
  observer.observe(document.body, { subtree: true, childList: true, attributes: true });
  history.pushState({}, '', `/runs/${runId}`);
  dispatchEvent(new PopStateEvent('popstate'));
})"""

PIXELS_JS = """() => [...document.querySelectorAll('#trace-cards .plot')].map((p) => {
  const c = p.querySelector('canvas');
  return { group: p.dataset.group, points: p.dataset.points, png: c ? c.toDataURL() : null };
})"""


@pytest.fixture(scope="module")
def other_run_id(lab: Any) -> str:
    """A run of the same layout as ``run_id`` (same columns), other values."""
    spec = {**SPEC, "stimuli": [{**SPEC["stimuli"][0], "amplitude_deg": 3.5}]}
    with lab.api() as api:
        (run,) = runs_done(api, [spec], 120, lab.log)
    return run


def test_a_run_of_the_same_layout_reuses_the_plots_and_draws_the_same_pixels(
    tab: Tab, browser: Browser, lab: Any, run_id: str, other_run_id: str
) -> None:
    """Opening a run after one of the same layout shows its arrays in the same
    charts (the canvases are reused, not rebuilt) and draws exactly what a page
    that opens it afresh draws."""
    page = tab.page
    _open(page, lab, run_id)
    page.wait_for_selector("#metrics-title")
    first = page.evaluate(PIXELS_JS)
    page.evaluate(KEEP_CANVASES_JS)
    page.evaluate(OPEN_JS, other_run_id)
    page.wait_for_selector("#metrics-title")
    reused = page.evaluate(
        """() => [...document.querySelectorAll('#trace-cards canvas')]
                 .filter((c) => window.__canvases.includes(c)).length"""
    )
    assert reused == len(page.evaluate("() => window.__canvases")) > 0
    again = page.evaluate(PIXELS_JS)

    context = browser.new_context(viewport={"width": 1440, "height": 1000})
    try:
        fresh_page = context.new_page()
        fresh_page.set_default_timeout(60_000)
        _open(fresh_page, lab, other_run_id)
        fresh_page.wait_for_selector("#metrics-title")
        fresh = fresh_page.evaluate(PIXELS_JS)
    finally:
        context.close()
    assert [p["group"] for p in again] == [p["group"] for p in fresh]
    for a, b, old in zip(again, fresh, first, strict=True):
        assert a["points"] == b["points"], a["group"]
        assert a["png"] == b["png"], f"{a['group']}: the reused plot differs from a fresh one"
        if old["png"] is not None:
            assert a["png"] != old["png"], f"{a['group']}: still the first run's picture"
    assert tab.errors == []


def test_a_job_that_ends_while_the_record_is_asked_for_is_asked_again_at_once(
    tab: Tab, lab: Any
) -> None:
    """``awaitRecord``: the queue's notice that the job ended done arrives
    while a request for the record is out (its 404 answered before the
    catalog row): the record is asked for again at once. The pause's early
    end came before the pause, so pausing would wait its whole length."""
    page = tab.page
    page.goto(lab.url)
    page.wait_for_selector("#launch")
    run_id = "run_" + "e" * 32  # a run the page itself never asks for
    answered: list[int] = []

    def record(route: Any) -> None:
        answered.append(404 if not answered else 200)
        if answered[-1] == 404:
            route.fulfill(status=404, json={"detail": "not in the catalog yet"})
        else:
            route.fulfill(status=200, json={"run_id": run_id})

    page.route(f"**/api/runs/{run_id}", record)
    result = page.evaluate(
        """async (runId) => {
          const { awaitRecord } = await import("/js/run_preview.js");
          let looks = 0;
          const pauses = [];
          // the job is seen done after the first request was sent, before its 404
          const done = () => ++looks > 1;
          const record = await awaitRecord(runId, () => true, {
            pause: async (ms) => { pauses.push(ms); },
            failed: () => "",
            done,
          });
          return { id: record.run_id, pauses };
        }""",
        run_id,
    )
    assert answered == [404, 200]
    assert result == {"id": run_id, "pauses": []}
    # A job not seen ending pauses between the looks, as before.
    answered.clear()
    paused = page.evaluate(
        """async (runId) => {
          const { awaitRecord } = await import("/js/run_preview.js");
          const pauses = [];
          await awaitRecord(runId, () => true, {
            pause: async (ms) => { pauses.push(ms); },
            failed: () => "",
          });
          return pauses;
        }""",
        run_id,
    )
    assert answered == [404, 200] and paused == [50]
