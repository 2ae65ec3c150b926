"""axe-core (vendored, test-only: ``tests/ui/vendor/axe-core``, MPL-2.0) run on
a dashboard page by Playwright: the serious and critical violations of WCAG 2.x
A/AA and best-practice rules, as short strings (``[]`` is a pass).

The viser iframe is left out: it is the 3D viewer's own page (its panel is
viser's), not the dashboard's markup.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["AXE_JS", "axe_violations"]

AXE_JS = Path(__file__).parent / "vendor" / "axe-core" / "axe.min.js"

_TAGS = ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa", "best-practice"]
_RUN = """async ([impacts, tags]) => {
  const result = await axe.run(
    { exclude: [["iframe"]] },
    { iframes: false, resultTypes: ["violations"], runOnly: { type: "tag", values: tags } },
  );
  return result.violations
    .filter((v) => impacts.includes(v.impact))
    .map((v) => `${v.impact} ${v.id}: ${v.help} -- ` +
      v.nodes.slice(0, 5).map((n) => n.target.join(" ")).join(" | "));
}"""


def axe_violations(page: Any, impacts: tuple[str, ...] = ("serious", "critical")) -> list[str]:
    """The page's axe-core violations of these impacts (injects axe once per document)."""
    if not page.evaluate("() => typeof window.axe === 'object'"):
        page.add_script_tag(path=str(AXE_JS))
    found: list[str] = page.evaluate(_RUN, [list(impacts), _TAGS])
    return found
