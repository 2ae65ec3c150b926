// The run list: search the catalog by tag, protocol, name, outcome, parameter
// and metric (GET /api/runs), open a run, tick runs to compare.

import { get } from "./api.js";
import { $, fmt, h, timeAgo } from "./dom.js";

const PAGE = 50;

export class RunList {
  /**
   * @param {HTMLFormElement} form  the search form (fields named like the API's query)
   * @param {HTMLElement} table  where the results go
   * @param {{onOpen:(id)=>void, isSelected:(id)=>boolean, onToggle:(id, on)=>void}} o
   */
  constructor(form, table, { onOpen, isSelected, onToggle }) {
    this.form = form;
    this.table = table;
    this.onOpen = onOpen;
    this.isSelected = isSelected;
    this.onToggle = onToggle;
    this.offset = 0;
    form.addEventListener("submit", (e) => {
      e.preventDefault();
      this.offset = 0;
      this.search();
    });
  }

  query() {
    const f = new FormData(this.form);
    const split = (name) => String(f.get(name) || "").split(/[,;]/).map((s) => s.trim()).filter(Boolean);
    return {
      tag: split("tag"),
      protocol: f.get("protocol") || null,
      outcome: f.get("outcome") || null,
      name: f.get("name") || null,
      where: split("where"),
      metric: split("metric"),
      limit: PAGE,
      offset: this.offset,
    };
  }

  async search() {
    const status = $("#runs-status");
    let page;
    try {
      page = await get("/api/runs", this.query());
    } catch (err) {
      this._error(err);
      return;
    }
    for (const el of this.form.querySelectorAll(".field-error")) el.hidden = true;
    status.textContent = page.total ? `${page.total} runs${page.total > PAGE ? `, showing ${page.offset + 1}–${page.offset + page.items.length}` : ""}` : "No run matches.";
    this.table.replaceChildren(
      h(
        "thead",
        {},
        h("tr", {}, h("th", { scope: "col" }, h("span", { class: "sr-only" }, "compare")), ["name", "protocol", "outcome", "duration", "tags", "created", ""].map((c) => h("th", { scope: "col" }, c))),
      ),
      h("tbody", {}, page.items.map((r) => this._row(r))),
    );
    $("#runs-prev").disabled = this.offset === 0;
    $("#runs-next").disabled = this.offset + PAGE >= page.total;
  }

  page(delta) {
    this.offset = Math.max(0, this.offset + delta * PAGE);
    this.search();
  }

  _error(err) {
    // A bad parameter or metric filter answers 422 with the query field in loc.
    const first = err.errors?.[0];
    const name = first?.loc?.[1];
    const box = name && this.form.querySelector(`[data-error-for="${name}"]`);
    if (box) {
      box.textContent = err.message;
      box.hidden = false;
    } else $("#runs-status").textContent = err.message;
  }

  _row(r) {
    const box = h("input", {
      type: "checkbox",
      checked: this.isSelected(r.run_id),
      "aria-label": `compare ${r.name} (${r.run_id.slice(4, 12)})`,
      onchange: (e) => this.onToggle(r.run_id, e.target.checked),
    });
    return h(
      "tr",
      { "data-run": r.run_id },
      h("td", {}, box),
      h("td", {}, h("button", { type: "button", class: "link", onclick: () => this.onOpen(r.run_id) }, r.name), h("div", { class: "hint mono" }, r.run_id.slice(0, 12))),
      h("td", {}, r.protocol),
      h("td", {}, h("span", { class: `badge badge-${r.outcome}` }, r.outcome)),
      h("td", {}, `${fmt(r.duration_s)} s`),
      h("td", {}, r.tags.map((t) => h("span", { class: "tag" }, t))),
      h("td", { title: new Date(r.created_at * 1000).toLocaleString() }, timeAgo(r.created_at)),
      h("td", {}, h("button", { type: "button", class: "btn-small", onclick: () => this.onOpen(r.run_id) }, "Open")),
    );
  }
}
