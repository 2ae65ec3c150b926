"""A one-line progress bar for waiting on the lab server, in a terminal and in Jupyter.

Small enough to write here rather than add a dependency: in a Jupyter kernel
it updates one HTML output (``<progress>``) in place through IPython's display
handles, which every notebook front end renders without widget extensions; on
a terminal it redraws one line with ``\\r``; written to a file or a CI log it
prints a line per 10 %, so logs stay short.
"""

from __future__ import annotations

import html
import sys
from typing import Any, TextIO

__all__ = ["ProgressPrinter"]

BAR_WIDTH = 25


def _notebook_display() -> Any:
    """IPython's ``display`` when running in a Jupyter kernel, else ``None``."""
    ipython = sys.modules.get("IPython")
    if ipython is None:
        return None
    try:
        shell = ipython.get_ipython()
    except AttributeError:
        return None
    if shell is None or not hasattr(shell, "kernel"):  # a terminal IPython has no kernel
        return None
    from IPython.display import display

    return display


class ProgressPrinter:
    """Shows ``label [#####....]  40 %  detail`` and updates it in place.

    Args:
        label: What is being waited for (a job or sweep name).
        stream: Where terminal/log output goes (default ``sys.stderr``). An
            explicit stream also turns the Jupyter output off.
    """

    def __init__(self, label: str, stream: TextIO | None = None) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self._display: Any = _notebook_display() if stream is None else None
        self._handle: Any = None
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_text = ""
        self._last_step = -1
        self._width = 0
        self._open = False

    def update(self, fraction: float, detail: str = "") -> None:
        """Show ``fraction`` (0..1) done, and a short ``detail`` (state, counts)."""
        pct = int(max(0.0, min(1.0, fraction)) * 100)
        if self._display is not None:
            self._update_notebook(pct, detail)
            return
        bar = "#" * (pct * BAR_WIDTH // 100)
        text = f"{self.label} [{bar:<{BAR_WIDTH}}] {pct:3d}%  {detail}".rstrip()
        if text == self._last_text:
            return
        self._last_text = text
        if self._tty:
            pad = max(0, self._width - len(text))
            self.stream.write("\r" + text + " " * pad)
            self._width = len(text)
        else:
            step = pct // 10
            if step == self._last_step:
                return
            self._last_step = step
            self.stream.write(text + "\n")
        self._open = True
        self.stream.flush()

    def _update_notebook(self, pct: int, detail: str) -> None:
        from IPython.display import HTML

        text = (
            f'<progress value="{pct}" max="100" style="width: 20em"></progress> '
            f"<code>{html.escape(self.label)} {pct:3d}% {html.escape(detail)}</code>"
        )
        if text == self._last_text:
            return
        self._last_text = text
        if self._handle is None:
            self._handle = self._display(HTML(text), display_id=True)
        else:
            self._handle.update(HTML(text))

    def close(self) -> None:
        """End the line (terminal); the last state stays visible."""
        if self._open and self._tty:
            self.stream.write("\n")
            self.stream.flush()
        self._open = False
