"""Fixtures for the UI tests: the real lab server with the dashboard and the 3D
viewer (a subprocess on 127.0.0.1, free ports, a temporary data root), and a
headless Debian chromium driven by Playwright.

Without chromium or Playwright the browser tests are skipped, and the reason
is printed (``-ra`` lists it in the summary). CI installs them with
``apt-get install -y chromium`` and ``pip install playwright`` (never
``playwright install``: it would download a browser).
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "test-artifacts" / "ui"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nobody listens on (now)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def child_env() -> dict[str, str]:
    """The environment for the server subprocess: this ``declab``, no DECLAB_* settings."""
    import declab

    env = {k: v for k, v in os.environ.items() if not k.startswith("DECLAB_")}
    parent = str(Path(declab.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([parent, *filter(None, [env.get("PYTHONPATH")])])
    return env


class LabProcess:
    """``python -m declab.server``: API + dashboard on one port, the viewer on two more."""

    def __init__(self, data_root: Path, workers: int = 2) -> None:
        self.data_root = data_root
        self.port = free_port()
        self.viewer_port = free_port()
        self.control_port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.control_url = f"http://127.0.0.1:{self.control_port}"
        self.log_path = data_root.parent / "lab-ui.log"
        self.workers = workers
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self, timeout_s: float = 90.0) -> None:
        self.data_root.mkdir(parents=True, exist_ok=True)
        log = self.log_path.open("ab")
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "declab.server",
                "--auth",
                "off",
                "--port",
                str(self.port),
                "--viewer-port",
                str(self.viewer_port),
                "--viewer-control-port",
                str(self.control_port),
                "--data",
                str(self.data_root),
                "--workers",
                str(self.workers),
            ],
            env=child_env(),
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"lab exited early:\n{self.log()}")
            try:
                ok = httpx.get(self.url + "/api/health", timeout=1.0).status_code == 200
                ok = ok and httpx.get(self.control_url + "/state", timeout=1.0).status_code == 200
                if ok:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise RuntimeError(f"lab did not start in {timeout_s} s:\n{self.log()}")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")[-6000:]

    def api(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=30.0)


@pytest.fixture(scope="session")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabProcess]:
    """The lab server with the dashboard and the viewer, for the whole UI session."""
    pytest.importorskip("viser", reason="viser is not installed (pip install viser)")
    server = LabProcess(tmp_path_factory.mktemp("lab") / "data")
    server.start()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def artifacts() -> Path:
    """``test-artifacts/ui/`` (gitignored): screenshots and downloads."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS


def _browser_or_skip() -> tuple[Any, Any]:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        reason = "Playwright is not installed (pip install playwright); browser tests skipped"
        print(f"\nSKIP: {reason}", file=sys.stderr)
        pytest.skip(reason)
    executable = shutil.which("chromium") or shutil.which("chromium-browser")
    if executable is None:
        reason = (
            "Debian chromium is not installed (apt-get install -y chromium); browser tests skipped"
        )
        print(f"\nSKIP: {reason}", file=sys.stderr)
        pytest.skip(reason)
    pw = sync_playwright().start()
    browser = pw.chromium.launch(executable_path=executable, headless=True, args=CHROMIUM_ARGS)
    return pw, browser


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """A headless chromium (skipped, with the reason printed, if unavailable)."""
    pw, browser = _browser_or_skip()
    yield browser
    browser.close()
    pw.stop()
