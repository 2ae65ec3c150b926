// The Live sandbox panel: a real-time session of the experiment in the form
// (POST /api/live), its frames over a WebSocket (≥ 30 a second) plotted as the
// links' angles in space over the last 10 s, and the student's hands on it:
// the ankle gain, a push on the HAT, the platform tilt, speed, pause/resume,
// reset after a fall, and "Stop & keep" (POST /api/live/{id}/stop), which stores
// the session as an ordinary run with every change as a timed event.
import uPlot from "../vendor/uplot/uPlot.esm.js";
import { post } from "./api.js";
import { fmt, h, toast } from "./dom.js";

const WINDOW_S = 10;
const DEG = 180 / Math.PI;

export class LiveSandbox {
  /** `root`: the panel's element; `readSpec()`: the form's spec; `onRun(runId)`: open a stored run. */
  constructor(root, { readSpec, onRun }) {
    this.root = root;
    this.readSpec = readSpec;
    this.onRun = onRun;
    this.ws = null;
    this.sessionId = null;
    this.columns = [];
    this.data = [];
    this.plot = null;
    this.render();
  }

  render() {
    const button = (id, label, onclick, attrs = {}) =>
      h("button", { type: "button", class: "btn-small", id, onclick, ...attrs }, label);
    this.status = h("span", { class: "live-readout", role: "status", "aria-live": "polite" }, "not running");
    const slider = (id, label, min, max, step, value, send) => {
      const out = h("output", { for: id, class: "live-readout" }, String(value));
      const input = h("input", { type: "range", id, min, max, step, value, disabled: true });
      input.addEventListener("input", () => {
        out.textContent = input.value;
        send(Number(input.value));
      });
      return { input, el: h("label", { for: id }, label, input, out) };
    };
    this.kp = slider("live-kp", "Ankle gain kp (×mgh)", 0, 3, 0.05, 1, (v) => this.send({ set: { "controller.modules.ankle.kp_mgh": v } }));
    this.tilt = slider("live-tilt", "Platform tilt (°)", -10, 10, 0.5, 0, (v) => this.send({ support: { tilt_deg: v } }));
    this.speed = h(
      "select",
      { id: "live-speed", disabled: true, onchange: (e) => this.send({ speed: Number(e.target.value) }) },
      ...[0.25, 0.5, 1, 2, 4].map((s) => h("option", { value: s, selected: s === 1 }, `${s}×`)),
    );
    this.controls = [this.kp.input, this.tilt.input, this.speed];
    this.buttons = {
      start: button("live-start", "▶ Start live session", () => this.start()),
      pause: button("live-pause", "Pause", () => this.togglePause(), { disabled: true }),
      reset: button("live-reset", "Reset", () => this.send({ reset: true }), { disabled: true }),
      push: button("live-push", "Push HAT 80 N", () => this.send({ push: { link: "hat", force_n: 80, duration_s: 0.2 } }), { disabled: true }),
      stop: button("live-stop", "Stop & keep as run", () => this.stop(), { disabled: true }),
    };
    this.plotBox = h("div", { class: "live-plot", id: "live-plot" });
    this.root.replaceChildren(
      h(
        "div",
        { class: "live-panel" },
        h("p", { class: "note" }, "Runs the experiment on the left in real time. Change it while it runs; the body reacts from the next control step."),
        h("div", { class: "live-bar" }, ...Object.values(this.buttons), h("label", { for: "live-speed" }, "Speed", this.speed), this.status),
        h("div", { class: "live-controls" }, this.kp.el, this.tilt.el),
        this.plotBox,
      ),
    );
  }

  async start() {
    if (this.ws) return;
    let created;
    try {
      created = await post("/api/live", this.readSpec());
    } catch (err) {
      toast(`Live session: ${err.message}`, "error");
      return;
    }
    this.sessionId = created.session_id;
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    this.ws = new WebSocket(`${scheme}://${location.host}${created.socket}`);
    this.ws.onmessage = (e) => this.receive(JSON.parse(e.data));
    this.ws.onclose = () => this.ended();
    this.paused = false;
    this.enable(true);
  }

  send(message) {
    if (this.ws && this.ws.readyState === WebSocket.OPEN) this.ws.send(JSON.stringify(message));
  }

  togglePause() {
    this.paused = !this.paused;
    this.send(this.paused ? { pause: true } : { resume: true });
    this.buttons.pause.textContent = this.paused ? "Resume" : "Pause";
  }

  receive(msg) {
    if (msg.type === "error") {
      toast(msg.detail, "error");
      return;
    }
    if (msg.type !== "frame") return;
    if (!this.columns.length) this.setupPlot(msg);
    const t = msg.time;
    this.data[0].push(t);
    this.columns.forEach((c, i) => this.data[i + 1].push(msg[c] * DEG));
    while (this.data[0].length && this.data[0][0] < t - WINDOW_S) this.data.forEach((a) => a.shift());
    this.plot.setData(this.data);
    this.status.textContent = `${msg.status}${msg.paused ? " (paused)" : ""} · t = ${fmt(t, 2)} s · ${msg.speed}×`;
  }

  setupPlot(frame) {
    this.columns = Object.keys(frame).filter((k) => k.endsWith("_angle_space"));
    this.data = [[], ...this.columns.map(() => [])];
    const colors = ["#4dabf7", "#69db7c", "#ffa94d", "#da77f2", "#ff8787", "#ffd43b"];
    this.plot = new uPlot(
      {
        width: Math.max(320, this.plotBox.clientWidth || 600),
        height: 240,
        scales: { x: { time: false } },
        axes: [{ label: "time (s)" }, { label: "angle in space (°)" }],
        series: [{ label: "t (s)" }, ...this.columns.map((c, i) => ({ label: c.replace("_angle_space", ""), stroke: colors[i % colors.length] }))],
      },
      this.data,
      this.plotBox,
    );
  }

  async stop() {
    if (!this.sessionId) return;
    try {
      const stopped = await post(`/api/live/${this.sessionId}/stop`, {});
      toast(`Live session kept as run ${stopped.run_id} (${fmt(stopped.duration_s, 1)} s, ${stopped.events} changes)`);
      this.onRun(stopped.run_id);
    } catch (err) {
      toast(`Stopping the live session: ${err.message}`, "error");
    }
    this.ws?.close();
  }

  ended() {
    this.ws = null;
    this.sessionId = null;
    this.columns = [];
    this.plot?.destroy();
    this.plot = null;
    this.status.textContent = "not running";
    this.buttons.pause.textContent = "Pause";
    this.enable(false);
  }

  enable(on) {
    this.buttons.start.disabled = on;
    for (const key of ["pause", "reset", "push", "stop"]) this.buttons[key].disabled = !on;
    this.controls.forEach((c) => (c.disabled = !on));
  }
}

export function mountLive(root, opts) {
  return root ? new LiveSandbox(root, opts) : null;
}
