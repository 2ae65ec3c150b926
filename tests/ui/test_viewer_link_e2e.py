"""The dashboard's link to the 3D viewer (``frontend/js/viewer.js``,
``ViewerLink.seek``): one time in flight at most, the latest sent last.

A plot's cursor and the scrubber both seek; two posts out at once could be
answered out of order, leaving the viewer at the earlier time (seen once in
``test_dashboard_e2e``'s scrubber step on a loaded machine). Here the viewer's
state route is a stand-in whose first answer is held."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from playwright.sync_api import Browser, Page, Route

FAKE = "/ui/viewer-stand-in/state"


@pytest.fixture()
def page(browser: Browser) -> Iterator[Page]:
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    page.set_default_timeout(60_000)
    yield page
    context.close()


def test_a_seek_made_while_one_is_out_is_sent_after_its_answer_with_the_latest_time(
    page: Page, lab: Any
) -> None:
    page.goto(lab.url)
    page.wait_for_selector("#launch")
    held: list[Route] = []
    sent: list[float] = []

    def state(route: Route) -> None:
        body = route.request.post_data_json
        assert isinstance(body, dict), body
        sent.append(float(body["time"]))
        if len(sent) == 1:
            held.append(route)  # answered below, after the later seeks
        else:
            route.fulfill(json={"runs": [], "time": sent[-1], "duration": 2.0, "playing": False})

    page.route(f"**{FAKE}", state)
    page.evaluate(
        """async (base) => {
          const { ViewerLink } = await import("/js/viewer.js");
          window.link = new ViewerLink(() => {});
          window.link.base = base;
          window.link.seek(1.5);  // the cursor
        }""",
        FAKE,
    )
    for _ in range(3000):  # until the first post is out (the route saw it)
        if sent:
            break
        page.wait_for_timeout(20)
    page.evaluate("() => { window.link.seek(0.9); window.link.seek(0.5); }")  # the scrubber
    page.wait_for_timeout(400)  # five throttle periods: nothing more goes out meanwhile
    assert sent == [1.5]
    held[0].fulfill(json={"runs": [], "time": 1.5, "duration": 2.0, "playing": False})
    page.wait_for_function("() => window.link.state && window.link.state.time === 0.5")
    assert sent == [1.5, 0.5]
