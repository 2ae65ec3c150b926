"""The 3D viewer on a lab with auth on: the dashboard drives it through the
lab's own ``/ui/viewer/state`` with the API's auth (no control server of its
own, no CORS), it reads runs in the server's process, names only runs the lab
still holds, and refuses requests without a valid key (or with one in the URL).

The picture itself comes through the lab at ``/viewer/`` (page and WebSocket),
entered with a single-use ticket cookie that ``POST /ui/viewer-ticket`` (the
key in the header) sets for ``/viewer`` only, redeemed for a viewer session.

A real ``python -m declab.server --auth on`` with the viewer (one 0.5 s run),
driven over HTTP as the dashboard does, then in chromium with the user's key.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from serverproc import child_env, free_port, launch, runs_done, stop, tail

pytest.importorskip("viser", reason="viser is not installed (pip install viser)")
pytestmark = pytest.mark.timeout(300)

SPEC = {
    "name": "viewer-auth",
    "duration_s": 0.5,
    "seed": 1,
    "stimuli": [{"protocol": "support_tilt_sine", "amplitude_deg": 1.0, "frequency_hz": 0.5}],
}


class SharedLab:
    def __init__(self, root: Path) -> None:
        self.data = root / "data"
        self.port, self.viewer_port = free_port(), free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.state_url = f"{self.url}/ui/viewer/state"
        self.log_path = root / "lab-auth.log"
        self.keys: dict[str, str] = {}
        self.proc: subprocess.Popen[bytes] | None = None

    def create_key(self, user: str) -> str:
        admin = [sys.executable, "-m", "declab.server.admin", "--data", str(self.data)]
        out = subprocess.run(
            [*admin, "create-key", user],
            env=child_env(),
            capture_output=True,
            text=True,
            check=True,
        )
        return out.stdout.strip()

    def start(self) -> None:
        self.data.mkdir(parents=True, exist_ok=True)
        self.keys = {user: self.create_key(user) for user in ("alice", "bob")}
        args = ["--host", "127.0.0.1", "--auth", "on", "--port", str(self.port)]
        args += ["--viewer-port", str(self.viewer_port), "--data", str(self.data)]
        args += ["--workers", "1"]
        ready = [self.url + "/api/health", self.url + "/ui/config.json"]
        self.proc = launch(args, self.log_path, ready, 90.0, self.log, poll_s=0.2)

    def log(self) -> str:
        return tail(self.log_path, 6000)

    def headers(self, user: str) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.keys[user]}"}


@pytest.fixture(scope="module")
def shared(tmp_path_factory: pytest.TempPathFactory) -> Iterator[SharedLab]:
    lab = SharedLab(tmp_path_factory.mktemp("viewer-auth"))
    lab.start()
    yield lab
    stop(lab.proc)


@pytest.fixture(scope="module")
def run_id(shared: SharedLab) -> str:
    with httpx.Client(base_url=shared.url, headers=shared.headers("alice"), timeout=30) as api:
        (run,) = runs_done(api, [SPEC], 180, shared.log)
    return run


def viewer_state(
    shared: SharedLab, method: str, user: str | None = None, **kw: Any
) -> httpx.Response:
    headers = kw.pop("headers", shared.headers(user) if user else {})
    return httpx.request(method, shared.state_url, headers=headers, timeout=30, **kw)


def test_the_viewer_needs_the_users_key(shared: SharedLab, run_id: str) -> None:
    config = httpx.get(shared.url + "/ui/config.json", timeout=10).json()
    assert config == {"viewer_path": "/viewer/", "viewer_state": "/ui/viewer/state"}
    r = viewer_state(shared, "GET")
    assert r.status_code == 401 and "API key" in r.json()["detail"]
    assert r.headers["www-authenticate"] == "Bearer"
    assert viewer_state(shared, "POST", json={"runs": [run_id]}).status_code == 401
    wrong = {"Authorization": "Bearer dl_" + "0" * 16 + "_" + "x" * 43}
    r = viewer_state(shared, "GET", headers=wrong)
    assert r.status_code == 401 and "invalid" in r.json()["detail"]
    # a key in the URL is refused whoever sends it
    key = shared.keys["alice"]
    for query in (f"?api_key={key}", f"?x={key}", "?token=abc"):
        r = httpx.get(shared.state_url + query, headers=shared.headers("alice"))
        assert r.status_code == 400 and "not accepted in URLs" in r.json()["detail"], query
    # same origin as the dashboard: no CORS answer lets another site's page in
    r = viewer_state(
        shared, "GET", "alice", headers={**shared.headers("alice"), "Origin": "http://x.example"}
    )
    assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
    # a malformed change is refused, naming the field
    r = viewer_state(shared, "POST", "alice", json={"speed": 1000})
    assert r.status_code == 422 and "speed" in r.text
    assert viewer_state(shared, "POST", "alice", json={"colour": "red"}).status_code == 422


def test_runs_load_with_the_callers_key_and_only_readable_ones_are_named(
    shared: SharedLab, run_id: str
) -> None:
    r = viewer_state(
        shared, "POST", "alice", json={"runs": [run_id], "time": 0.2, "playing": False}
    )
    assert r.status_code == 200, r.text
    state = r.json()
    assert state["runs"] == [run_id] and state["duration"] > 0.4
    assert "viewer-auth" in state["status"]
    # bob may read alice's run (everyone reads across the lab), but his 3D view
    # is his own: alice's change is not his (issue 24, item 7)
    assert viewer_state(shared, "GET", "bob").json()["runs"] == []
    missing = "run_" + "f" * 32
    r = viewer_state(shared, "POST", "alice", json={"runs": [missing]})
    assert r.status_code == 404 and missing in r.json()["detail"]
    assert viewer_state(shared, "GET", "alice").json()["runs"] == [run_id]  # nothing changed
    # the run is deleted: alice's view no longer names nor describes it
    with httpx.Client(base_url=shared.url, headers=shared.headers("alice")) as api:
        assert api.delete(f"/api/runs/{run_id}").status_code == 204
    r = viewer_state(shared, "GET", "alice")
    assert r.status_code == 200, r.text
    assert r.json()["runs"] == [] and "may not read" in r.json()["status"]
    assert "viewer-auth" not in r.json()["status"]
    # a new user's view starts empty
    carol = shared.create_key("carol")
    r = viewer_state(shared, "GET", headers={"Authorization": f"Bearer {carol}"})
    assert r.status_code == 200 and r.json()["runs"] == [], r.text
    assert "viewer-auth" not in r.json()["status"]


def _viser_socket(shared: SharedLab, cookie: str | None) -> Any:
    import viser
    from websockets.sync.client import connect

    headers = {"Origin": shared.url}
    if cookie:
        headers["Cookie"] = cookie
    return connect(
        f"ws://127.0.0.1:{shared.port}/viewer",
        additional_headers=headers,
        subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
        open_timeout=10,
        max_size=None,
    )


def test_the_3d_picture_needs_a_single_use_ticket(shared: SharedLab) -> None:
    from websockets.exceptions import InvalidStatus

    page = httpx.get(shared.url + "/viewer/", timeout=30)
    assert page.status_code == 401 and "API key" in page.text
    assert httpx.post(shared.url + "/ui/viewer-ticket", timeout=30).status_code == 401
    with pytest.raises(InvalidStatus):
        _viser_socket(shared, None)

    answer = httpx.post(shared.url + "/ui/viewer-ticket", headers=shared.headers("alice"))
    assert answer.status_code == 200, answer.text
    cookie = answer.headers["set-cookie"]
    attrs = {a.strip().split("=")[0].lower() for a in cookie.split(";")}
    assert {"httponly", "path", "max-age", "samesite"} <= attrs, cookie
    assert "Path=/viewer" in cookie and "samesite=strict" in cookie.lower()
    ticket = answer.cookies["declab_viewer_ticket"]
    assert ticket not in answer.text and shared.keys["alice"] not in cookie

    ticket_cookie = {"declab_viewer_ticket": ticket}
    page = httpx.get(shared.url + "/viewer/", cookies=ticket_cookie, timeout=30)
    assert page.status_code == 200 and "Viser" in page.text
    session = page.cookies["declab_viewer_session"]
    assert "Path=/viewer" in page.headers["set-cookie"]
    # single use: the same ticket again is refused; a made-up session too
    assert httpx.get(shared.url + "/viewer/", cookies=ticket_cookie).status_code == 401
    bad = {"declab_viewer_session": "x" * 43}
    assert httpx.get(shared.url + "/viewer/", cookies=bad).status_code == 401
    with pytest.raises(InvalidStatus):
        _viser_socket(shared, "declab_viewer_session=" + "x" * 43)

    # the session opens the page again and viser's WebSocket through the lab
    assert httpx.get(shared.url + "/viewer/", cookies={"declab_viewer_session": session}).is_success
    with _viser_socket(shared, f"declab_viewer_session={session}") as ws:
        assert ws.subprotocol is not None and ws.subprotocol.startswith("viser-v")
        assert ws.recv(timeout=10)  # the scene, as viser sends it to a new client
    # another site's page may not use the session (Origin checked)
    from websockets.sync.client import connect

    with pytest.raises(InvalidStatus):
        connect(
            f"ws://127.0.0.1:{shared.port}/viewer",
            additional_headers={
                "Origin": "http://evil.example",
                "Cookie": f"declab_viewer_session={session}",
            },
            open_timeout=10,
        )


def test_the_dashboard_sends_its_key_to_the_viewer(
    shared: SharedLab, browser: Any, tmp_path: Path
) -> None:
    with httpx.Client(base_url=shared.url, headers=shared.headers("bob"), timeout=30) as api:
        (run,) = runs_done(api, [{**SPEC, "name": "viewer-auth-bob"}], 180, shared.log)
    ctx = browser.new_context(viewport={"width": 1440, "height": 900})
    key = shared.keys["bob"]
    ctx.add_init_script(f"localStorage.setItem('declab.apiKey', {key!r});")
    page = ctx.new_page()
    page.set_default_timeout(60_000)
    sent: list[tuple[str, str | None]] = []
    seen: list[str] = []
    page.on("request", lambda req: seen.append(req.url))
    page.on(
        "request",
        lambda req: (
            sent.append((req.url, req.headers.get("authorization")))
            if req.url.startswith(shared.state_url)
            else None
        ),
    )
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        page.goto(f"{shared.url}/runs/{run}")
        page.wait_for_selector("body[data-ready='1']")
        page.locator("#viewer-frame").wait_for()
        # the picture through the lab (/viewer/, entered with the ticket cookie)
        assert page.locator("#viewer-frame").get_attribute("src") == f"{shared.url}/viewer/"
        page.frame_locator("#viewer-frame").locator("canvas").first.wait_for()
        deadline = time.monotonic() + 60
        while viewer_state(shared, "GET", "bob").json()["runs"] != [run]:
            assert time.monotonic() < deadline, "the viewer never showed the run"
            time.sleep(0.3)
        page.wait_for_function(
            "() => !document.body.innerText.includes('3D viewer:')"
        )  # no error toast
    finally:
        ctx.close()
    posts = [(url, auth) for url, auth in sent if url == shared.state_url]
    assert posts, "the dashboard never talked to the viewer"
    assert all(auth == f"Bearer {key}" for _url, auth in posts)
    assert all("dl_" not in url for url, _auth in sent)
    assert not any(f":{shared.viewer_port}/" in url for url in seen), "viser's own port was used"
    assert errors == []
