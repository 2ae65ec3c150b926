"""Click-to-plot in the dashboard: chromium (Playwright) against the same preset in process.

Starts ``python -m declab.server`` on a fresh data root (``--workers`` workers,
no 3D viewer unless ``--viewer``, the server's default store precision unless
``--precision``; the dashboard of ``--frontend`` if given, e.g. another
checkout's, for a baseline against the same server), opens the dashboard in a
headless Debian chromium, loads the preset (Fig. 3 by default) and times,
interleaved, ``--repeats`` times:

* **in process**: ``run_experiment(spec)`` of the preset in this (warm) process;
* **click to plot**: from the click on "Run experiment" (a capturing listener
  on the button, ``performance.now()``) until every trace card of the new run
  has its plot (``data-points`` set by the Results view) and the next animation
  frame has been painted. The page's Resource Timing entries split it into:
  the POST, the wait for the preview (the queue follows the run's Server-Sent
  Events; progress 1 means the worker has published the preview, before it
  stores the run file), the preview download (``GET /api/runs/{id}/preview``,
  float32) and the drawing (decode, build or reuse the plots, paint). Then
  **metrics**: when the sway metrics are shown (the run's record, once the job
  has ended and the file is stored), from the same click.
* **draw only** (``--draw N``, default 12): the runs just made, opened again
  in turn from a preview already in hand (the queue's early look, then the
  address, as the queue opens a run), until every card is drawn and painted:
  the drawing alone, without the server.

Before that, the **first run on a fresh server**: the server is started on a new
data root, the dashboard opened as soon as ``/api/health`` answers ``ready``,
and the first click timed the same way (``first``). With ``--early`` a second
fresh server is clicked as soon as the page has loaded, while ``/api/health``
may still say ``preparing``: that click's time includes the rest of the
server's start-up. With ``--prepare`` it first runs ``declab prepare`` (what
set-up does: compile or load numba's disk cache) and reports how long it took.
Every numba cache file (``*.nbi``, ``*.nbc``) is listed before the servers start
and after the runs: a file written in between means a job compiled.

    .venv/bin/python benchmarks/click_to_plot_browser.py                  # Fig. 3, 7 repeats
    .venv/bin/python benchmarks/click_to_plot_browser.py --prepare --early --repeats 5
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "backend"))
sys.path.insert(0, str(REPO / "tests"))

from serverproc import child_env, free_port  # noqa: E402

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-sync"]
CHROMIUM_ARGS += ["--disable-background-networking", "--disable-component-update"]

#: In the page: click "Run experiment", resolve when the new run's traces are drawn.
MEASURE_JS = """
(prev) => new Promise((resolve, reject) => {
  const button = document.querySelector('#launch');
  let t0 = null, finished = false;
  const state = () => {
    const code = document.querySelector('.run-header code');
    const run = code ? code.textContent : '';
    if (!run.startsWith('run_') || run === prev) return null;
    const plots = [...document.querySelectorAll('#trace-cards .plot')];
    if (!plots.length) return null;
    const failed = plots.filter((p) => p.querySelector('.error'));
    if (failed.length) return { error: failed.map((p) => p.textContent).join('; ') };
    const drawn = plots.every((p) => p.dataset.points || p.querySelector('.platform-still'));
    return drawn ? { run, plots: plots.length } : null;
  };
  const entries = (t) => performance.getEntriesByType('resource')
    .filter((e) => e.startTime >= t)
    .map((e) => ({ name: e.name, start: e.startTime - t, end: e.responseEnd - t,
                   bytes: e.encodedBodySize || e.transferSize || 0 }));
  const check = () => {
    if (finished || t0 === null) return;
    const s = state();
    if (!s) return;
    finished = true;
    observer.disconnect();
    clearTimeout(timer);
    if (s.error) { reject(new Error(s.error)); return; }
    const drawnAt = performance.now();
    requestAnimationFrame(() => {
      const painted = performance.now();
      resolve({ ...s, ms: painted - t0, drawn_ms: drawnAt - t0, entries: entries(t0),
                source: document.querySelector('#trace-cards').dataset.source });
    });
  };
  const observer = new MutationObserver(check);
  observer.observe(document.body, { subtree: true, childList: true, attributes: true,
                                    attributeFilter: ['data-points'] });
  const timer = setTimeout(() => {
    observer.disconnect();
    reject(new Error('no plot after 300 s'));
  }, 300000);
  const start = () => { t0 = performance.now(); window.__c2pClick = t0; };
  button.addEventListener('click', start, { once: true, capture: true });
  button.click();
})
"""


#: In the page, after MEASURE_JS: ms from the click until the metrics are shown.
METRICS_JS = """
() => new Promise((resolve) => {
  const seen = () => document.querySelector('#metrics-title, .run-header[data-not-stored]');
  const done = () => resolve(performance.now() - window.__c2pClick);
  if (seen()) { done(); return; }
  const observer = new MutationObserver(() => { if (seen()) { observer.disconnect(); done(); } });
  observer.observe(document.body, { subtree: true, childList: true });
})
"""

#: In the page: open a stored run as the queue does once its preview is in hand
#: (the early look, then its address); resolve when every card is drawn and painted.
DRAW_JS = """
async (runId) => {
  const { fetchEarlyPreview } = await import('/js/results.js');
  if (!(await fetchEarlyPreview(runId))) throw new Error('no preview for ' + runId);
  return await new Promise((resolve) => {
    let finished = false;
    const check = () => {
      if (finished) return;
      const code = document.querySelector('.run-header code');
      if (!code || code.textContent !== runId) return;
      const plots = [...document.querySelectorAll('#trace-cards .plot')];
      const drawn = (p) => p.dataset.points || p.querySelector('.platform-still');
      if (!plots.length || !plots.every(drawn)) return;
      finished = true;
      observer.disconnect();
      const at = performance.now();
      requestAnimationFrame(() => resolve({ ms: performance.now() - t0, drawn_ms: at - t0 }));
    };
    const observer = new MutationObserver(check);
    observer.observe(document.body, { subtree: true, childList: true, attributes: true,
                                      attributeFilter: ['data-points'] });
    const t0 = performance.now();
    history.pushState({}, '', `/runs/${runId}`);
    dispatchEvent(new PopStateEvent('popstate'));
  });
}
"""


def cache_files() -> dict[str, float]:
    """Every numba cache file of this installation and its modification time."""
    roots = [Path(os.environ["NUMBA_CACHE_DIR"])] if os.environ.get("NUMBA_CACHE_DIR") else []
    roots.append(REPO / "backend" / "declab")
    out: dict[str, float] = {}
    for root in roots:
        for pattern in ("*.nbi", "*.nbc"):
            for path in root.rglob(pattern):
                out[str(path)] = path.stat().st_mtime
    return out


def load() -> str:
    """The machine's load average (1, 5, 15 min) and what is running beside us."""
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


@contextmanager
def server(args: argparse.Namespace, log_path: Path) -> Iterator[str]:
    """A lab server on a fresh data root; its URL once ``/api/health`` answers."""
    data = Path(tempfile.mkdtemp(prefix="declab-c2p-"))
    port = free_port()
    cmd = [sys.executable, "-m", "declab.server", "--port", str(port), "--data", str(data)]
    cmd += ["--workers", str(args.workers), "--auth", "off"]
    if args.viewer:
        cmd += ["--viewer-port", str(free_port()), "--viewer-control-port", str(free_port())]
    else:
        cmd += ["--no-viewer"]
    extra = {"DECLAB_STORE_PRECISION": args.precision} if args.precision else {}
    if args.frontend:
        extra["DECLAB_FRONTEND_DIR"] = str(Path(args.frontend).resolve())
    with open(log_path, "ab") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=child_env(**extra))
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 300
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"the server exited ({proc.returncode}); see {log_path}")
            try:
                httpx.get(url + "/api/health", timeout=2).raise_for_status()
                break
            except httpx.HTTPError:
                if time.monotonic() > deadline:
                    raise RuntimeError("the server did not answer /api/health") from None
                time.sleep(0.05)
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        shutil.rmtree(data, ignore_errors=True)


def wait_ready(url: str) -> float:
    """Seconds until ``/api/health`` says ``ready``."""
    t0 = time.perf_counter()
    while not httpx.get(url + "/api/health", timeout=5).json().get("ready", True):
        if time.perf_counter() - t0 > 300:
            raise RuntimeError("the server did not get ready")
        time.sleep(0.05)
    return time.perf_counter() - t0


def open_dashboard(browser: Any, url: str, preset: str) -> Any:
    page = browser.new_page(viewport={"width": 1440, "height": 1000})
    page.set_default_timeout(300_000)
    page.goto(url + "/")
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_selector(f"#preset option[value='{preset}']", state="attached")
    page.select_option("#preset", preset)
    page.wait_for_function(
        "p => document.querySelector('input[data-path=\"name\"]').value === p", arg=preset
    )
    return page


def click(page: Any) -> dict[str, Any]:
    """One click to plot, with its parts (ms)."""
    prev = page.evaluate("() => document.querySelector('.run-header code')?.textContent || ''")
    out: dict[str, Any] = page.evaluate(MEASURE_JS, prev)
    run = out["run"]
    entries = out.pop("entries")

    def entry(suffix: str) -> dict[str, float] | None:
        hits = [e for e in entries if e["name"].split("?")[0].endswith(suffix)]
        return hits[0] if hits else None

    post = entry("/api/runs")
    record = entry(f"/api/runs/{run}")
    preview = entry(f"/api/runs/{run}/preview")
    out["post_ms"] = post["end"] if post else float("nan")
    # the run is opened by its first request: the queue's early preview (asked for
    # once the job's stream says progress 1: the preview is published), or its record
    opened = [e["start"] for e in (record, preview) if e is not None]
    out["wait_ms"] = (min(opened) if opened else float("nan")) - out["post_ms"]
    out["early"] = bool(preview and (record is None or preview["start"] < record["start"]))
    if preview:
        out["preview_ms"] = preview["end"] - preview["start"]
        out["preview_bytes"] = preview["bytes"]
        fetched = max(preview["end"], record["end"] if record else 0.0)
    else:
        out["preview_ms"], out["preview_bytes"] = float("nan"), 0
        fetched = max(e["end"] for e in entries)
    if preview and out["early"]:
        fetched = preview["end"]  # the record comes after the plot: not part of it
    out["draw_ms"] = out["ms"] - fetched
    out["metrics_ms"] = float(page.evaluate(METRICS_JS))
    return out


def describe(name: str, c: dict[str, Any]) -> str:
    wait = "wait for the preview" if c["early"] else "job end + open"
    return (
        f"{name}: {c['ms'] / 1e3:.3f} s (POST {c['post_ms']:.0f} ms, {wait} "
        f"{c['wait_ms']:.0f} ms, preview {c['preview_ms']:.0f} ms / "
        f"{c['preview_bytes'] / 1e6:.2f} MB, draw + paint {c['draw_ms']:.0f} ms; "
        f"{c['plots']} plots from {c['source']}; metrics at {c['metrics_ms'] / 1e3:.3f} s)"
    )


def draw_only(page: Any, runs: list[str], repeats: int) -> list[dict[str, float]]:
    """Open ``runs`` in turn ``repeats`` times from a preview in hand (ms each)."""
    out = []
    for k in range(repeats):
        out.append(page.evaluate(DRAW_JS, runs[k % len(runs)]))
        page.evaluate(METRICS_JS.replace("window.__c2pClick", "0"))  # let its record come
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper_fig3_tilt")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--precision", choices=["exact", "compact"], default=None)
    parser.add_argument("--viewer", action="store_true", help="start the 3D viewer too")
    parser.add_argument("--prepare", action="store_true", help="run declab prepare first")
    parser.add_argument("--early", action="store_true", help="also click before 'ready'")
    parser.add_argument("--draw", type=int, default=12, help="draw-only repeats (0: none)")
    parser.add_argument(
        "--frontend",
        default=None,
        help="serve this dashboard folder (another checkout's "
        "frontend/, for a baseline against the same server); default: this checkout's",
    )
    args = parser.parse_args()
    executable = shutil.which("chromium") or shutil.which("chromium-browser")
    if executable is None:
        sys.exit("Debian chromium is needed (apt-get install -y chromium)")
    from playwright.sync_api import sync_playwright

    dashboard = Path(args.frontend).resolve() if args.frontend else REPO / "frontend"
    print(f"machine: {load()} (start); preset {args.preset}; {args.repeats} repeats")
    print(f"dashboard: {dashboard}")
    if args.prepare:
        t0 = time.perf_counter()
        declab = Path(sys.executable).with_name("declab")
        subprocess.run([str(declab), "prepare"], check=True, env=child_env())
        print(f"declab prepare: {time.perf_counter() - t0:.1f} s")

    from declab.experiment import run_experiment
    from declab.spec import load_spec

    spec = load_spec(REPO / "experiments" / f"{args.preset}.toml")
    run_experiment(spec)  # warm this process
    before = cache_files()
    log_path = Path(tempfile.mkdtemp(prefix="declab-c2p-log-")) / "server.log"
    local: list[float] = []
    rounds: list[dict[str, Any]] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=executable, headless=True, args=CHROMIUM_ARGS)
        try:
            if args.early:
                with server(args, log_path) as url:
                    page = open_dashboard(browser, url, args.preset)
                    status = page.locator("#server-status").inner_text()
                    early = click(page)
                    page.close()
                print(describe(f"first click while the page said {status!r}", early))
            t_launch = time.perf_counter()
            with server(args, log_path) as url:
                ready = wait_ready(url) + (time.perf_counter() - t_launch)
                page = open_dashboard(browser, url, args.preset)
                first = click(page)
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    run_experiment(spec)
                    local.append(time.perf_counter() - t0)
                    rounds.append(click(page))
                runs = list(dict.fromkeys(r["run"] for r in rounds))[-3:]
                drawn = draw_only(page, runs, args.draw) if len(runs) >= 2 else []
                page.close()
        finally:
            browser.close()
    after = cache_files()
    compiled = sorted(p for p, m in after.items() if before.get(p) != m)

    def med(key: str) -> float:
        return statistics.median(float(r[key]) for r in rounds)

    warm = med("ms") / 1e3
    print(f"server launch -> ready: {ready:.2f} s")
    print(describe("first run on the fresh server (clicked once ready)", first))
    print(f"  first / warm click-to-plot: {first['ms'] / 1e3 / warm:.2f} (target <= 2)")
    print(f"in process, run_experiment: {statistics.median(local):.3f} s (median)")
    n_early = sum(bool(r["early"]) for r in rounds)
    wait = "wait for the preview" if n_early == len(rounds) else f"wait ({n_early} early)"
    print(
        f"click to plot (median):     {warm:.3f} s (POST {med('post_ms'):.0f} ms, {wait} "
        f"{med('wait_ms'):.0f} ms, preview {med('preview_ms'):.0f} ms, draw + paint "
        f"{med('draw_ms'):.0f} ms; metrics at {med('metrics_ms') / 1e3:.3f} s)"
    )
    if drawn:
        ms = [d["ms"] for d in drawn]
        print(
            f"draw only, preview in hand -> painted: {statistics.median(ms):.0f} ms median "
            f"(range {min(ms):.0f}-{max(ms):.0f}; cards built or filled in "
            f"{statistics.median(d['drawn_ms'] for d in drawn):.0f} ms; {len(ms)} opens)"
        )
    ratios = [r["ms"] / 1e3 / loc for r, loc in zip(rounds, local, strict=True)]
    best = min(r["ms"] for r in rounds) / 1e3 / min(local)
    print(
        f"ratio click-to-plot / in process: {statistics.median(ratios):.2f} median "
        f"(range {min(ratios):.2f}-{max(ratios):.2f}, best/best {best:.2f}; target <= 1.6)"
    )
    print(
        "ratio of each click (sorted, to pool rounds): "
        + " ".join(f"{r:.2f}" for r in sorted(ratios))
    )
    print(f"numba cache files written while the servers ran: {len(compiled)}")
    for path in compiled[:10]:
        print(f"  {path}")
    print(f"machine: {load()} (end); server log: {log_path}")


if __name__ == "__main__":
    main()
