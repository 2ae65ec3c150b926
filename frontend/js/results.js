// One run's results: what it was, how it ended, its sway metrics, its time
// traces (platform, segments in space, COM, joint angles, torques by source,
// estimates against true values, push force) and the Bode plot.

import { download, get, saveBlob } from "./api.js";
import { seriesColor } from "./colors.js";
import { fmt, h, timeAgo, toast } from "./dom.js";
import { likenessBand } from "./likeness.js";
import { bodePlots, toFloat64, TracePlot } from "./plots.js";
import { annotationPanel } from "./annotations.js";
import { columnUnit, metricDisplay } from "./units.js";
import { awaitRecord, loadPreview, takeEarlyPreview } from "./run_preview.js";

export { decodePreview, fetchEarlyPreview, loadPreview } from "./run_preview.js";

/** Samples fetched per trace group from `/traces` (older servers without `/preview`). */
export const TRACE_POINTS = 15000;

/** The trace groups the dashboard draws, in order (the column schema's `group`). */
const GROUPS = [
  { id: "platform", title: "Platform: tilt and translation" },
  { id: "segments", title: "Segments in space (+ leans forward)" },
  { id: "roll", title: "Segments' roll in space (frontal, + to the right)" },
  { id: "com", title: "Body COM and centre of pressure" },
  { id: "loads", title: "Load on each foot" },
  { id: "joints", title: "Joint angles and set points" },
  { id: "torques", title: "Torques by source", pick: true },
  { id: "estimates", title: "Estimates and true values", pick: true },
  { id: "push", title: "Push force" },
];

/**
 * The trace groups a run's columns allow: [{id, title, columns, dashed, pick?}],
 * each column placed by the column schema (`schema[col].group`, `.joint`); the
 * torque and estimate groups show one joint (`joint`, else the first).
 */
export function traceGroups(columns, joint, schema) {
  const meta = (c) => schema?.[c] || {};
  const dashed = (c) => Boolean(meta(c).dashed);
  // The modules first (those with estimates), then any other joint with torques.
  const joints = [...new Set(["estimates", "torques"].flatMap((id) => columns.filter((c) => meta(c).group === id).map((c) => meta(c).joint)))];
  const j = joints.includes(joint) ? joint : joints[0];
  const groups = GROUPS.map((g) => {
    const mine = columns.filter((c) => meta(c).group === g.id && (!g.pick || meta(c).joint === j));
    if (!g.pick) return { ...g, columns: mine, dashed };
    return { ...g, title: `${g.title}: ${j}`, columns: mine, dashed, pick: { joints, joint: j } };
  });
  return groups.filter((g) => g.columns.length);
}

const flat = (values) => values.every((v) => v === null || v === 0);

/**
 * The columns worth drawing: a platform degree of freedom whose command is
 * zero throughout is left out (its tracking error is noise), and so are
 * signals that are exactly zero (an estimate that is off), unless nothing
 * else is left. A command and its signal are paired by the schema (`pair`, `role`).
 */
export function visibleColumns(columns, data, schema) {
  const meta = (c) => schema?.[c] || {};
  const commandOf = {};
  for (const c of columns) if (meta(c).role === "command") commandOf[meta(c).pair] = c;
  let keep = columns.filter((c) => {
    const dof = meta(c).role === "command" ? meta(c).pair : c;
    const cmd = data[commandOf[dof]];
    return !(dof in commandOf) || !cmd || !flat(cmd);
  });
  const nonzero = keep.filter((c) => !flat(data[c]));
  if (nonzero.length) keep = nonzero;
  return keep.length ? keep : columns.slice(0, 1);
}

/** Whether the platform stands still: every command (or, without one, the signal) is zero. */
export function platformStill(columns, data, schema) {
  const commands = columns.filter((c) => schema?.[c]?.role === "command");
  const look = commands.length ? commands : columns;
  return look.every((c) => !data[c] || flat(data[c]));
}

/** CSV of a traces answer in display units, a header "label (unit)" per column. */
export function displayCsv(traces) {
  const cols = traces.columns.filter((c) => c !== "run_id");
  const units = cols.map((c) => columnUnit(c, traces.schema));
  const head = cols.map((c, i) => `${c} (${units[i].unit || "1"})`);
  const lines = [head.join(",")];
  const n = traces.data[cols[0]]?.length || 0;
  const scaled = cols.map((c, i) => traces.data[c].map((v) => (v === null || typeof v !== "number" ? "" : units[i].scale === 1 ? v : Number((v * units[i].scale).toPrecision(10)))));
  for (let k = 0; k < n; k++) lines.push(scaled.map((col) => col[k]).join(","));
  return lines.join("\n") + "\n";
}

export class ResultsView {
  /**
   * @param {HTMLElement} root
   * @param {{viewer: import("./viewer.js").ViewerLink, onCompare:(id)=>void, onLoadSpec:(spec)=>void}} o
   */
  constructor(root, { viewer, onCompare, onLoadSpec, onOpened }) {
    this.root = root;
    this.onOpened = onOpened || (() => {});
    this.viewer = viewer;
    this.onCompare = onCompare;
    this.onLoadSpec = onLoadSpec;
    this.plots = [];
    /** Plots of the last run, by signature, that the next drawing may reuse (:meth:`_clear`). */
    this.spare = new Map();
    /** Jobs the queue saw end, by run id (:meth:`jobEnded`). */
    this.ended = new Map();
    this._wake = null;
    this.runId = null;
    this.joint = null;
    this.marker = null;
    /** The shown cards' width (px) as open() found it (0: measure the new ones). */
    this.knownWidth = 0;
  }

  async open(runId) {
    this.runId = runId;
    // The shown run's cards are laid out already (the last frame): their width,
    // read now, spares the new cards a forced layout of their own (:meth:`_drawTraces`).
    const shown = this.root.querySelector("#trace-cards .plot");
    this.knownWidth = shown ? shown.clientWidth : 0;
    this._clear();
    this.root.replaceChildren(h("p", { class: "hint" }, "Loading the run…"));
    let record, preview, columns, schema;
    try {
      // One binary request draws every plot; /traces only where no preview exists.
      // A run still being stored has no record yet, but its worker's preview.
      // The queue's early look (a run still being stored) draws at once, without
      // waiting for the catalog's 404: the record follows (awaitRecord below).
      const fresh = takeEarlyPreview(runId);
      const missing = (err) => (err.status === 404 ? err : Promise.reject(err));
      [record, preview] = fresh ? [null, fresh] : await Promise.all([get(`/api/runs/${runId}`).catch(missing), loadPreview(runId)]);
      if (record instanceof Error) {
        if (!preview) throw record;
        record = null;
      }
      const head = preview || (await get(`/api/runs/${runId}/traces`, { max_points: 2 }));
      [columns, schema] = [head.columns, head.schema || {}];
    } catch (err) {
      if (this.runId !== runId) return;
      this._dropSpare();
      this.root.replaceChildren(h("p", { class: "error" }, `Cannot open ${runId}: ${err.message}`));
      return;
    }
    if (this.runId !== runId) return;
    this.record = record;
    this.preview = preview;
    this.columns = columns;
    this.schema = schema;
    const header = record ? this._header(record) : this._storingHeader(runId);
    const bode = h("section", { class: "card", "aria-labelledby": "bode-title" }, h("h3", { id: "bode-title" }, "Frequency response (Bode)"), h("div", { id: "bode" }));
    this.root.replaceChildren(
      header,
      h("p", { class: "hint", id: "trace-source" }, this._sourceNote(preview, record || preview)),
      h("div", { class: "cards", id: "trace-cards", "data-source": preview ? "preview" : "traces" }),
      bode,
    );
    if (record) {
      this.onOpened(record);
      this.root.append(this._metrics(record));
      await this._drawTraces();
    } else {
      // Plot now; the header, metrics and Bode plot once the run is in the catalog.
      await this._drawTraces();
      try {
        record = await awaitRecord(runId, () => this.runId === runId, { pause: (ms) => this._pause(ms), failed: () => this._failure(runId), done: () => this.ended.get(runId)?.state === "done" });
      } catch (err) {
        if (this.runId !== runId) return;
        // Simulated (its preview is plotted) but never stored: no record, metrics or Bode plot.
        header.replaceWith(this._notStoredHeader(runId, err.message));
        bode.remove();
        return;
      }
      if (!record || this.runId !== runId) return;
      this.record = record;
      this.onOpened(record);
      header.replaceWith(this._header(record));
      this.root.append(this._metrics(record));
    }
    this._drawBode();
    if (this.viewer.available) this.viewer.show([runId]).catch((err) => toast(`3D viewer: ${err.message}`, "error"));
  }

  /**
   * The queue saw the job of a run end (main.js). A run shown from its preview
   * asks for its record at once (its file is stored), or, where the job did
   * not end done, says so instead of waiting for a record that never comes.
   */
  jobEnded(job) {
    if (!job.run_id) return;
    this.ended.set(job.run_id, job);
    if (this.ended.size > 100) this.ended.delete(this.ended.keys().next().value); // the oldest
    if (job.run_id === this.runId && this._wake) this._wake();
  }

  /** Why run `runId` will never be stored (its job ended without being done), or "". */
  _failure(runId) {
    const job = this.ended.get(runId);
    if (!job || job.state === "done") return "";
    return `its job ${job.state === "cancelled" ? "was cancelled" : job.state}${job.error ? `: ${job.error.split("\n")[0]}` : ""}`;
  }

  /** Wait `ms`, or less where :meth:`jobEnded` wakes it. */
  _pause(ms) {
    return new Promise((resolve) => {
      const wake = () => {
        clearTimeout(timer);
        if (this._wake === wake) this._wake = null;
        resolve();
      };
      const timer = setTimeout(wake, ms);
      this._wake = wake;
    });
  }

  /** The header of a run whose file is still being written (no record yet). */
  _storingHeader(runId) {
    return h(
      "header",
      { class: "run-header card", "data-storing": "1" },
      h("div", {}, h("h2", { id: "run-title" }, "Storing the run…"), h("p", { class: "hint" }, "Plotted from its preview; the metrics follow. ", h("code", {}, runId))),
    );
  }

  /** The header of a run plotted from its preview whose file was not stored (`why`: its job's end). */
  _notStoredHeader(runId, why) {
    return h(
      "header",
      { class: "run-header card", "data-not-stored": "1" },
      h("div", {}, h("h2", { id: "run-title" }, "Run not stored ", h("span", { class: "badge badge-failed" }, "not stored")), h("p", { class: "error" }, `The plots show its preview; the run itself was not stored: ${why}. `, h("code", {}, runId))),
    );
  }

  _sourceNote(preview, record) {
    if (preview && preview.every > 1) {
      return `Plots show one sample in ${preview.every} (${preview.data.time.length} of ${preview.n_samples}); the CSV and Parquet downloads have them all.`;
    }
    if (preview) return `Plots show all ${preview.n_samples} samples.`;
    return `Plots show up to ${TRACE_POINTS} of ${record.n_samples ?? "the"} samples per trace.`;
  }

  _header(r) {
    const outcome = h("span", { class: `badge badge-${r.outcome}` }, r.outcome + (r.fall_time ? ` at ${fmt(r.fall_time)} s` : ""));
    const dl = (fmtName) => async () => {
      try {
        await download(`/api/runs/${r.run_id}/traces?format=${fmtName}`, `${r.name}-${r.run_id.slice(4, 12)}${fmtName === "csv" ? "-si" : ""}.${fmtName}`);
      } catch (err) {
        toast(err.message, "error");
      }
    };
    return h(
      "header",
      { class: "run-header card" },
      h("div", {}, h("h2", { id: "run-title" }, r.name, " ", outcome), h("p", { class: "hint" }, `${r.protocol} · ${fmt(r.duration_s)} s · seed ${r.seed} · ${timeAgo(r.created_at)} · `, h("code", {}, r.run_id))),
      annotationPanel(r),
      h(
        "div",
        { class: "actions" },
        h("button", { type: "button", class: "btn-small", onclick: () => this.onCompare(r.run_id) }, "Add to compare"),
        h("button", { type: "button", class: "btn-small", onclick: () => this._loadSpec() }, "Edit as new experiment"),
        h("button", { type: "button", class: "btn-small", id: "csv-display", title: "Every column in the units this page shows (deg, cm), with the unit in the header", onclick: () => this.exportCsv() }, "CSV (deg, cm)"),
        h("button", { type: "button", class: "btn-small", id: "csv-si", title: "Every column in SI units (rad, m), as stored", onclick: dl("csv") }, "CSV (SI)"),
        h("button", { type: "button", class: "btn-small", onclick: dl("parquet") }, "Parquet"),
      ),
    );
  }

  /** The whole run as CSV in display units, a units header ("hat angle space (deg)"). */
  async exportCsv() {
    try {
      const traces = await get(`/api/runs/${this.runId}/traces`);
      const blob = new Blob([displayCsv(traces)], { type: "text/csv" });
      saveBlob(blob, `${this.record.name}-${this.runId.slice(4, 12)}.csv`);
    } catch (err) {
      toast(`CSV export failed: ${err.message}`, "error");
    }
  }

  async _loadSpec() {
    try {
      this.onLoadSpec(await get(`/api/runs/${this.runId}/spec`));
    } catch (err) {
      toast(err.message, "error");
    }
  }

  _metrics(r) {
    const keys = Object.keys(r.metrics).filter((k) => !["n_samples"].includes(k));
    const rows = keys.map((k) => {
      const m = metricDisplay(k, r.metrics[k]);
      return h("tr", {}, h("th", { scope: "row" }, m.label), h("td", {}, fmt(m.value)), h("td", { class: "unit" }, m.unit));
    });
    return h(
      "section",
      { class: "card", "aria-labelledby": "metrics-title" },
      h("h3", { id: "metrics-title" }, "Sway metrics"),
      rows.length
        ? h("table", { class: "metrics" }, h("thead", {}, h("tr", {}, h("th", {}, "metric"), h("th", {}, "value"), h("th", {}, "unit"))), h("tbody", {}, rows))
        : h("p", { class: "hint" }, "No metrics recorded for this run."),
    );
  }

  async _drawTraces() {
    const box = this.root.querySelector("#trace-cards");
    const groups = traceGroups(this.columns, this.joint, this.schema);
    const runId = this.runId;
    const cards = groups.map((g) => {
      const plot = h("div", { class: "plot", "data-group": g.id });
      return { g, plot, card: h("section", { class: "card trace-card", "aria-label": g.title }, this._groupHead(g), plot) };
    });
    box.append(...cards.map((c) => c.card));
    // One width for every plot (the cards share one column): the last run's cards'
    // where open() read it, else one layout, not one per plot.
    const width = this.knownWidth || (cards.length ? cards[0].plot.clientWidth : 0);
    this.knownWidth = 0;
    const draw = (g, plot, traces) => {
      try {
        this._plotGroup(g, plot, traces, width);
      } catch (err) {
        plot.replaceChildren(h("p", { class: "error" }, err.message));
      }
    };
    if (this.preview) {
      for (const { g, plot } of cards) draw(g, plot, this.preview);
      this._dropSpare();
      return;
    }
    await Promise.all(
      cards.map(async ({ g, plot }) => {
        let traces;
        try {
          traces = await get(`/api/runs/${runId}/traces`, { columns: g.columns.join(","), max_points: TRACE_POINTS });
        } catch (err) {
          plot.replaceChildren(h("p", { class: "error" }, err.message));
          return;
        }
        if (this.runId === runId) draw(g, plot, traces);
      }),
    );
    if (this.runId === runId) this._dropSpare();
  }

  /** Destroy the last run's plots that this drawing did not reuse. */
  _dropSpare() {
    for (const p of this.spare.values()) p.destroy();
    this.spare.clear();
  }

  _groupHead(g) {
    if (!g.pick) return null;
    const id = `pick-${g.id}`;
    const sel = h(
      "select",
      { id, onchange: (e) => this._pickJoint(e.target.value) },
      g.pick.joints.map((j) => h("option", { value: j, selected: j === g.pick.joint }, j)),
    );
    return h("div", { class: "group-head" }, h("label", { for: id }, "Joint "), sel);
  }

  async _pickJoint(joint) {
    this.joint = joint;
    this._clear();
    this.root.querySelector("#trace-cards").replaceChildren();
    await this._drawTraces();
  }

  /** Draw group `g` into `container` from a preview or `/traces` answer; `width` (px) as measured for every card. */
  _plotGroup(g, container, traces, width) {
    const data = traces.data;
    const schema = this.schema;
    if (g.id === "platform" && platformStill(g.columns, data, schema)) {
      // A platform that does not move: a flat line at 0 with ticks all "0" says nothing.
      container.replaceChildren(h("p", { class: "hint platform-still" }, "The platform does not move in this run (no tilt or translation stimulus)."));
      return;
    }
    g = { ...g, columns: visibleColumns(g.columns, data, schema) };
    // One colour per signal: a command, set point or true value shares its signal's (schema `pair`).
    const colorKey = (c) => schema?.[c]?.pair ?? c;
    const keyIndex = [...new Set(g.columns.map(colorKey))];
    const series = g.columns.map((c) => {
      const u = columnUnit(c, schema);
      return {
        label: u.label,
        unit: u.unit,
        color: seriesColor(keyIndex.indexOf(colorKey(c))),
        dash: g.dashed && g.dashed(c) ? [6, 4] : undefined,
        values: toFloat64(data[c], u.scale),
      };
    });
    const o = { title: g.title, x: data.time, series, width, syncKey: "run", onHover: (t) => this.viewer.seek(t) };
    // The last run's plot of this look, if it had one, shows this run's arrays (no new chart).
    const key = TracePlot.signature(o);
    let plot = this.spare.get(key);
    if (plot) {
      this.spare.delete(key);
      plot.show(container, o.x, series.map((s) => s.values), width);
    } else plot = new TracePlot(container, o);
    plot.setMarker(this.marker);
    this.plots.push(plot);
    container.dataset.points = String(plot.drawnPoints);
    container.dataset.samples = String(data.time.length);
  }

  async _drawBode() {
    const box = this.root.querySelector("#bode");
    const runId = this.runId;
    let ref, frf;
    try {
      frf = await get(`/api/runs/${runId}/frf`);
      // The human reference of the run's own vision condition (eyes closed or open).
      const vision = (frf.human_likeness && frf.human_likeness.vision) || "closed";
      ref = await get(`/ui/reference-frf?vision=${encodeURIComponent(vision)}`);
    } catch (err) {
      box.replaceChildren(h("p", { class: "error" }, err.message));
      return;
    }
    if (this.runId !== runId) return;
    // The run's own FRFs: every PRTS stimulus, every segment, binned to the lab frequencies.
    const curves = [];
    frf.frf.forEach((entry, k) => {
      Object.entries(entry.segments).forEach(([segment, seg], i) => {
        curves.push({
          label: `${segment} / ${entry.input}`,
          gainUnit: entry.gain_unit,
          color: seriesColor(i + 3 * k),
          ...seg,
        });
      });
    });
    const tilt = frf.frf.some((e) => e.stimulus === "support_tilt_prts");
    if (tilt) {
      Object.entries(ref.segments).forEach(([segment, r], i) => {
        curves.push({ label: `human ${segment} (${ref.name})`, gainUnit: "deg/deg", color: seriesColor(i), reference: true, ...r });
      });
    }
    const notes = [];
    if (!frf.frf.length) {
      notes.push("This run has no PRTS stimulus, so it has no frequency response. Run a PRTS support-tilt preset to see one against the human reference.");
    }
    const score = frf.human_likeness;
    if (score && score.applicable) {
      const parts = Object.entries(score.scores).map(([seg, v]) => `${seg} ${Number(v).toFixed(2)}`);
      notes.push(`Human likeness against ${score.reference} (0 = identical to the human mean; larger is less human-like): ${parts.join(", ")}; mean ${Number(score.mean).toFixed(2)}. ${score.note || ""}`);
    }
    if (tilt) notes.push("Dashed: human group means (the data set has no spread, so it is a line, not a band).");
    box.replaceChildren(...notes.map((n) => h("p", { class: "note" }, n)));
    if (score && score.applicable) box.append(likenessBand(score));
    if (!curves.length) return;
    const holder = h("div", { class: "bode-plots" });
    box.append(holder);
    this.bode = bodePlots(holder, curves);
  }

  /** The 3D viewer's time, drawn on every plot. */
  setMarker(t) {
    this.marker = t;
    for (const p of this.plots) p.setMarker(t);
  }

  /**
   * Take the plots off the view. They are kept, by signature, for the next
   * drawing (:meth:`_drawTraces` reuses those of the same look and then drops
   * the rest): a run of the same layout is drawn without building its charts.
   */
  _clear() {
    for (const p of this.plots) {
      const key = TracePlot.signature(p.options);
      if (this.spare.has(key)) p.destroy();
      else this.spare.set(key, p);
    }
    this.plots = [];
    for (const b of this.bode || []) b.destroy();
    this.bode = null;
  }
}
