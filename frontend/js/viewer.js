// The 3D viewer (viser) in an iframe, kept in sync with the plots.
//
// The viewer runs inside the lab server and is driven through the server's own
// routes, with the same auth as the API (backend/declab/server/routes/ui.py):
// POST /ui/viewer/state sets the runs shown, the time, play/pause; GET answers
// them. The dashboard posts the time its plot cursor points at, and polls the
// state while the viewer plays, to draw the viewer's time as a marker on every
// plot. Both go through api.js, so the user's API key travels in the
// Authorization header (never in the URL) and the lab's own rules decide what
// the viewer loads for this user.
//
// The picture comes through the lab server at /viewer/ (backend/declab/server/
// routes/viewer_proxy.py), which an iframe enters with a cookie: `ticket()`
// asks for a single-use ticket (POST /ui/viewer-ticket, the key in the header)
// first. /ui/config.json says whether a viewer runs beside this server.

import { ApiError, apiKey, get, post, request } from "./api.js";

const POLL_MS = 250;
/** Narrowest width (CSS px) the viewer's page is laid out at. Below 36em (576 px)
 * viser swaps its minimized floating panel for a phone "bottom sheet" that opens
 * expanded over the body; a narrower box shows the 600 px page scaled down. */
export const VIEWER_MIN_WIDTH = 600;
const SEND_MS = 80;

export class ViewerLink {
  /** @param {(state)=>void} onState  called with the viewer state while it changes */
  constructor(onState) {
    this.onState = onState;
    this.base = null;
    this.url = null;
    this.state = null;
    this._pendingTime = null;
    this._sendTimer = null;
    /** Whether a seek's post is out (:meth:`seek`). */
    this._sending = false;
    this._pollTimer = null;
  }

  /** Find the viewer; false if none runs beside this server. */
  async connect() {
    let config;
    try {
      config = await get("/ui/config.json");
    } catch {
      return false;
    }
    if (!config || !config.viewer_path || !config.viewer_state) return false;
    this.url = new URL(config.viewer_path, location.origin).href;
    this.base = config.viewer_state;
    this._poll();
    return true;
  }

  /**
   * Let this browser into /viewer/: with the user's key (header), the server
   * sets a single-use ticket cookie scoped to /viewer, which the iframe's first
   * request redeems for a viewer session. Nothing to do without a key (auth off,
   * or not entered yet: the iframe then says to enter it).
   */
  async ticket() {
    if (!this.available || !apiKey()) return false;
    try {
      await post("/ui/viewer-ticket");
      return true;
    } catch {
      return false;
    }
  }

  get available() {
    return this.base !== null;
  }

  async _fetch(method, body) {
    let payload;
    try {
      payload = await request(method, this.base, body);
    } catch (err) {
      if (err instanceof ApiError && err.status === 401) throw new Error(`${err.message} (enter your key in the dashboard to see runs in 3D)`);
      throw err;
    }
    this._setState(payload);
    return payload;
  }

  _setState(state) {
    const changed = JSON.stringify(state) !== JSON.stringify(this.state);
    this.state = state;
    if (changed) this.onState(state);
  }

  async _poll() {
    clearTimeout(this._pollTimer);
    if (!document.hidden && this.base) {
      try {
        await this._fetch("GET");
      } catch {
        /* the viewer went away; keep trying quietly */
      }
    }
    const fast = this.state && (this.state.playing || this.state.live_job);
    this._pollTimer = setTimeout(() => this._poll(), fast ? POLL_MS : POLL_MS * 4);
  }

  /** Show these runs (the first solid, the rest as ghosts) from time 0. */
  async show(runIds) {
    if (!this.available) return null;
    return this._fetch("POST", { runs: runIds, time: 0, playing: false });
  }

  async set(change) {
    if (!this.available) return null;
    return this._fetch("POST", change);
  }

  /**
   * Move the viewer to time t (s); throttled, the latest time wins. One time
   * is in flight at most: a move made while one is out is sent after its
   * answer, so two posts never race and an earlier time never lands last
   * (a cursor's time, then the scrubber's).
   */
  seek(t) {
    if (!this.available || (this.state && this.state.playing)) return;
    this._pendingTime = t;
    if (this._sendTimer || this._sending) return;
    this._sendTimer = setTimeout(() => this._sendTime(), SEND_MS);
  }

  async _sendTime() {
    this._sendTimer = null;
    this._sending = true;
    const time = this._pendingTime;
    try {
      await this._fetch("POST", { time });
    } catch {
      /* ignore: the next move sends again */
    } finally {
      this._sending = false;
    }
    if (this._pendingTime !== time) this._sendTimer = setTimeout(() => this._sendTime(), SEND_MS);
  }
}

/**
 * Keep the viewer's page at least VIEWER_MIN_WIDTH wide inside `stage`: in a
 * narrower stage (a 1024 px window, a phone) the iframe is laid out at that
 * width and scaled down to fit, so viser keeps its desktop layout with the
 * control panel minimized (one click opens it) and the body stays in view.
 * @param {HTMLElement} stage  the iframe's box (its CSS height is the view's)
 * @param {HTMLIFrameElement} frame
 */
export function fitViewerFrame(stage, frame) {
  const fit = () => {
    const width = stage.clientWidth;
    const height = stage.clientHeight;
    if (!width || !height) return;
    const scale = Math.min(1, width / VIEWER_MIN_WIDTH);
    frame.style.width = `${width / scale}px`;
    frame.style.height = `${height / scale}px`;
    frame.style.transform = scale < 1 ? `scale(${scale})` : "";
    stage.dataset.scale = scale.toFixed(3);
  };
  new ResizeObserver(fit).observe(stage);
  fit();
}
