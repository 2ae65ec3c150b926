// Compare runs: their traces overlaid (one colour per run, the same colours as
// the 3D ghosts), the parameters that differ, their metrics side by side, a
// metric against a swept parameter, and the selection exported as CSV (one
// table on the common time grid) or Parquet (one file per run).

import { download, get, post, saveBlob } from "./api.js";
import { runColor } from "./colors.js";
import { fmt, h, toast } from "./dom.js";
import { scatterPlot, TracePlot } from "./plots.js";
import { columnUnit, metricDisplay } from "./units.js";

/** Most runs one overlay holds (POST /api/compare takes at most 16). */
export const MAX_OVERLAY = 16;
const GRID_POINTS = 4000;

/** A CSV of the compare answer: time, then one column per run and trace column. */
export function compareCsv(answer, labels) {
  const header = ["time_s"];
  const cols = [];
  for (const runId of Object.keys(answer.runs)) {
    for (const c of answer.columns) {
      header.push(`${labels[runId] || runId}:${c}`);
      cols.push(answer.runs[runId][c]);
    }
  }
  const lines = [header.map(csvCell).join(",")];
  answer.time.forEach((t, i) => {
    lines.push([t, ...cols.map((col) => (col[i] === null ? "" : col[i]))].join(","));
  });
  return lines.join("\n") + "\n";
}

const csvCell = (s) => (/[",\n]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s);

export class CompareView {
  /** @param {HTMLElement} root @param {{viewer: import("./viewer.js").ViewerLink, onSelection:(ids)=>void}} o */
  constructor(root, { viewer, onSelection }) {
    this.root = root;
    this.viewer = viewer;
    this.onSelection = onSelection || (() => {});
    this.ids = [];
    this.records = {};
    this.columns = [];
    this.chosen = null;
    this.plots = [];
    this.sweepRecords = null;
    this.answer = null;
  }

  has(id) {
    return this.ids.includes(id);
  }

  add(id) {
    if (!this.ids.includes(id)) this.ids.push(id);
    this.onSelection(this.ids);
  }

  remove(id) {
    this.ids = this.ids.filter((x) => x !== id);
    this.onSelection(this.ids);
  }

  set(ids) {
    this.ids = [...new Set(ids)];
    this.sweepRecords = null;
    this.onSelection(this.ids);
  }

  /** All runs of a sweep: the sweep view uses them all, the overlay the first 16. */
  async setSweep(sweepId) {
    const page = await get("/api/runs", { sweep_id: sweepId, limit: 1000 });
    this.sweepRecords = page.items;
    this.ids = page.items.slice(0, MAX_OVERLAY).map((r) => r.run_id);
    for (const r of page.items) this.records[r.run_id] = r;
    this.onSelection(this.ids);
  }

  labels() {
    const out = {};
    for (const id of this.ids) {
      const r = this.records[id];
      out[id] = r ? `${r.name} ${id.slice(4, 10)}` : id;
    }
    return out;
  }

  async render() {
    this._clear();
    const missing = this.ids.filter((id) => !this.records[id]);
    try {
      const got = await Promise.all(missing.map((id) => get(`/api/runs/${id}`)));
      for (const r of got) this.records[r.run_id] = r;
    } catch (err) {
      this.root.replaceChildren(h("p", { class: "error" }, err.message));
      return;
    }
    if (this.ids.length < 2) {
      this.root.replaceChildren(
        this._chips(),
        h("p", { class: "empty" }, "Choose two or more runs: tick them in the Runs tab, or press “Add to compare” on a result."),
      );
      return;
    }
    if (!this.columns.length || !this.chosen) {
      const probe = await get(`/api/runs/${this.ids[0]}/traces`, { max_points: 2 });
      this.columns = probe.columns.filter((c) => c !== "time");
      const first = ["com_angle", ...this.columns.filter((c) => c.endsWith("_angle_space"))].find((c) => this.columns.includes(c));
      this.chosen = [first || this.columns[0]];
    }
    this.root.replaceChildren(
      this._chips(),
      this._toolbar(),
      h("div", { class: "cards", id: "compare-plots" }),
      h("div", { class: "two-col" }, this._paramsCard(), this._metricsCard()),
      this._sweepCard(),
    );
    await this._overlay();
  }

  _chips() {
    return h(
      "div",
      { class: "chips", role: "list", "aria-label": "runs being compared" },
      this.ids.map((id, i) =>
        h(
          "span",
          { class: "chip", role: "listitem", style: `--c:${runColor(i)}` },
          h("span", { class: "swatch", "aria-hidden": "true" }),
          this.labels()[id],
          h("button", { type: "button", class: "chip-x", "aria-label": `Remove ${this.labels()[id]} from the comparison`, onclick: () => (this.remove(id), this.render()) }, "×"),
        ),
      ),
      this.ids.length ? h("button", { type: "button", class: "btn-small btn-quiet", onclick: () => (this.set([]), this.render()) }, "Clear") : null,
    );
  }

  _toolbar() {
    const sel = h(
      "select",
      { id: "compare-columns", multiple: true, size: 6, "aria-describedby": "compare-columns-hint" },
      this.columns.map((c) => h("option", { value: c, selected: this.chosen.includes(c) }, `${columnUnit(c).label} (${columnUnit(c).unit || "–"})`)),
    );
    sel.addEventListener("change", () => {
      this.chosen = Array.from(sel.selectedOptions, (o) => o.value).slice(0, 8);
      if (!this.chosen.length) this.chosen = [this.columns[0]];
      this._overlay();
    });
    return h(
      "div",
      { class: "toolbar card" },
      h("div", {}, h("label", { for: "compare-columns" }, "Traces to overlay"), sel, h("p", { class: "hint", id: "compare-columns-hint" }, "Ctrl/⌘-click to choose several (up to 8).")),
      h(
        "div",
        { class: "actions" },
        h("button", { type: "button", onclick: () => this._ghosts(), disabled: !this.viewer.available }, "Show in 3D as ghosts"),
        h("button", { type: "button", id: "export-csv", onclick: () => this.exportCsv() }, "Export CSV"),
        h("button", { type: "button", id: "export-parquet", onclick: () => this.exportParquet() }, "Export Parquet (one file per run)"),
      ),
    );
  }

  async _overlay() {
    const box = this.root.querySelector("#compare-plots");
    for (const p of this.plots) p.destroy();
    this.plots = [];
    box.replaceChildren(h("p", { class: "hint" }, "Resampling the runs onto one time grid…"));
    try {
      this.answer = await post("/api/compare", { run_ids: this.ids.slice(0, MAX_OVERLAY), columns: this.chosen, max_points: GRID_POINTS });
    } catch (err) {
      box.replaceChildren(h("p", { class: "error" }, err.message));
      return;
    }
    box.replaceChildren();
    const labels = this.labels();
    for (const c of this.answer.columns) {
      const u = columnUnit(c);
      const holder = h("div", { class: "plot", "data-column": c });
      box.append(h("section", { class: "card trace-card" }, holder));
      const series = Object.keys(this.answer.runs).map((id, i) => ({
        label: `${labels[id]}${this.answer.outcomes[id] !== "completed" ? ` (${this.answer.outcomes[id]})` : ""}`,
        unit: u.unit,
        color: runColor(i),
        values: this.answer.runs[id][c].map((v) => (v === null ? null : v * u.scale)),
      }));
      this.plots.push(new TracePlot(holder, { title: u.label, x: this.answer.time, series, syncKey: "compare", onHover: (t) => this.viewer.seek(t) }));
    }
    this._fillParams();
  }

  _fillParams() {
    const card = this.root.querySelector("#params-body");
    if (!card || !this.answer) return;
    const diff = this.answer.parameters.differing;
    const keys = Object.keys(diff);
    const ids = Object.keys(this.answer.runs);
    const labels = this.labels();
    card.replaceChildren(
      keys.length
        ? h(
            "table",
            { class: "diff" },
            h("thead", {}, h("tr", {}, h("th", {}, "parameter"), ids.map((id, i) => h("th", { style: `color:${runColor(i)}` }, labels[id])))),
            h("tbody", {}, keys.map((k) => h("tr", {}, h("th", { scope: "row" }, h("code", {}, k)), ids.map((id) => h("td", {}, fmt(diff[k][id] ?? null)))))),
          )
        : h("p", { class: "hint" }, "The runs have the same parameters."),
      h("p", { class: "hint" }, `${this.answer.parameters.n_common} parameters are the same in every run.`),
    );
  }

  _paramsCard() {
    return h("section", { class: "card", "aria-labelledby": "params-title" }, h("h3", { id: "params-title" }, "Parameters that differ"), h("div", { id: "params-body" }));
  }

  _metricsCard() {
    const keys = [...new Set(this.ids.flatMap((id) => Object.keys(this.records[id]?.metrics || {})))].filter((k) => k !== "n_samples");
    const labels = this.labels();
    return h(
      "section",
      { class: "card", "aria-labelledby": "cmp-metrics-title" },
      h("h3", { id: "cmp-metrics-title" }, "Metrics side by side"),
      h(
        "table",
        { class: "diff" },
        h("thead", {}, h("tr", {}, h("th", {}, "metric"), this.ids.map((id, i) => h("th", { style: `color:${runColor(i)}` }, labels[id])))),
        h(
          "tbody",
          {},
          h("tr", {}, h("th", { scope: "row" }, "outcome"), this.ids.map((id) => h("td", {}, this.records[id]?.outcome || "–"))),
          keys.map((k) => {
            const label = metricDisplay(k, 0);
            return h(
              "tr",
              {},
              h("th", { scope: "row" }, `${label.label}${label.unit ? ` (${label.unit})` : ""}`),
              this.ids.map((id) => {
                const v = this.records[id]?.metrics?.[k];
                return h("td", {}, v === undefined ? "–" : fmt(metricDisplay(k, v).value));
              }),
            );
          }),
        ),
      ),
    );
  }

  _sweepCard() {
    const records = this.sweepRecords || this.ids.map((id) => this.records[id]).filter(Boolean);
    const numericParams = [...new Set(records.flatMap((r) => Object.keys(r.params)))].filter((k) => {
      const vals = records.map((r) => r.params[k]);
      return vals.every((v) => typeof v === "number") && new Set(vals).size > 1;
    });
    const metrics = [...new Set(records.flatMap((r) => Object.keys(r.metrics)))].filter((k) => k !== "n_samples");
    const card = h("section", { class: "card", "aria-labelledby": "sweep-title" }, h("h3", { id: "sweep-title" }, "Metric against a varied parameter"));
    if (!numericParams.length || !metrics.length) {
      card.append(h("p", { class: "hint" }, "No numeric parameter differs between these runs (a sweep varies one)."));
      return card;
    }
    const xSel = h("select", { id: "sweep-x" }, numericParams.map((k) => h("option", { value: k }, k)));
    const ySel = h("select", { id: "sweep-y" }, metrics.map((k) => h("option", { value: k, selected: k === "com_angle_rms_rad" }, metricDisplay(k, 0).label)));
    const plotBox = h("div", { class: "plot", id: "sweep-plot" });
    const draw = () => {
      this.sweepPlot?.destroy();
      plotBox.replaceChildren();
      const x = xSel.value;
      const y = ySel.value;
      const groups = ["completed", "fell", "unstable"].map((outcome, i) => {
        const rs = records.filter((r) => r.outcome === outcome && r.metrics[y] !== undefined);
        return { label: outcome, color: ["#2f9e44", "#e03131", "#f08c00"][i], x: rs.map((r) => r.params[x]), y: rs.map((r) => metricDisplay(y, r.metrics[y]).value) };
      }).filter((g) => g.x.length);
      const unit = metricDisplay(y, 0).unit;
      this.sweepPlot = scatterPlot(plotBox, { title: `${metricDisplay(y, 0).label} against ${x}`, xLabel: x, yLabel: `${metricDisplay(y, 0).label}${unit ? ` (${unit})` : ""}`, groups });
    };
    xSel.addEventListener("change", draw);
    ySel.addEventListener("change", draw);
    card.append(
      h("div", { class: "inline" }, h("label", { for: "sweep-x" }, "Parameter "), xSel, h("label", { for: "sweep-y" }, " Metric "), ySel),
      plotBox,
    );
    queueMicrotask(draw);
    return card;
  }

  async _ghosts() {
    try {
      await this.viewer.show(this.ids.slice(0, 8));
      toast("The 3D view shows the runs: the first solid, the others as ghosts.");
    } catch (err) {
      toast(`3D viewer: ${err.message}`, "error");
    }
  }

  exportCsv() {
    if (!this.answer) return;
    const csv = compareCsv(this.answer, this.labels());
    saveBlob(new Blob([csv], { type: "text/csv" }), `declab-compare-${this.ids.length}-runs.csv`);
  }

  async exportParquet() {
    const cols = this.chosen.join(",");
    for (const id of this.ids) {
      try {
        await download(`/api/runs/${id}/traces?format=parquet&columns=${encodeURIComponent(cols)}`, `${this.labels()[id].replace(/\s+/g, "-")}.parquet`);
      } catch (err) {
        toast(err.message, "error");
      }
    }
  }

  _clear() {
    for (const p of this.plots) p.destroy();
    this.plots = [];
    this.sweepPlot?.destroy();
    this.sweepPlot = null;
  }
}
