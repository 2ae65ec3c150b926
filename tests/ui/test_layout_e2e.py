"""chromium at 1440, 1024 and 390 px: a run's address opens on its result, no
view is wider than the window, plots follow the window's width, a skip link
leads to Run, and Compare overlays the runs' Bode plots with the human
reference (lesson 7).

Two short PRTS runs (one 8 s cycle, eyes closed and open) are the data.
Screenshots go to ``test-artifacts/ui/layout-<width>-<view>.png``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from serverproc import runs_done

pytestmark = pytest.mark.timeout(420)

#: Viewports: a laptop, a small laptop or tablet, a phone.
WIDTHS = [(1440, 900), (1024, 768), (390, 844)]
PRTS = {"protocol": "support_tilt_prts", "peak_to_peak_deg": 1.0, "state_duration_s": 0.1}
SPEC = {"duration_s": 8.0, "tags": ["layout-e2e"], "stimuli": [{**PRTS, "cycles": 1}]}
#: Wider than the window: the page's own width, or any element's right edge.
WIDER_THAN_WINDOW = """() => {
  const w = document.documentElement.clientWidth;
  const out = [];
  const page = document.documentElement.scrollWidth;
  if (page > w) out.push(`page ${page} px`);
  // An element may be wider inside a box that scrolls (the run table, the
  // compare tables) as long as that box fits the window.
  const scrolledInside = (el) => {
    for (let a = el.parentElement; a && a !== document.body; a = a.parentElement) {
      if (["auto", "scroll", "hidden", "clip"].includes(getComputedStyle(a).overflowX)) {
        return a.getBoundingClientRect().right <= w + 1;
      }
    }
    return false;
  };
  for (const el of document.querySelectorAll("body *")) {
    if (el.closest("iframe, .toasts, .skip, .sr-only") || el.matches(".sr-only")) continue;
    const r = el.getBoundingClientRect();
    if (!r.width || r.right <= w + 1 || getComputedStyle(el).position === "fixed") continue;
    const name = `${el.tagName.toLowerCase()}#${el.id}.${el.className}`;
    if (!scrolledInside(el)) out.push(`${name} right ${Math.round(r.right)}`);
  }
  return out.slice(0, 5);
}"""


ROWS = "#runs-table tbody tr"
FIXED_BAR = """() => {
  const bar = document.querySelector(".launch-bar");
  return getComputedStyle(bar).position === "fixed" ? bar.getBoundingClientRect().height : 0;
}"""
BODE = "#compare-bode-plots canvas"
PLOT_WIDTH = "document.querySelector('#trace-cards .plot canvas').getBoundingClientRect().width"


@pytest.fixture(scope="module")
def runs(lab: Any) -> list[str]:
    """Two completed PRTS runs: eyes closed, eyes open."""
    specs = [{**SPEC, "name": f"layout-{v}", "vision": v} for v in ("closed", "open")]
    with lab.api() as api:
        return runs_done(api, specs, 360, lab.log)


@pytest.fixture()
def page_at(browser: Any) -> Iterator[Any]:
    contexts: list[Any] = []

    def make(width: int, height: int) -> Any:
        ctx = browser.new_context(viewport={"width": width, "height": height})
        contexts.append(ctx)
        page = ctx.new_page()
        page.set_default_timeout(60_000)
        page.errors = []
        page.on("pageerror", lambda e: page.errors.append(str(e)))
        return page

    yield make
    for ctx in contexts:
        ctx.close()


def _ready(page: Any, url: str) -> None:
    page.goto(url)
    page.wait_for_selector("body[data-ready='1']")


def _first_plot(page: Any) -> dict[str, float]:
    page.wait_for_function("() => document.querySelector('#trace-cards .plot canvas')")
    box: dict[str, float] = page.evaluate(
        """() => {
          const r = document.querySelector('#trace-cards .plot').getBoundingClientRect();
          return {top: r.top, bottom: r.bottom, width: r.width, inner: innerHeight};
        }"""
    )
    return box


@pytest.mark.parametrize(("width", "height"), WIDTHS, ids=[str(w) for w, _ in WIDTHS])
def test_every_view_fits_the_window_and_a_run_link_opens_on_its_plot(
    page_at: Any, lab: Any, runs: list[str], artifacts: Path, width: int, height: int
) -> None:
    page = page_at(width, height)
    _ready(page, f"{lab.url}/runs/{runs[0]}")
    plot = _first_plot(page)
    # The run's first plot is in sight as the address opens: the form folded
    # away below 1280 px (one click on "Show the form" away), beside it above;
    # on a phone, above the Run bar fixed at the bottom.
    bar = page.evaluate(FIXED_BAR)
    assert plot["top"] >= 0 and plot["bottom"] <= height - bar, plot
    folded = page.evaluate("() => document.body.classList.contains('form-folded')")
    assert folded == (width < 1280)
    assert page.locator("#launch").is_visible()  # Run stays one click away
    page.screenshot(path=str(artifacts / f"layout-{width}-run.png"))
    assert page.evaluate(WIDER_THAN_WINDOW) == []

    views = {
        "home": "/",
        "runs": "/runs?tag=layout-e2e",
        "compare": f"/compare?runs={runs[0]},{runs[1]}",
        "lessons": "/lessons/eyes-open-closed",
    }
    for name, address in views.items():
        _ready(page, lab.url + address)
        if name == "runs":
            page.wait_for_function(
                "() => document.querySelectorAll('#runs-table tbody tr').length >= 2"
            )
        if name == "compare":
            page.wait_for_function(f"() => document.querySelectorAll('{BODE}').length >= 2")
        if name == "home" and width < 1280:
            assert page.locator("#preset").is_visible()  # "/" opens on the form
        assert page.evaluate(WIDER_THAN_WINDOW) == [], name
        page.screenshot(path=str(artifacts / f"layout-{width}-{name}.png"), full_page=True)
    assert page.errors == []


def test_the_form_unfolds_and_the_skip_link_leads_to_run(
    page_at: Any, lab: Any, runs: list[str]
) -> None:
    page = page_at(390, 844)
    _ready(page, f"{lab.url}/runs/{runs[0]}")
    assert not page.locator("#preset").is_visible()
    page.click("#builder-toggle")
    assert page.locator("#preset").is_visible()
    assert page.locator("#builder-toggle").get_attribute("aria-expanded") == "true"
    page.click("#builder-toggle")
    assert not page.locator("#preset").is_visible()
    # From the top of a freshly opened page: Tab, Tab, Enter reaches the Run button.
    _ready(page, f"{lab.url}/runs/{runs[0]}")
    page.keyboard.press("Tab")
    assert page.evaluate("() => document.activeElement.textContent") == "Skip to the results"
    page.keyboard.press("Tab")
    assert page.evaluate("() => document.activeElement.id") == "skip-run"
    page.keyboard.press("Enter")
    assert page.evaluate("() => document.activeElement.id") == "launch"


def test_plots_follow_the_window_width(page_at: Any, lab: Any, runs: list[str]) -> None:
    page = page_at(1440, 900)
    _ready(page, f"{lab.url}/runs/{runs[0]}")
    wide = _first_plot(page)["width"]
    page.set_viewport_size({"width": 390, "height": 844})
    page.wait_for_function(f"() => ({PLOT_WIDTH}) < 390")
    narrow = page.evaluate(f"() => {PLOT_WIDTH}")
    assert narrow < wide and narrow <= 390
    page.set_viewport_size({"width": 1024, "height": 768})
    page.wait_for_function(f"n => ({PLOT_WIDTH}) > n", arg=narrow + 100)


def test_compare_overlays_the_runs_bode_plots_with_the_human_reference(
    page_at: Any, lab: Any, runs: list[str], artifacts: Path
) -> None:
    page = page_at(1440, 900)
    _ready(page, f"{lab.url}/compare?runs={runs[0]},{runs[1]}")
    page.wait_for_function(
        "() => document.querySelectorAll('#compare-bode-plots canvas').length >= 2"
    )
    holder = page.locator("#compare-bode-plots")
    assert holder.get_attribute("data-curves") == "3"  # two runs and the human mean
    legend = holder.locator(".u-legend").first.inner_text()
    assert "layout-closed" in legend and "layout-open" in legend and "human" in legend
    assert "null" not in page.locator("#compare-bode").inner_text()
    segments = page.locator("#compare-bode-segment option").all_inner_texts()
    assert len(segments) >= 2
    page.select_option("#compare-bode-segment", segments[1])
    page.wait_for_function(
        "s => document.querySelector('#compare-bode-plots .u-legend')?.innerText.includes(s)",
        arg=f"human {segments[1]}",
    )
    page.locator("#compare-bode").scroll_into_view_if_needed()
    page.screenshot(path=str(artifacts / "layout-1440-compare-bode.png"))
