"""End to end in a real browser: the dashboard and the 3D viewer against the real lab server.

One page walks through what a student does: open the dashboard, load the
paper's Fig. 3 preset, type a bad gain (the server's message appears next to
the field), fix it, change a gain, shorten the trial, run it, watch the queue
reach done, see the traces and the body in 3D, run a second variant, compare
the two and export the comparison as CSV. Screenshots go to
``test-artifacts/ui/``. Every request the page makes must stay on this
machine (the lab works offline).
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import httpx
import numpy as np
import pytest
from PIL import Image

from serverproc import runs_done

from .axecheck import axe_violations

pytestmark = pytest.mark.timeout(240)

DURATION_S = "2"
KP = 'input[type=number][data-path="controller.modules.ankle.kp_mgh"]'
HIP_GRAVITY_GAIN = 'input[type=number][data-path="controller.modules.hip.gravity.gain"]'


@pytest.fixture(scope="module")
def session(browser: Any, lab: Any, artifacts: Path) -> Iterator[dict[str, Any]]:
    """One page for the whole walk-through, and what the steps hand on."""
    context = browser.new_context(viewport={"width": 1680, "height": 1050}, accept_downloads=True)
    page = context.new_page()
    page.set_default_timeout(60_000)
    state: dict[str, Any] = {"page": page, "external": [], "errors": [], "runs": []}
    page.on("request", lambda r: _note_external(state, r.url))
    page.on("pageerror", lambda e: state["errors"].append(str(e)))
    yield state
    context.close()


def _note_external(state: dict[str, Any], url: str) -> None:
    host = urlparse(url).hostname
    if url.startswith(("data:", "blob:")) or host in ("127.0.0.1", "localhost"):
        return
    state["external"].append(url)


def _shot(page: Any, artifacts: Path, name: str) -> None:
    _dismiss_webgl_notice(page)
    page.screenshot(path=str(artifacts / name))


def _dismiss_webgl_notice(page: Any) -> None:
    """Headless chromium renders WebGL in software; viser says so in a toast. Close it."""
    frame = page.frame_locator("#viewer-frame")
    try:
        notice = frame.get_by_text("Software WebGL rendering detected")
        if notice.count():
            notice.locator(
                "xpath=ancestor::div[contains(@class,'mantine-Notification-root')]"
            ).locator("button").first.click(timeout=2_000)
    except Exception:  # best effort: only the screenshot is nicer without it
        pass


def _open_module(page: Any, joint: str) -> None:
    """Unfold a DEC module's section of the form, as a user clicks it open."""
    module = page.locator(f'details.module[data-path="controller.modules.{joint}"]')
    if module.get_attribute("open") is None:
        module.locator("> summary").click()


def _wait_job_done(page: Any, count: int) -> None:
    page.wait_for_function(
        "n => document.querySelectorAll('#queue li.job[data-state=\"done\"]').length >= n",
        arg=count,
        timeout=120_000,
    )


def test_dashboard_opens_and_loads_fig3(session: dict[str, Any], lab: Any, artifacts: Path) -> None:
    page = session["page"]
    page.goto(lab.url + "/")
    page.wait_for_selector("body[data-ready='1']")
    assert "DEC Lab" in page.title()
    assert page.locator(".welcome").is_visible()
    page.frame_locator("#viewer-frame").locator("canvas").first.wait_for()
    _shot(page, artifacts, "01-first-view.png")
    assert axe_violations(page) == []  # the form and the queue

    page.select_option("#preset", "paper_fig3_tilt")
    page.wait_for_function(
        "() => document.querySelector('input[data-path=\"name\"]').value === 'paper_fig3_tilt'"
    )
    assert "0.08 Hz" in page.locator("#preset-desc").inner_text()
    gain = page.locator('input[type=number][data-path="controller.modules.knee.acceleration.gain"]')
    assert gain.input_value() == "0.3"


def test_bad_input_is_refused_next_to_the_field(
    session: dict[str, Any], lab: Any, artifacts: Path
) -> None:
    page = session["page"]
    # The lab is shared with the UI modules before this one: count what they queued.
    with lab.api() as api:
        jobs_before = api.get("/api/jobs").json()["total"]
    page.locator(KP).fill("5000")  # 5000 % of m*g*h: kp_mgh = 50, the spec allows 20
    page.click("#launch")
    error = page.locator('.field[data-field="controller.modules.ankle.kp_mgh"] .field-error')
    error.wait_for(state="visible")
    # The form's own message (label, range in the units shown) stays: it is not
    # replaced by the server's terser one.
    assert "5000 is outside the allowed range, 0 to 2000 % of m·g·h" in error.inner_text()
    assert page.locator(KP).get_attribute("aria-invalid") == "true"
    assert page.locator("#launch-errors").is_visible()
    _shot(page, artifacts, "02-bad-input-refused.png")
    with lab.api() as api:
        assert api.get("/api/jobs").json()["total"] == jobs_before  # nothing was queued


def test_run_reaches_done_and_plots_traces(
    session: dict[str, Any], lab: Any, artifacts: Path
) -> None:
    page = session["page"]
    page.locator(KP).fill("90")
    assert not page.locator(
        '.field[data-field="controller.modules.ankle.kp_mgh"] .field-error'
    ).is_visible()
    _open_module(page, "hip")
    page.locator(HIP_GRAVITY_GAIN).fill("0.6")
    page.locator('input[type=number][data-path="duration_s"]').fill(DURATION_S)
    page.click("#launch")
    page.wait_for_selector("#queue li.job")
    _wait_job_done(page, 1)
    row = page.locator('#queue li.job[data-state="done"]').first
    assert row.locator("progress").get_attribute("value") == "100"

    page.wait_for_function(
        "() => document.querySelectorAll('#trace-cards .plot canvas').length >= 5"
    )
    # plotted from the preview; the header follows once the record is fetched
    page.locator("#run-title", has_text="paper_fig3_tilt").wait_for()
    run_id = page.locator(".run-header code").inner_text()
    session["runs"].append(run_id)
    with lab.api() as api:
        spec = api.get(f"/api/runs/{run_id}/spec").json()
    ankle, hip = spec["controller"]["modules"]["ankle"], spec["controller"]["modules"]["hip"]
    assert ankle["kp_mgh"] == pytest.approx(0.9)
    assert hip["gravity"]["gain"] == pytest.approx(0.6)
    assert spec["duration_s"] == pytest.approx(float(DURATION_S))
    assert page.locator("table.metrics tbody tr").count() > 5
    # A sine-tilt run has no frequency response: the Bode card says so.
    page.locator("#bode .note", has_text="no PRTS stimulus").wait_for()
    _shot(page, artifacts, "03-results.png")


def test_viewer_replays_the_run(session: dict[str, Any], lab: Any, artifacts: Path) -> None:
    page = session["page"]
    run_id = session["runs"][0]
    state = _viewer_state(lab, lambda s: s["runs"] == [run_id])
    with lab.api() as api:
        record = api.get(f"/api/runs/{run_id}").json()
    assert state["duration"] == pytest.approx(float(DURATION_S), abs=0.01), record

    # Hovering a plot moves the body: the viewer's time follows the cursor.
    plot = page.locator("#trace-cards .plot .u-over").first
    box = plot.bounding_box()
    plot.hover(position={"x": box["width"] * 0.75, "y": box["height"] / 2})
    state = _viewer_state(lab, lambda s: s["time"] > 0.5 * float(DURATION_S))
    # ... and the dashboard's scrubber moves the viewer too.
    page.locator("#viewer-time").fill("0.5")
    _viewer_state(lab, lambda s: abs(s["time"] - 0.5) < 1e-6)

    frame = page.locator("#viewer-frame")
    _dismiss_webgl_notice(page)
    path = artifacts / "04-viewer.png"
    frame.screenshot(path=str(path))
    assert _body_pixels(path) > 500, "the 3D view shows no body"


def test_compare_two_runs_and_export_csv(
    session: dict[str, Any], lab: Any, artifacts: Path
) -> None:
    page = session["page"]
    _open_module(page, "hip")
    page.locator(HIP_GRAVITY_GAIN).fill("1.0")
    page.click("#launch")
    _wait_job_done(page, 2)
    page.wait_for_function(
        "first => { const c = document.querySelector('.run-header code');"
        " return c && c.textContent !== first; }",
        arg=session["runs"][0],
    )
    session["runs"].append(page.locator(".run-header code").inner_text())

    page.click("#tab-btn-runs")
    page.wait_for_selector("#runs-table tbody tr")
    page.fill("#q-tag", "fig3")
    page.click("#run-search button[type=submit]")
    # This test's two runs (other tests of the session may have stored fig3 runs too).
    page.wait_for_function(
        "ids => ids.every(id => document.querySelector(`#runs-table tbody tr[data-run='${id}']`))",
        arg=session["runs"][:2],
    )
    for run_id in session["runs"][:2]:
        page.locator(f"#runs-table tbody tr[data-run='{run_id}'] input[type=checkbox]").check()
    assert page.locator("#compare-count").inner_text() == "2"
    page.click("#compare-selected")
    page.wait_for_selector("#compare-plots .plot canvas")
    # The differing parameter by its form label (the dotted path as its title),
    # the runs labelled by their values.
    diff = page.locator("#params-body table").inner_text()
    assert "hip gravity Gain" in diff and "0.6" in diff
    path = 'th[title="controller.modules.hip.gravity.gain"]'
    assert page.locator(f"#params-body {path}").count() == 1
    assert page.locator("#compare-plots .u-legend .u-series").count() == 3  # time + 2 runs
    page.locator("#sweep-plot canvas").wait_for()

    page.get_by_role("button", name="Show in 3D as ghosts").click()
    _viewer_state(lab, lambda s: len(s["runs"]) == 2)
    _shot(page, artifacts, "05-compare.png")

    with page.expect_download() as download:
        page.click("#export-csv")
    target = artifacts / "compare-export.csv"
    download.value.save_as(str(target))
    rows = list(csv.reader(io.StringIO(target.read_text())))
    header = rows[0]
    # Display units, with the unit in the header.
    assert header[0] == "time (s)" and len(header) == 3
    assert sum(1 for h in header if h.endswith(":com_angle (deg)")) == 2
    assert len(rows) > 100


def test_a_prts_run_shows_its_bode_plot_against_the_human_reference(
    session: dict[str, Any], lab: Any, artifacts: Path
) -> None:
    page = session["page"]
    spec = {
        "name": "prts-bode",
        "duration_s": 40.0,
        "tags": ["prts-bode"],
        "body": {"chain": "dip"},
        "stimuli": [{"protocol": "support_tilt_prts", "peak_to_peak_deg": 1.0, "cycles": 2}],
    }
    with lab.api() as api:
        runs_done(api, [spec], 120, lab.log)
    page.click("#tab-btn-runs")
    page.fill("#q-tag", "prts-bode")
    page.click("#run-search button[type=submit]")
    page.wait_for_function("() => document.querySelectorAll('#runs-table tbody tr').length === 1")
    page.locator("#runs-table tbody button", has_text="Open").click()
    page.locator("#bode .note", has_text="Human likeness").wait_for()
    legend = page.locator("#bode .u-legend").first.inner_text()
    assert "leg / support_tilt" in legend and "human leg" in legend  # simulated + reference
    page.locator("#bode .u-over").first.scroll_into_view_if_needed()
    _shot(page, artifacts, "06-bode.png")
    assert axe_violations(page) == []  # a run's results with its Bode plot


def test_long_traces_are_downsampled_for_display(session: dict[str, Any]) -> None:
    """60 s at 1 kHz, 6 signals: drawn at screen resolution, zoom resamples (its build
    time is a figure, not a test threshold)."""
    page = session["page"]
    result = page.evaluate(
        """async () => {
        const { TracePlot } = await import('/js/plots.js');
        const n = 60000, x = new Float64Array(n);
        const series = [];
        for (let i = 0; i < n; i++) x[i] = i / 1000;
        for (let s = 0; s < 6; s++) {
          const v = new Float64Array(n);
          for (let i = 0; i < n; i++) v[i] = Math.sin(x[i] * (s + 1)) + (i === 31337 ? 5 : 0);
          series.push({ label: 's' + s, unit: 'deg', color: '#333', values: v });
        }
        const div = document.createElement('div');
        div.style.width = '900px';
        document.body.append(div);
        const t0 = performance.now();
        const plot = new TracePlot(div, { title: 'long', x, series });
        const build = performance.now() - t0;
        const drawn = plot.drawnPoints;
        const peak = Math.max(...plot.u.data[1]);
        const t1 = performance.now();
        plot.u.setScale('x', { min: 30, max: 31 });
        await new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)));
        const zoom = performance.now() - t1;
        const zoomed = plot.u.data[0].filter(t => t >= 30 && t <= 31).length;
        plot.destroy(); div.remove();
        return { build, drawn, peak, zoom, zoomed };
    }"""
    )
    assert result["drawn"] < 12_000  # of 60 000 samples
    assert result["peak"] == pytest.approx(5.0, abs=1.0)  # a one-sample spike survives
    assert result["zoomed"] >= 900  # the zoomed second is drawn at full resolution


def test_everything_was_served_locally(session: dict[str, Any]) -> None:
    assert session["external"] == [], f"requests left this machine: {session['external'][:5]}"
    assert session["errors"] == [], f"page errors: {session['errors'][:5]}"


# ------------------------------------------------------------------ helpers
def _viewer_state(lab: Any, ok: Any, timeout_s: float = 20.0) -> dict[str, Any]:

    deadline = time.monotonic() + timeout_s
    state: dict[str, Any] = {}
    while time.monotonic() < deadline:
        state = httpx.get(lab.control_url + "/state", timeout=5).json()
        if ok(state):
            return state
        time.sleep(0.1)
    raise AssertionError(f"viewer state never matched: {state}")


def _body_pixels(path: Path) -> int:
    """Pixels in the links' colours (orange and blue capsules)."""
    rgb = np.asarray(Image.open(path).convert("RGB")).astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    orange = (r > 150) & (g > 70) & (g < 170) & (b < 120) & (r - b > 80)
    blue = (b > 150) & (r < 120) & (g > 90) & (g < 170)
    return int(np.count_nonzero(orange | blue))
