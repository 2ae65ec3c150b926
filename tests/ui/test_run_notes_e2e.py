"""End to end in chromium: a run's tags and notes edited after launch, in the
run table and in the run view; after a reload the text search finds the note.

One short run (0.5 s) on the session's lab server.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from serverproc import runs_done

pytestmark = pytest.mark.timeout(300)

A11Y_JS = (Path(__file__).parent / "a11y.js").read_text()
SPEC = {
    "name": "notes-e2e",
    "duration_s": 0.5,
    "seed": 3,
    "stimuli": [{"protocol": "support_tilt_sine", "amplitude_deg": 1.0, "frequency_hz": 0.5}],
    "tags": ["launched"],
}


@pytest.fixture(scope="module")
def run_ids(lab: Any) -> list[str]:
    """Two stored runs: the one edited, and one the search must leave out."""
    with lab.api() as api:
        return runs_done(api, [{**SPEC, "seed": s} for s in (3, 4)], 180, lab.log)


@pytest.fixture
def page(browser: Any) -> Iterator[Any]:
    ctx = browser.new_context(viewport={"width": 1440, "height": 900})
    page = ctx.new_page()
    page.set_default_timeout(60_000)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    yield page
    ctx.close()
    assert errors == []


def _ready(page: Any, url: str) -> None:
    page.goto(url)
    page.wait_for_selector("body[data-ready='1']")


def test_notes_are_edited_in_the_table_and_found_after_a_reload(
    page: Any, lab: Any, run_ids: list[str], artifacts: Path
) -> None:
    edited, other = run_ids
    _ready(page, lab.url + "/runs?tag=launched")
    row = page.locator(f'tr[data-run="{edited}"]')
    row.wait_for()
    page.locator(f'tr[data-run="{other}"]').wait_for()
    row.get_by_role("button", name="Edit tags and notes").click()
    form = page.locator(f'form.annotations-form[data-run="{edited}"]')
    form.wait_for()
    assert page.evaluate("() => document.activeElement.name") == "tags"

    # too long a tag: refused in the form, naming the field and the limit
    form.get_by_label("Tags").fill("launched, " + "x" * 65)
    form.get_by_role("button", name="Save").click()
    alert = form.get_by_role("alert")
    alert.wait_for()
    assert "Tags" in alert.inner_text() and "1 to 64 characters" in alert.inner_text()
    problems: list[str] = page.evaluate(A11Y_JS)
    assert problems == []

    form.get_by_label("Tags").fill("launched, reviewed")
    form.get_by_label("Notes").fill("Wobbly ankle at 0.5 Hz: compare with the eyes-open run.")
    page.screenshot(path=str(artifacts / "notes-1440-01-editor.png"))
    form.get_by_role("button", name="Save").click()
    form.wait_for(state="detached")
    assert "Wobbly ankle" in row.locator("td.notes-cell").inner_text()
    assert "reviewed" in row.inner_text()
    assert page.evaluate("() => document.activeElement.dataset.edit") == edited

    # stored: a reload shows it, and the text search finds the run by its note
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.locator(f'tr[data-run="{edited}"] td.notes-cell', has_text="Wobbly ankle").wait_for()
    page.get_by_label("Text").fill("wobbly ANKLE")
    page.get_by_role("button", name="Search", exact=True).click()
    page.wait_for_url("**/runs?q=wobbly+ANKLE*")
    page.wait_for_function(
        f"""() => document.querySelectorAll('#runs-table tbody tr[data-run]').length === 1
              && document.querySelector('tr[data-run="{edited}"]')"""
    )
    assert page.locator("#runs-status").inner_text().startswith("1 runs")
    # ...and by the tag added after launch
    page.get_by_label("Text").fill("")
    page.get_by_label("Tags", exact=True).fill("reviewed")
    page.get_by_role("button", name="Search", exact=True).click()
    page.wait_for_function(
        "() => document.querySelectorAll('#runs-table tbody tr[data-run]').length === 1"
    )
    assert page.locator(f'tr[data-run="{edited}"]').count() == 1
    page.screenshot(path=str(artifacts / "notes-1440-02-found.png"))


def test_notes_are_edited_in_the_run_view(
    page: Any, lab: Any, run_ids: list[str], artifacts: Path
) -> None:
    _edited, other = run_ids
    _ready(page, f"{lab.url}/runs/{other}")
    panel = page.locator("#run-annotations")
    panel.get_by_role("button", name="Edit tags and notes").click()
    panel.get_by_label("Notes", exact=True).fill("Second look: steady.")
    panel.get_by_role("button", name="Save").click()
    page.locator("#run-notes", has_text="Second look: steady.").wait_for()
    with lab.api() as api:
        stored = api.get(f"/api/runs/{other}").json()
    assert stored["notes"] == "Second look: steady." and stored["tags"] == ["launched"]
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.locator("#run-notes", has_text="Second look: steady.").wait_for()
    page.screenshot(path=str(artifacts / "notes-1440-03-run-view.png"))
