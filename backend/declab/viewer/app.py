"""The 3D viewer: replay stored runs in viser, follow a running job, launch runs.

``start_viewer(port, api_base_url)`` starts a viser server on ``port`` and,
beside it, the small control endpoint the dashboard uses to stay in sync (see
:mod:`declab.viewer.control`). Everything the viewer shows comes from the lab's
REST API (``api_base_url``): run specs and traces to replay, job progress to
follow, presets to launch. It renders; it never simulates.

The viser panel has three folders:

* **Replay**: pick a run (newest first), add ghosts (more run ids, drawn
  semi-transparent in the dashboard's run colours), scrub the time, play or
  pause, change the speed.
* **Live**: follow a job by id. While it runs the viewer polls
  ``/api/jobs/{id}/latest`` and draws the body at the job's latest pose (a few
  updates a second); the moment the run is stored it replays it.
* **Launch**: a preset, its duration and every module's gains and thresholds;
  *Launch run* posts the spec to ``POST /api/runs`` and follows the job.

With auth on, the viewer holds no key of anyone's: each control request from
the dashboard carries its user's key (``Authorization`` header), the runs are
loaded with that key, a followed job is polled with the key of the user who
chose it (until it ends), and a state answer names only the runs the asking
key may read (checked with the lab, cached for :data:`ACCESS_CACHE_S`). The
panel's own run list and launch use the viewer's own key, if it was started
with one (``--api-key``), else they say that the dashboard is the way in.
"""

from __future__ import annotations

import hashlib
import json
import logging
import threading
import time
from dataclasses import dataclass
from typing import Any

import httpx
import numpy as np
import viser

from declab.body.model import BodyModel, build_model
from declab.experiment import build_body
from declab.server.auth import FailedAuthLimiter, looks_like_key
from declab.spec import BodySpec
from declab.viewer.control import AccessDeniedError, Caller, ControlServer
from declab.viewer.defaults import body_layout
from declab.viewer.replay import Replay, RunApi, pose_qpos
from declab.viewer.scene import BodyScene

__all__ = ["GHOST_OPACITY", "PALETTE", "Viewer", "ViewerHandle", "start_viewer"]

log = logging.getLogger(__name__)

#: One colour per compared run, the same list (and order) as the dashboard's
#: (``frontend/js/colors.js``): run ``i`` of a comparison is ``PALETTE[i]``.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),
    (214, 39, 40),
    (43, 138, 62),
    (148, 103, 189),
    (204, 85, 0),
    (15, 133, 153),
    (194, 37, 92),
    (140, 86, 75),
)
GHOST_OPACITY = 0.35
FRAME_S = 1.0 / 30.0
#: Seconds between polls of a followed job's latest pose (8 Hz).
LIVE_POLL_S = 0.125
SPEEDS = ("0.25", "0.5", "1", "2", "4")
_NONE = "(no run)"
#: Seconds a key's access to a run (what the lab answered) is remembered.
ACCESS_CACHE_S = 15.0
#: Refused keys per client address and minute before the control endpoint answers 429.
MAX_REFUSED_KEYS_PER_MINUTE = 10
_NEEDS_KEY = (
    "This lab requires API keys: open a run in the dashboard (it sends your key) to see it here."
)


@dataclass
class ViewerHandle:
    """A running viewer: its viser server, control endpoint and state."""

    server: viser.ViserServer
    control: ControlServer
    viewer: Viewer
    host: str

    @property
    def port(self) -> int:
        """The viser port (may differ from the one asked for if that was taken)."""
        return int(self.server.get_port())

    @property
    def url(self) -> str:
        """Where a browser opens the 3D view (the dashboard's iframe source)."""
        return f"http://{_browser_host(self.host)}:{self.port}/"

    @property
    def control_url(self) -> str:
        """Base URL of the control endpoint (``/state``)."""
        return f"http://{_browser_host(self.host)}:{self.control.port}"

    def stop(self) -> None:
        """Stop the threads, the control endpoint and the viser server."""
        self.viewer.close()
        self.control.stop()
        self.server.stop()


def start_viewer(
    port: int,
    api_base_url: str,
    *,
    host: str = "127.0.0.1",
    control_port: int | None = None,
    api_key: str | None = None,
    viser_host: str | None = None,
) -> ViewerHandle:
    """Start the viewer on ``host:port`` (0: any free port) for the lab at ``api_base_url``.

    The control endpoint listens on ``control_port`` (default: ``port + 1``,
    or any free port when ``port`` is 0). viser itself listens on
    ``viser_host`` (default ``host``): a lab with auth on can pass
    ``"127.0.0.1"`` so that the picture is reached only through the lab's
    ``/viewer/`` proxy and its ticket (:mod:`declab.server.routes.viewer_proxy`).
    Returns at once; the viewer runs in background threads until
    :meth:`ViewerHandle.stop`.
    """
    server = viser.ViserServer(
        host=viser_host or host, port=port, label="DEC Lab 3D", verbose=False
    )
    viewer = Viewer(server, RunApi(api_base_url, api_key))
    if control_port is None:
        control_port = 0 if port == 0 else server.get_port() + 1
    control = ControlServer(host, control_port, viewer.state, viewer.update)
    control.start()
    viewer.start()
    return ViewerHandle(server=server, control=control, viewer=viewer, host=host)


class Viewer:
    """What the viewer shows, shared by every browser connected to it.

    Args:
        server: The viser server to draw in.
        api: The lab's REST API.
    """

    def __init__(self, server: viser.ViserServer, api: RunApi) -> None:
        self.server = server
        self.api = api
        self.lock = threading.RLock()
        self.replays: list[Replay] = []
        self.scenes: list[BodyScene] = []
        self.time = 0.0
        self.playing = False
        self.speed = 1.0
        self.live_job: str | None = None
        self.live_progress = 0.0
        self.live_state: str | None = None
        self.live_pose: dict[str, float] | None = None
        self.live_scene: BodyScene | None = None
        self._live_key: str | None = None
        self._live_models: dict[str, BodyModel] = {}
        self.status = "No run loaded. Pick one under Replay, or launch one."
        self._dirty = True
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._run_labels: dict[str, str] = {}
        self._launch_controls: dict[str, Any] = {}
        self._launch_initial: dict[str, Any] = {}
        self._launch_folder: viser.GuiFolderHandle | None = None
        self._preset_spec: dict[str, Any] | None = None
        self.preview: BodyScene | None = None
        #: Whether the lab requires API keys (``None``: not known yet).
        self.auth_required: bool | None = None
        self._access: dict[tuple[str, str], tuple[bool, float]] = {}
        self._refused = FailedAuthLimiter(MAX_REFUSED_KEYS_PER_MINUTE)
        #: The key of the user who chose the followed job (while it is followed).
        self._live_api_key: str | None = None
        self._setup_scene()
        self._setup_gui()

    # ------------------------------------------------------------ set-up
    def _setup_scene(self) -> None:
        scene = self.server.scene
        scene.set_up_direction("+z")
        scene.add_grid(
            "/floor",
            width=4.0,
            height=4.0,
            cell_size=0.1,
            section_size=0.5,
            position=(0.0, 0.0, -0.12),
        )
        cam = self.server.initial_camera
        cam.fov = np.deg2rad(50.0)
        cam.position = (1.0, -3.4, 1.15)
        cam.look_at = (0.1, 0.0, 0.8)
        self.server.gui.configure_theme(
            control_width="small", show_share_button=False, brand_color=(28, 100, 200)
        )
        # Embedded in the dashboard the panel would cover the body: start it
        # minimized (one click opens it); the dashboard has its own scrubber.
        self.server.gui.main_panel.minimize()
        self._show_preview()

    def _show_preview(self) -> None:
        """The default humanoid standing upright, until a run is loaded."""
        if self.preview is None:
            body = build_model(build_body(BodySpec()))
            self.preview = BodyScene(
                self.server,
                body.model,
                "preview",
                link_bodies=list(body.chain.link_names),
            )
        self.preview.set_visible(True)

    def _setup_gui(self) -> None:
        gui = self.server.gui
        self.status_md = gui.add_markdown(self.status)
        with gui.add_folder("Replay"):
            self.run_dropdown = gui.add_dropdown("Run", (_NONE,), initial_value=_NONE)
            self.refresh_button = gui.add_button("Refresh run list")
            self.ghosts_text = gui.add_text(
                "Ghosts", "", hint="more run ids, comma-separated: drawn semi-transparent"
            )
            self.time_slider = gui.add_slider("Time (s)", 0.0, 1.0, 0.01, 0.0)
            self.play_button = gui.add_button("Play")
            self.speed_dropdown = gui.add_dropdown("Speed", SPEEDS, initial_value="1")
            self.com_checkbox = gui.add_checkbox("Show COM", True)
        with gui.add_folder("Live", expand_by_default=False):
            self.job_text = gui.add_text("Job id", "", hint="job_... (from the dashboard's queue)")
            self.follow_button = gui.add_button("Follow job")
            self.live_bar = gui.add_progress_bar(0.0, visible=False)
        self._launch_parent = gui.add_folder("Launch", expand_by_default=False)
        with self._launch_parent:
            self.preset_dropdown = gui.add_dropdown("Preset", ("(loading)",))
            self.duration_number = gui.add_number("Duration (s)", 5.0, min=0.1, max=3600.0)
            self.launch_button = gui.add_button("Launch run")

        self.run_dropdown.on_update(self._on_run_picked)
        self.refresh_button.on_click(lambda _e: self.refresh_runs())
        self.ghosts_text.on_update(self._on_ghosts)
        self.time_slider.on_update(self._on_slider)
        self.play_button.on_click(self._on_play)
        self.speed_dropdown.on_update(self._on_speed)
        self.com_checkbox.on_update(lambda _e: self._mark_dirty())
        self.follow_button.on_click(self._on_follow)
        self.preset_dropdown.on_update(lambda _e: self._load_preset())
        self.launch_button.on_click(lambda _e: self._launch())

    def start(self) -> None:
        """Start the playback and live threads; fill the run and preset lists."""
        for target, name in ((self._play_loop, "playback"), (self._live_loop, "live")):
            thread = threading.Thread(target=target, name=f"declab-viewer-{name}", daemon=True)
            thread.start()
            self._threads.append(thread)
        threading.Thread(target=self._initial_lists, daemon=True).start()

    def close(self) -> None:
        """Stop the threads and the API client."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self.api.close()

    def _initial_lists(self) -> None:
        """Fill the run and preset lists once the lab server answers (it may start later)."""
        delay = 0.2
        while not self._stop.is_set():
            try:
                self.api.get("/api/health")
                break
            except httpx.HTTPError:
                self._stop.wait(delay)
                delay = min(2.0, delay * 1.5)
        if self.status.startswith("Lab server not reachable"):
            self.status = "No run loaded. Pick one under Replay, or launch one."
        try:
            needs_key = self._needs_key()
        except AccessDeniedError:
            needs_key = True
        if needs_key and not self.api.api_key:
            with self.lock:
                if not self.replays:
                    self.status = _NEEDS_KEY
            return  # the panel's lists need a key: the dashboard brings its user's
        self.refresh_runs()
        self._refresh_presets()

    # ------------------------------------------------------------ access
    def _needs_key(self) -> bool:
        """Whether the lab requires API keys (asked once, from ``/api/health``)."""
        if self.auth_required is None:
            try:
                health = self.api.get("/api/health")
            except (httpx.HTTPError, ValueError):
                raise AccessDeniedError(503, "the lab server is not reachable yet") from None
            self.auth_required = bool(health.get("auth", True))
        return self.auth_required

    def _caller_key(self, caller: Caller | None) -> str | None:
        """The key to act with for ``caller`` (``None``: an internal call or no auth).

        Raises :class:`AccessDeniedError` when the lab requires a key and the caller
        has none, or one the lab refuses."""
        if caller is None or not self._needs_key():
            return None
        wait = self._refused.retry_after(caller.address)
        if wait is not None:
            raise AccessDeniedError(429, f"too many refused API keys; retry in {wait:.0f} s", wait)
        if caller.key is None:
            raise AccessDeniedError(
                401, "this lab requires an API key: send the header Authorization: Bearer <key>"
            )
        if not looks_like_key(caller.key) or not self._may_read(caller, "/api/runs?limit=1"):
            self._refused.failed(caller.address)
            raise AccessDeniedError(401, "the lab refused this API key")
        return caller.key

    def _may_read(self, caller: Caller, path: str) -> bool:
        """Whether the lab lets ``caller``'s key read ``path`` (answers cached briefly)."""
        assert caller.key is not None
        digest = hashlib.sha256(caller.key.encode()).hexdigest()
        now = time.monotonic()
        cached = self._access.get((digest, path))
        if cached is not None and cached[1] > now:
            return cached[0]
        status = self.api.status_of(path, key=caller.key)
        if status == 401:
            self._refused.failed(caller.address)
            raise AccessDeniedError(401, "the lab refused this API key")
        if status == 429:
            raise AccessDeniedError(
                429, "the lab is limiting this viewer's requests; retry soon", 5.0
            )
        if status == 0 or status >= 500:
            raise AccessDeniedError(503, f"the lab server cannot check the key now (HTTP {status})")
        if len(self._access) > 10_000:
            self._access.clear()
        self._access[(digest, path)] = (status == 200, now + ACCESS_CACHE_S)
        return status == 200

    # ------------------------------------------------------------- state
    def state(self, caller: Caller | None = None) -> dict[str, Any]:
        """The viewer's state as the control endpoint answers it.

        For a ``caller`` of a lab with auth on, only the runs (and the followed
        job) its key may read are named; :class:`AccessDeniedError` without a valid key.
        """
        key = self._caller_key(caller)
        full = self._state()
        if key is None or caller is None:
            return full
        shown = full["runs"]
        readable = [r for r in shown if self._may_read(caller, f"/api/runs/{r}")]
        if readable[:1] != shown[:1]:  # the primary run is not this user's to read
            full.update(duration=0.0, status="The 3D view shows a run you may not read.")
        full["runs"] = readable if readable[:1] == shown[:1] else []
        job = full["live_job"]
        if job is not None and not self._may_read(caller, f"/api/jobs/{job}"):
            full.update(live_job=None, live_state=None, live_progress=0.0)
        return full

    def _state(self) -> dict[str, Any]:
        with self.lock:
            return {
                "runs": [r.run_id for r in self.replays],
                "time": self.time,
                "duration": self.replays[0].duration if self.replays else 0.0,
                "playing": self.playing,
                "speed": self.speed,
                "live_job": self.live_job,
                "live_state": self.live_state,
                "live_progress": self.live_progress,
                "status": self.status,
            }

    def update(self, change: dict[str, Any], caller: Caller | None = None) -> dict[str, Any]:
        """Apply a state change (see :mod:`declab.viewer.control`); returns the new state.

        ``caller``: who asks (``None``: the viewer's own panel). With auth on,
        runs are loaded, and a followed job polled, with the caller's key.

        Raises ``ValueError`` for malformed values or runs that cannot be loaded,
        :class:`AccessDeniedError` for a missing or refused key.
        """
        unknown = set(change) - {"runs", "time", "playing", "speed", "live_job"}
        if unknown:
            raise ValueError(f"unknown fields {sorted(unknown)}")
        key = self._caller_key(caller)
        if "runs" in change:
            runs = change["runs"]
            if not isinstance(runs, list) or not all(isinstance(r, str) for r in runs):
                raise ValueError("runs must be a list of run ids")
            if key is not None and caller is not None:
                for run_id in runs[: len(PALETTE)]:
                    if not self._may_read(caller, f"/api/runs/{run_id}"):
                        raise ValueError(f"cannot load run {run_id}: not found for your key")
            self.show_runs(runs[: len(PALETTE)], key=key)
        with self.lock:
            if "speed" in change:
                speed = _number(change["speed"], "speed")
                if not 0.01 <= speed <= 100:
                    raise ValueError("speed must lie in [0.01, 100]")
                self.speed = speed
            if "time" in change:
                self.seek(_number(change["time"], "time"))
            if "playing" in change:
                self.playing = bool(change["playing"]) and bool(self.replays)
                if self.playing and self.replays and self.time >= self.replays[0].duration:
                    self.time = 0.0
                self.play_button.label = "Pause" if self.playing else "Play"
            if "live_job" in change:
                job = change["live_job"]
                if job is not None and not isinstance(job, str):
                    raise ValueError("live_job must be a job id or null")
                if job != self.live_job:
                    self.end_live()
                self.live_job, self.live_state, self.live_progress = job, None, 0.0
                self._live_api_key = key if job is not None else None
                self.live_bar.visible = job is not None
        return self.state(caller)

    def seek(self, t: float) -> None:
        """Show time ``t`` (s), clamped to the primary run."""
        with self.lock:
            end = self.replays[0].duration if self.replays else 0.0
            self.time = min(max(float(t), 0.0), end)
            self._mark_dirty()

    def _mark_dirty(self) -> None:
        self._dirty = True

    # -------------------------------------------------------------- runs
    def show_runs(self, run_ids: list[str], *, key: str | None = None) -> None:
        """Replay ``run_ids``: the first solid, the others as ghosts (loads
        through the API, as the user of ``key``)."""
        current = {r.run_id: r for r in self.replays}
        loaded = []
        for run_id in run_ids:
            replay = current.get(run_id)
            if replay is None:
                try:
                    replay = self.api.load_replay(run_id, key=key)
                except httpx.HTTPStatusError as exc:
                    code = exc.response.status_code
                    if code == 401:
                        raise AccessDeniedError(401, "the lab refused this API key") from None
                    if code == 403:
                        raise AccessDeniedError(403, f"run {run_id} is not yours to read") from None
                    raise ValueError(f"cannot load run {run_id}: HTTP {code}") from None
                except (httpx.HTTPError, KeyError, ValueError) as exc:
                    raise ValueError(f"cannot load run {run_id}: {exc}") from None
            loaded.append(replay)
        with self.lock:
            for scene in self.scenes:
                scene.remove()
            self.replays = loaded
            self.scenes = [self._scene_for(i, r) for i, r in enumerate(loaded)]
            if self.live_scene is not None:  # the live body stays the only one shown
                for scene in self.scenes:
                    scene.set_visible(False)
            if loaded and self.preview is not None:
                self.preview.set_visible(False)
            elif not loaded:
                self._show_preview()
            duration = loaded[0].duration if loaded else 0.0
            self.time_slider.max = max(duration, 0.01)
            self.time = min(self.time, duration)
            if not loaded:
                self.playing = False
            primary = loaded[0] if loaded else None
            self.status = (
                f"**{primary.spec.name}** · {primary.outcome} · {primary.duration:.1f} s"
                + (f" · {len(loaded) - 1} ghost(s)" if len(loaded) > 1 else "")
                if primary
                else "No run loaded."
            )
            self._sync_run_widgets()
            self._mark_dirty()

    def _scene_for(self, index: int, replay: Replay) -> BodyScene:
        push = replay.push
        return BodyScene(
            self.server,
            replay.body.model,
            "run" if index == 0 else f"ghost_{index}",
            opacity=None if index == 0 else GHOST_OPACITY,
            tint=None if index == 0 else PALETTE[index % len(PALETTE)],
            link_bodies=list(replay.body.chain.link_names),
            push_link=push.link if push else None,
            push_height_m=push.height_m if push else 0.0,
        )

    def _sync_run_widgets(self) -> None:
        ids = [r.run_id for r in self.replays]
        if ids:
            label = self._label_for(ids[0])
            if label not in self.run_dropdown.options:
                self.run_dropdown.options = (*self.run_dropdown.options, label)
            _assign(self.run_dropdown, label)
        ghosts = ", ".join(ids[1:])
        if self.ghosts_text.value != ghosts:
            _assign(self.ghosts_text, ghosts)

    def _label_for(self, run_id: str) -> str:
        for label, rid in self._run_labels.items():
            if rid == run_id:
                return label
        label = run_id
        self._run_labels[label] = run_id
        return label

    def refresh_runs(self) -> None:
        """Reload the newest runs into the Run dropdown."""
        try:
            runs = self.api.recent_runs()
        except httpx.HTTPStatusError as exc:
            if exc.response.status_code == 401:
                self.status = _NEEDS_KEY
            else:
                self.status = f"Run list unavailable: HTTP {exc.response.status_code}"
            return
        except httpx.HTTPError as exc:
            self.status = f"Lab server not reachable: {exc}"
            return
        labels = {f"{r['name']} · {r['run_id'][4:12]} ({r['outcome']})": r["run_id"] for r in runs}
        with self.lock:
            self._run_labels = labels
            current = [r.run_id for r in self.replays]
            self.run_dropdown.options = (_NONE, *labels)
            if current:
                self._sync_run_widgets()

    def _on_run_picked(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        run_id = self._run_labels.get(self.run_dropdown.value)
        ghosts = [r.run_id for r in self.replays[1:]]
        self._try(lambda: self.show_runs([run_id, *ghosts] if run_id else []))

    def _on_ghosts(self, event: viser.GuiEvent) -> None:
        if event.client is None or not self.replays:
            return
        ghosts = [g.strip() for g in self.ghosts_text.value.split(",") if g.strip()]
        self._try(lambda: self.show_runs([self.replays[0].run_id, *ghosts]))

    def _on_play(self, _event: viser.GuiEvent) -> None:
        self.update({"playing": not self.playing})

    def _on_speed(self, event: viser.GuiEvent) -> None:
        if event.client is not None:
            self.update({"speed": float(self.speed_dropdown.value)})

    def _on_follow(self, _event: viser.GuiEvent) -> None:
        self.update({"live_job": self.job_text.value.strip() or None})

    def _on_slider(self, event: viser.GuiEvent) -> None:
        if event.client is not None:
            self.seek(float(self.time_slider.value))

    def _try(self, action: Any) -> None:
        try:
            action()
        except AccessDeniedError as exc:
            self.status = f"⚠ {exc.detail}" if self.api.api_key else _NEEDS_KEY
            self.status_md.content = self.status
        except ValueError as exc:
            self.status = f"⚠ {exc}"
            self.status_md.content = self.status

    # ---------------------------------------------------------- playback
    def _play_loop(self) -> None:
        last = time.monotonic()
        last_status = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            with self.lock:
                if self.playing and self.replays:
                    self.time += (now - last) * self.speed
                    if self.time >= self.replays[0].duration:
                        self.time = self.replays[0].duration
                        self.playing = False
                        self.play_button.label = "Play"
                    self._dirty = True
                if self._dirty:
                    self._dirty = False
                    self._render()
                if now - last_status > 0.2:
                    last_status = now
                    self.status_md.content = self._status_text()
            last = now
            self._stop.wait(FRAME_S)

    def _render(self) -> None:
        show_com = bool(self.com_checkbox.value)
        for replay, scene in zip(self.replays, self.scenes, strict=True):
            scene.set_qpos(replay.qpos_at(self.time), replay.push_at(self.time))
            for node in (scene.com, scene.com_line, scene.com_foot):
                node.visible = show_com
        if abs(float(self.time_slider.value) - self.time) > 1e-6:
            _assign(self.time_slider, round(self.time, 3))

    def _status_text(self) -> str:
        lines = [self.status]
        if self.replays:
            r = self.replays[0]
            tilt_deg = float(np.degrees(r.qpos_at(self.time)[int(r.body.support_qpos[1])]))
            lines.append(
                f"t = {self.time:.2f} s · support tilt {tilt_deg:+.2f}° (toes down +)"
                + (f" · push {r.push_at(self.time):+.0f} N" if r.push else "")
            )
        if self.live_job:
            pose = self.live_pose
            lines.append(
                f"Following `{self.live_job[:16]}…`: {self.live_state or '…'} "
                f"{100 * self.live_progress:.0f} %"
                + (
                    f" · t = {pose['time']:.2f} s · support tilt "
                    f"{float(np.degrees(pose['support_tilt'])):+.2f}°"
                    if pose and "time" in pose and "support_tilt" in pose
                    else ""
                )
            )
        return "  \n".join(lines)

    # -------------------------------------------------------------- live
    def _live_model(self, body: dict[str, Any] | None) -> tuple[str, BodyModel]:
        """The model a followed job's pose is drawn with (its spec's body; cached)."""
        key = json.dumps(body or {}, sort_keys=True)
        model = self._live_models.get(key)
        if model is None:
            model = build_model(build_body(BodySpec.model_validate(body or {})))
            self._live_models[key] = model
        return key, model

    def show_live_pose(self, pose: dict[str, float], body: dict[str, Any] | None = None) -> None:
        """Draw the body at a running job's latest ``pose`` (``/api/jobs/{id}/latest``).

        ``body`` is the job spec's body section (default: the default body).
        The live body replaces whatever is shown until :meth:`end_live`.

        Raises:
            ValueError: The pose does not fit the model (see :func:`pose_qpos`).
        """
        key, model = self._live_model(body)
        qpos = pose_qpos(model, pose)
        with self.lock:
            if self.live_scene is not None and key != self._live_key:
                self.live_scene.remove()
                self.live_scene = None
            if self.live_scene is None:
                self.live_scene = BodyScene(
                    self.server, model.model, "live", link_bodies=list(model.chain.link_names)
                )
                self._live_key = key
                for scene in self.scenes:
                    scene.set_visible(False)
                if self.preview is not None:
                    self.preview.set_visible(False)
            self.live_pose = dict(pose)
            self.live_scene.set_qpos(qpos)
            show_com = bool(self.com_checkbox.value)
            for node in (self.live_scene.com, self.live_scene.com_line, self.live_scene.com_foot):
                node.visible = show_com

    def end_live(self) -> None:
        """Take the live body away and show the replayed runs (or the preview) again."""
        with self.lock:
            self.live_pose = None
            if self.live_scene is None:
                return
            self.live_scene.remove()
            self.live_scene, self._live_key = None, None
            for scene in self.scenes:
                scene.set_visible(True)
            if not self.scenes:
                self._show_preview()
            self._mark_dirty()

    def _live_loop(self) -> None:
        while not self._stop.wait(LIVE_POLL_S):
            job_id, key = self.live_job, self._live_api_key
            if job_id is None:
                continue
            try:
                latest = self.api.get(f"/api/jobs/{job_id}/latest", key=key)
                job = (
                    self.api.get(f"/api/jobs/{job_id}", key=key)
                    if latest["state"] in ("done", "failed", "cancelled")
                    else None
                )
            except httpx.HTTPError as exc:
                with self.lock:
                    self.live_state = f"unreachable ({exc})"
                continue
            with self.lock:
                if self.live_job != job_id:
                    continue
                self.live_state, self.live_progress = latest["state"], float(latest["progress"])
                _assign(self.live_bar, 100.0 * self.live_progress)
                if job is None and latest.get("pose"):
                    try:
                        self.show_live_pose(latest["pose"], latest.get("body"))
                    except ValueError as exc:
                        self.status = f"⚠ live pose: {exc}"
            if job is None:
                continue
            if job["state"] == "done":
                with self.lock:
                    self.live_job, self._live_api_key = None, None
                    self.live_bar.visible = False
                try:
                    self.show_runs([job["run_id"]], key=key)
                    self.end_live()
                    if not self.auth_required or self.api.api_key:
                        self.refresh_runs()
                    self.update({"time": 0.0, "playing": True})
                except (ValueError, AccessDeniedError) as exc:
                    self.end_live()
                    self.status = f"⚠ {exc}"
            else:
                with self.lock:
                    self.status = f"Job {job['state']}: {(job.get('error') or '').splitlines()[:1]}"
                    self.live_job, self._live_api_key = None, None
                    self.live_bar.visible = False
                    self.end_live()

    # ------------------------------------------------------------ launch
    def _refresh_presets(self) -> None:
        try:
            presets = [p["name"] for p in self.api.get("/api/presets")["items"]]
        except httpx.HTTPError:
            presets = []
        self.preset_dropdown.options = tuple(presets) or ("(none)",)
        if presets:
            _assign(self.preset_dropdown, presets[0])
            self._load_preset()

    def _load_preset(self) -> None:
        name = self.preset_dropdown.value
        try:
            spec = self.api.get(f"/api/presets/{name}")
        except httpx.HTTPError:
            return
        self._preset_spec = spec
        _assign(self.duration_number, float(min(spec.get("duration_s", 5.0), 10.0)))
        if self._launch_folder is not None:
            self._launch_folder.remove()
        layout = body_layout(spec.get("body", {}))
        modules = spec.get("controller", {}).get("modules", {})
        self._launch_controls, self._launch_initial = {}, {}
        gui = self.server.gui
        with self._launch_parent:
            self._launch_folder = gui.add_folder("Modules", expand_by_default=False)
        with self._launch_folder:
            for joint in layout["joints"]:
                given = modules.get(joint) or {}
                default = layout["modules"][joint]
                with gui.add_folder(joint.capitalize(), expand_by_default=False):
                    for key, label, hi in (
                        ("kp_mgh", "Kp (% of m·g·h)", 300.0),
                        ("kd_mgh", "Kd (% of m·g·h·s)", 200.0),
                        ("ki_mgh", "Ki (% of m·g·h/s)", 100.0),
                    ):
                        value = 100.0 * _pick(given.get(key), default[key])
                        self._control(f"{joint}.{key}", gui.add_slider(label, 0.0, hi, 0.5, value))
                    for est in ("tilt", "gravity", "acceleration", "contact"):
                        e_given = given.get(est) or {}
                        e_default = default[est]
                        unit = "deg/s" if est == "tilt" else "deg"
                        enabled = bool(_pick(e_given.get("enabled"), e_default["enabled"]))
                        gain = float(_pick(e_given.get("gain"), e_default["gain"]))
                        threshold = float(_pick(e_given.get("threshold"), e_default["threshold"]))
                        self._control(
                            f"{joint}.{est}.enabled", gui.add_checkbox(f"{est} on", enabled)
                        )
                        self._control(
                            f"{joint}.{est}.gain",
                            gui.add_slider(f"{est} gain", 0.0, 2.0, 0.01, gain),
                        )
                        self._control(
                            f"{joint}.{est}.threshold",
                            gui.add_number(f"{est} threshold ({unit})", threshold, min=0, max=90),
                        )

    def _control(self, key: str, handle: Any) -> None:
        self._launch_controls[key] = handle
        self._launch_initial[key] = handle.value

    def launch_spec(self) -> dict[str, Any] | None:
        """The preset's spec with the panel's duration and changed controls."""
        if self._preset_spec is None:
            return None
        spec = {**self._preset_spec, "duration_s": float(self.duration_number.value)}
        controller = dict(spec.get("controller") or {})
        modules = {j: dict(m or {}) for j, m in (controller.get("modules") or {}).items()}
        for key, handle in self._launch_controls.items():
            value = handle.value
            if value == self._launch_initial[key]:
                continue
            parts = key.split(".")
            module = modules.setdefault(parts[0], {})
            if len(parts) == 2:
                module[parts[1]] = float(value) / 100.0
            else:
                estimate = dict(module.get(parts[1]) or {})
                estimate[parts[2]] = value
                module[parts[1]] = estimate
        controller["modules"] = modules
        spec["controller"] = controller
        return spec

    def _launch(self) -> None:
        spec = self.launch_spec()
        if spec is None:
            return
        try:
            created = self.api.post("/api/runs", spec)
        except (httpx.HTTPError, ValueError) as exc:
            self.status = f"⚠ launch refused: {exc}"
            return
        self.status = f"Launched {spec.get('name', 'run')}."
        _assign(self.job_text, created["job_id"])
        self.update({"live_job": created["job_id"]})


def _assign(handle: Any, value: Any) -> None:
    """``handle.value = value`` (viser's asymmetric property, which mypy cannot type)."""
    handle.value = value


def _pick(value: Any, default: Any) -> Any:
    return default if value is None else value


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} must be a number")
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite")
    return float(value)


def _browser_host(host: str) -> str:
    return "127.0.0.1" if host in ("0.0.0.0", "", "::") else host
