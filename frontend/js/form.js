// The experiment builder: an ExperimentSpec as a form, and back.
//
// Every input carries `data-path`, the dotted path of its spec field
// (`controller.modules.ankle.kp_mgh`, `stimuli.0.amplitude_deg`). Reading the
// form walks the inputs and sets those paths; a server error's `loc` maps back
// to the same path, so its message is shown next to the field that caused it.
//
// Module parameters are optional in the spec (null: the library default). The
// form shows the default number and sends a field only once it is "set": loaded
// from a preset that gives it, or changed by hand (marked with a dot).
//
// Every number's allowed range comes from the spec's JSON schema (schema.js),
// in display units: the input's min/max, its hint, and a check when a value is
// typed (the server checks again when the experiment is sent).

import { get } from "./api.js";
import { $, $$, h, nextId } from "./dom.js";
import {
  BODY_CHAINS,
  BODY_FIELDS,
  ESTIMATE_FIELDS,
  ESTIMATES,
  isProtocol,
  N_LINKS_FIELD,
  NOISE_FIELDS,
  PROTOCOLS,
  SERVO_FIELDS,
  START_FIELD,
  TRIAL_FIELDS,
} from "./fields.js";
import { loadSpecSchema } from "./schema.js";

const DEFAULT_SPEC = {
  name: "my-experiment",
  duration_s: 10,
  body: { chain: "humanoid", height_m: 1.76, mass_kg: 76 },
  stimuli: [{ protocol: "support_tilt_sine", amplitude_deg: 4, frequency_hz: 0.08 }],
  tags: [],
};

const clone = (o) => JSON.parse(JSON.stringify(o));

/** Set `obj[a][b]...` for a dotted path; numeric segments make arrays. */
export function setPath(obj, path, value) {
  const parts = path.split(".");
  let node = obj;
  parts.forEach((part, i) => {
    const key = /^\d+$/.test(part) ? Number(part) : part;
    if (i === parts.length - 1) {
      node[key] = value;
      return;
    }
    if (node[key] === undefined || node[key] === null) node[key] = /^\d+$/.test(parts[i + 1]) ? [] : {};
    node = node[key];
  });
}

export function getPath(obj, path) {
  return path.split(".").reduce((n, p) => (n === undefined || n === null ? undefined : n[p]), obj);
}

/**
 * A pydantic error `loc` as a form path: drop the request part ("body", and
 * "base" for a sweep) and the protocol tags of the stimulus union.
 */
export function locToPath(loc, prefix = ["body"]) {
  const parts = loc.slice(0);
  for (const p of prefix) if (parts[0] === p) parts.shift();
  const out = [];
  parts.forEach((p, i) => {
    if (i >= 2 && out[out.length - 2] === "stimuli" && typeof p === "string" && isProtocol(p)) return;
    out.push(String(p));
  });
  return out.join(".");
}

export class ExperimentForm {
  /** @param {HTMLFormElement} form */
  constructor(form, { onChange } = {}) {
    this.form = form;
    this.onChange = onChange || (() => {});
    this.base = clone(DEFAULT_SPEC);
    this.layout = null; // {joints, links, modules (defaults)}
    this.layoutKey = "";
    this.schema = null; // SpecSchema: the allowed ranges
    this.schemaError = "";
    form.setAttribute("novalidate", "");
    form.addEventListener("input", (e) => this._onInput(e));
    form.addEventListener("change", (e) => this._onInput(e));
  }

  // ------------------------------------------------------------ building
  async load(spec) {
    this.base = clone(spec);
    await Promise.all([this._ensureSchema(), this._ensureLayout(spec.body || {}, spec.controller?.parameter_set)]);
    this._render(spec);
    this.onChange();
  }

  async _ensureSchema() {
    if (this.schema) return;
    try {
      this.schema = await loadSpecSchema();
      this.schemaError = "";
    } catch (err) {
      this.schemaError = err.message || String(err);
    }
  }

  async reset() {
    await this.load(DEFAULT_SPEC);
  }

  async _ensureLayout(body, parameterSet = "human") {
    const chain = body.chain === "custom" ? "custom" : body.chain || "humanoid";
    const set = parameterSet || "human";
    const key = `${chain}:${body.n_links || 3}:${set}:${chain === "custom" ? JSON.stringify(body.links) : ""}`;
    if (key === this.layoutKey && this.layout) return;
    if (chain === "custom") {
      const links = body.links || [];
      const base = await get("/ui/body-layout", { chain: "humanoid", parameter_set: set });
      const modules = {};
      links.forEach((l, i) => (modules[l.joint] = base.modules[["ankle", "knee", "hip"][Math.min(i, 2)]]));
      this.layout = { joints: links.map((l) => l.joint), links: links.map((l) => l.name), modules };
    } else {
      this.layout = await get("/ui/body-layout", { chain, n_links: body.n_links || 3, parameter_set: set });
    }
    this.layoutKey = key;
  }

  _render(spec) {
    const f = this.form;
    const schemaError = this.schemaError
      ? h(
          "div",
          { class: "launch-errors", id: "schema-error", role: "alert" },
          h("strong", {}, "The allowed ranges could not be loaded."),
          ` The server's spec schema (/openapi.json) did not load: ${this.schemaError}. The form cannot check the values you type; the server still checks them when you run the experiment. Reload the page to try again.`,
        )
      : null;
    f.replaceChildren(
      ...(schemaError ? [schemaError] : []),
      this._section("Experiment", "sec-experiment", [
        this._text("name", "Name", spec.name || "experiment", "letters, digits, _ . -"),
        this._text("tags", "Tags", (spec.tags || []).join(", "), "comma-separated, for searching"),
      ]),
      this._section("Body", "sec-body", this._bodyFields(spec.body || {})),
      this._section("Protocol", "sec-protocol", this._stimuliFields(spec.stimuli || [])),
      this._section("Trial", "sec-trial", [...this._visionFields(spec), ...TRIAL_FIELDS.map((d) => this._number(d.key, d, spec[d.key]))]),
      this._section("DEC modules", "sec-modules", this._moduleFields(spec.controller || {}), {
        hint: "One module per joint. Values show the library defaults until you change them (•).",
      }),
      this._section("Sensor noise", "sec-noise", NOISE_FIELDS.map((d) => this._number(`noise.${d.key}`, d, getPath(spec, `noise.${d.key}`))), {
        closed: true,
      }),
    );
    this.checkRanges();
  }

  _section(title, id, children, { hint, closed } = {}) {
    return h(
      "details",
      { class: "section", id, open: !closed },
      h("summary", {}, title),
      hint ? h("p", { class: "hint" }, hint) : null,
      h("div", { class: "section-body", "data-path": id === "sec-body" ? "body" : null }, children),
    );
  }

  /** Eyes open or closed, and which parameter set the module defaults come from. */
  _visionFields(spec) {
    const vision = this._select(
      "vision",
      "Vision",
      [["closed", "eyes closed"], ["open", "eyes open (visual space reference)"]],
      spec.vision || "closed",
    );
    const set = this._select(
      "controller.parameter_set",
      "Parameter set",
      [["human", "human-like (fitted to human FRFs)"], ["paper", "the DEC paper's"]],
      spec.controller?.parameter_set || "human",
    );
    // The module defaults shown depend on the set: reload them.
    $("select", set).addEventListener("change", () => this._rebuildForBody());
    return [vision, set];
  }

  _bodyFields(body) {
    const chains = [...BODY_CHAINS];
    if (body.chain === "custom") chains.push(["custom", "Custom links (from the loaded spec)"]);
    const chain = this._select("body.chain", "Body", chains, body.chain || "humanoid");
    const nLinks = this._number("body.n_links", N_LINKS_FIELD, body.n_links ?? N_LINKS_FIELD.value);
    nLinks.hidden = (body.chain || "humanoid") !== "n_link";
    $("select", chain).addEventListener("change", () => this._rebuildForBody());
    $("input[type=number]", nLinks).addEventListener("change", () => this._rebuildForBody());
    return [chain, nLinks, ...BODY_FIELDS.map((d) => this._number(`body.${d.key}`, d, body[d.key]))];
  }

  async _rebuildForBody() {
    const spec = this.readSpec();
    if (spec.body.chain !== "custom") delete spec.body.links;
    // Module overrides are per joint; drop those of joints the new body lacks.
    await this._ensureLayout(spec.body, spec.controller?.parameter_set);
    const joints = new Set(this.layout.joints);
    for (const j of Object.keys(spec.controller?.modules || {})) if (!joints.has(j)) delete spec.controller.modules[j];
    for (const s of spec.stimuli) {
      if (s.protocol === "push" && !this.layout.links.includes(s.link)) s.link = this.layout.links.at(-1);
      if (s.protocol === "voluntary_lean" && !joints.has(s.joint)) s.joint = this.layout.joints.at(-1);
    }
    this.base = { ...this.base, body: spec.body };
    this._render(spec);
    this.onChange();
  }

  _stimuliFields(stimuli) {
    const list = h("div", { class: "stimuli" });
    stimuli.forEach((s, i) => list.append(this._stimulus(s, i)));
    const add = h(
      "button",
      { type: "button", class: "btn-small", onclick: () => this._editStimuli((arr) => arr.push({ protocol: "push" })) },
      "+ Add a stimulus",
    );
    const empty = stimuli.length ? null : h("p", { class: "hint" }, "No stimulus: quiet stance.");
    return [list, empty, add];
  }

  _stimulus(s, i) {
    const proto = PROTOCOLS[s.protocol] || PROTOCOLS.quiet_stance;
    const sel = this._select(
      `stimuli.${i}.protocol`,
      `Stimulus ${i + 1}`,
      Object.entries(PROTOCOLS).map(([k, v]) => [k, v.label]),
      s.protocol,
    );
    $("select", sel).addEventListener("change", (e) =>
      this._editStimuli((arr) => (arr[i] = { protocol: e.target.value })),
    );
    const fields = proto.fields.map((d) => {
      const path = `stimuli.${i}.${d.key}`;
      const loc = `stimuli.${i}.${s.protocol}.${d.key}`;
      if (d.kind === "select") return this._select(path, d.label, d.options.map((o) => [o, String(o)]), s[d.key] ?? d.value, true, { loc });
      if (d.kind === "link") return this._select(path, d.label, this.layout.links.map((l) => [l, l]), s[d.key] ?? this.layout.links.at(-1), false, { loc });
      if (d.kind === "joint") return this._select(path, d.label, this.layout.joints.map((j) => [j, j]), s[d.key] ?? this.layout.joints.at(-1), false, { loc });
      // The spec names a stimulus field by its index and protocol (the union's tag).
      return this._number(path, d, s[d.key] === undefined ? d.value : s[d.key], `stimuli.${i}.${s.protocol}.${d.key}`);
    });
    const start = this._number(`stimuli.${i}.start_s`, START_FIELD, s.start_s ?? 0, `stimuli.${i}.${s.protocol}.start_s`);
    const remove = h(
      "button",
      { type: "button", class: "btn-small btn-quiet", "aria-label": `Remove stimulus ${i + 1}`, onclick: () => this._editStimuli((arr) => arr.splice(i, 1)) },
      "Remove",
    );
    return h("fieldset", { class: "stimulus", "data-path": `stimuli.${i}` }, sel, fields, start, remove);
  }

  _editStimuli(edit) {
    const spec = this.readSpec();
    edit(spec.stimuli);
    this._render(spec);
    this.onChange();
  }

  _moduleFields(controller) {
    const modules = controller.modules || {};
    return this.layout.joints.map((joint, index) => {
      const given = modules[joint] || {};
      const defaults = this.layout.modules[joint];
      const servo = SERVO_FIELDS.map((d) =>
        this._number(
          `controller.modules.${joint}.${d.key}`,
          { ...d, optional: true, defaultValue: defaults[d.key] },
          given[d.key],
        ),
      );
      const target = this._select(
        `controller.modules.${joint}.target`,
        "Controlled variable",
        [["com_space", "COM above the joint, in space"], ["link_space", "link in space"], ["joint", "joint angle"]],
        given.target ?? defaults.target,
        false,
        { optional: true, explicit: given.target !== undefined && given.target !== null },
      );
      const estimates = ESTIMATES.map(([key, label, thresholdUnit]) => {
        const g = given[key] || {};
        const dft = defaults[key];
        const enabled = this._checkbox(
          `controller.modules.${joint}.${key}.enabled`,
          `${label} estimate on`,
          g.enabled ?? dft.enabled,
          { optional: true, explicit: g.enabled !== undefined && g.enabled !== null },
        );
        const rows = ESTIMATE_FIELDS.map((d) =>
          this._number(
            `controller.modules.${joint}.${key}.${d.key}`,
            { ...d, unit: d.unit === null ? thresholdUnit : d.unit, optional: true, defaultValue: dft[d.key] },
            g[d.key],
          ),
        );
        return h("fieldset", { class: "estimate", "data-path": `controller.modules.${joint}.${key}` }, h("legend", {}, label), enabled, rows);
      });
      return h(
        "details",
        { class: "module", open: index === 0, "data-path": `controller.modules.${joint}` },
        h("summary", {}, `${joint[0].toUpperCase()}${joint.slice(1)} module`),
        target,
        servo,
        estimates,
      );
    });
  }

  // -------------------------------------------------------------- inputs
  _wrap(path, label, control, { unit, hint, id, loc = path }) {
    const err = h("p", { class: "field-error", id: `${id}-err`, hidden: true, "aria-live": "polite" });
    const doc = this._docFor(loc, id, control);
    return h(
      "div",
      { class: "field", "data-field": path },
      h("label", { for: id }, label, unit ? h("span", { class: "unit" }, ` (${unit})`) : null, h("span", { class: "set-dot", title: "set: sent to the server", "aria-hidden": "true" }, " •")),
      control,
      hint ? h("p", { class: "hint", id: `${id}-hint` }, hint) : null,
      doc,
      err,
    );
  }

  /**
   * The field's explanation from the spec's schema (its OpenAPI description):
   * shown while the field is hovered or focused, and read with the input.
   */
  _docFor(loc, id, control) {
    const text = this.schema?.describe(loc);
    if (!text) return null;
    const input = control.matches?.("input,select,textarea") ? control : control.querySelector?.("input[data-path],select,textarea");
    if (input) input.setAttribute("aria-describedby", `${input.getAttribute("aria-describedby") || ""} ${id}-doc`.trim());
    return h("p", { class: "doc", id: `${id}-doc`, role: "note" }, text);
  }

  _text(path, label, value, hint) {
    const id = nextId();
    const input = h("input", { type: "text", id, name: path, value, "data-path": path, "aria-describedby": `${id}-hint ${id}-err` });
    return this._wrap(path, label, input, { hint, id });
  }

  _select(path, label, options, value, numeric = false, { optional = false, explicit = true, loc = path } = {}) {
    const id = nextId();
    const sel = h(
      "select",
      { id, name: path, "data-path": path, "data-numeric": numeric ? "1" : null, "data-optional": optional ? "1" : null, "aria-describedby": `${id}-err` },
      options.map(([v, text]) => h("option", { value: String(v), selected: String(v) === String(value) }, text)),
    );
    if (optional && explicit) sel.dataset.explicit = "1";
    const wrap = this._wrap(path, label, sel, { id, loc });
    if (optional) wrap.classList.toggle("is-set", explicit);
    return wrap;
  }

  _checkbox(path, label, checked, { optional = false, explicit = true } = {}) {
    const id = nextId();
    const box = h("input", { type: "checkbox", id, name: path, "data-path": path, checked, "data-optional": optional ? "1" : null, "aria-describedby": `${id}-err` });
    if (optional && explicit) box.dataset.explicit = "1";
    const err = h("p", { class: "field-error", id: `${id}-err`, hidden: true });
    const wrap = h(
      "div",
      { class: `field field-check${optional && explicit ? " is-set" : ""}`, "data-field": path },
      box,
      h("label", { for: id }, label, h("span", { class: "set-dot", "aria-hidden": "true" }, " •")),
      this._docFor(path.replace(/\.enabled$/, ""), id, box),
      err,
    );
    return wrap;
  }

  /**
   * A number with a slider: `d` = {label, unit, slider:[lo,hi], step, scale,
   * integer, optional, defaultValue}; `value` in spec units (null/undefined:
   * the default, not set). `loc`: the field's path in the spec's schema, where
   * its allowed range is read (the form path, but for a stimulus's protocol).
   */
  _number(path, d, value, loc = path) {
    const id = nextId();
    const scale = d.scale ?? 1;
    const bounds = this._displayBounds(loc, scale);
    const range = bounds ? rangeText(bounds, d.unit) : "";
    // A scaled field also names its range in spec units (kp_mgh 0 to 20).
    const specText = bounds && scale !== 1 ? rangeText(this.schema.boundsAt(loc), "") : "";
    const specRange = specText ? `${loc.split(".").at(-1)} ${specText} in the spec` : "";
    const explicit = value !== undefined && value !== null;
    const specValue = explicit ? value : (d.defaultValue ?? d.value);
    // A default is shown to 4 digits (it is not sent unless changed); a set value exactly.
    const shown =
      specValue === null || specValue === undefined ? "" : explicit ? round(specValue * scale) : round4(specValue * scale);
    const number = h("input", {
      type: "number",
      id,
      name: path,
      inputmode: "decimal",
      step: d.integer ? 1 : "any",
      min: bounds?.min ?? null,
      max: bounds?.max ?? null,
      value: shown,
      placeholder: d.optional && specValue === null ? "none" : null,
      "data-path": path,
      "data-scale": scale,
      "data-integer": d.integer ? "1" : null,
      "data-optional": d.optional ? "1" : null,
      "data-explicit": explicit && d.optional ? "1" : null,
      "data-min-exclusive": bounds?.minExclusive ? "1" : null,
      "data-max-exclusive": bounds?.maxExclusive ? "1" : null,
      "data-label": d.label,
      "data-range": range ? `${range}${specRange ? ` (${specRange})` : ""}` : null,
      "aria-describedby": `${id}-hint ${id}-err`,
    });
    const controls = [number];
    if (d.slider) {
      const slider = h("input", {
        type: "range",
        min: d.slider[0],
        max: d.slider[1],
        step: d.step ?? "any",
        value: shown === "" ? d.slider[0] : shown,
        tabindex: "-1",
        "aria-hidden": "true",
        "data-slider-for": id,
      });
      controls.unshift(slider);
    }
    const allowed = this.schemaError ? "allowed range unknown" : range ? `allowed ${range}` : "";
    const dflt = d.optional && d.defaultValue !== undefined && d.defaultValue !== null ? `default ${round4(d.defaultValue * scale)}` : "";
    const wrap = this._wrap(path, d.label, h("div", { class: "inputs" }, controls), {
      unit: d.unit,
      hint: [dflt, allowed].filter(Boolean).join(" · "),
      id,
      loc,
    });
    if (d.optional) wrap.classList.toggle("is-set", explicit);
    return wrap;
  }

  /** The schema's bounds of `loc` in display units (null: no schema or no such field). */
  _displayBounds(loc, scale) {
    if (!this.schema) return null;
    const b = this.schema.boundsAt(loc);
    if (b === undefined) {
      console.warn(`the spec's schema has no field ${loc}; its allowed range is unknown`);
      return null;
    }
    const out = { ...b };
    if (b.min !== undefined) out.min = roundSpec(b.min * scale);
    if (b.max !== undefined) out.max = roundSpec(b.max * scale);
    return out;
  }

  _onInput(e) {
    const el = e.target;
    if (el.dataset.sliderFor) {
      const number = document.getElementById(el.dataset.sliderFor);
      number.value = el.value;
      this._markSet(number);
      this.clearError(number);
      if (e.type === "change") this.checkRange(number);
    } else if (el.dataset.path) {
      const slider = $(`input[data-slider-for="${el.id}"]`, this.form);
      if (slider && el.value !== "") slider.value = el.value;
      this._markSet(el);
      if (el.type === "number") {
        this.clearError(el);
        // Checked once the value is committed (blur, Enter), not at every key.
        if (e.type === "change") this.checkRange(el);
      }
    }
    this.onChange();
  }

  _markSet(el) {
    if (el.dataset.optional) {
      el.dataset.explicit = "1";
      el.closest(".field")?.classList.add("is-set");
    }
  }

  // ------------------------------------------------------------- reading
  /** The spec the form describes (not validated here: the server does that). */
  readSpec() {
    const spec = clone(this.base);
    delete spec.stimuli;
    delete spec.noise;
    if (spec.controller) delete spec.controller.modules;
    spec.stimuli = [];
    for (const el of $$("[data-path]", this.form)) {
      if (!["INPUT", "SELECT", "TEXTAREA"].includes(el.tagName)) continue;
      if (el.dataset.optional && !el.dataset.explicit) continue;
      const path = el.dataset.path;
      if (el.closest("[hidden]")) continue;
      setPath(spec, path, readValue(el));
    }
    spec.tags = typeof spec.tags === "string" ? spec.tags.split(",").map((t) => t.trim()).filter(Boolean) : spec.tags || [];
    spec.stimuli = (spec.stimuli || []).filter(Boolean);
    for (const s of spec.stimuli) {
      if (s.hold_s === null) delete s.hold_s;
    }
    if (spec.body?.chain !== "n_link" && spec.body) delete spec.body.n_links;
    return spec;
  }

  /** Numeric fields a sweep can vary: [{path, label, scale}]. */
  sweepable() {
    return $$("input[type=number][data-path]", this.form)
      .filter((el) => !el.closest("[hidden]"))
      .map((el) => {
        const field = el.closest(".field");
        const label = $("label", field)?.textContent.replace("•", "").trim() || el.dataset.path;
        const module = el.closest(".module")?.querySelector("summary")?.textContent;
        const estimate = el.closest(".estimate")?.querySelector("legend")?.textContent;
        return {
          path: el.dataset.path,
          label: [module, estimate, label].filter(Boolean).join(" · "),
          scale: Number(el.dataset.scale || 1),
          integer: Boolean(el.dataset.integer),
          value: el.value,
        };
      });
  }

  // -------------------------------------------------------------- errors
  /**
   * Show a 422's errors next to their fields. `prefix`: the request's own
   * path segments before the spec (["body"] for a run, ["body", "base"] for a
   * sweep). Returns the errors that have no field here.
   */
  showErrors(errors, prefix = ["body"]) {
    this.clearErrors();
    const unplaced = [];
    let first = null;
    for (const err of errors) {
      const path = locToPath(err.loc || [], prefix);
      const target = this._fieldFor(path);
      if (!target) {
        unplaced.push({ ...err, path });
        continue;
      }
      // The form's own range message (label, range, display unit) is clearer
      // than the server's; it wins when both see the same problem.
      const mine = target.input?.type === "number" ? rangeProblem(target.input) : "";
      this._markError(target, mine || messageFor(err, target.input));
      first = first || target.input || target.field;
    }
    if (first) {
      first.scrollIntoView({ block: "center" });
      first.focus?.({ preventScroll: true });
    }
    return unplaced;
  }

  _markError({ field, input, box }, text) {
    box = box || $(".field-error", field) || field.appendChild(h("p", { class: "field-error" }));
    box.textContent = text;
    box.hidden = false;
    field.classList.add("has-error");
    if (input) input.setAttribute("aria-invalid", "true");
    for (let d = field.closest("details"); d; d = d.parentElement?.closest("details")) d.open = true;
  }

  /**
   * Check a number against its allowed range (the input's min/max, from the
   * spec's schema) and show the problem next to it. Returns whether it is in range.
   */
  checkRange(input) {
    const problem = rangeProblem(input);
    if (problem) this._markError({ field: input.closest(".field"), input }, problem);
    return !problem;
  }

  /** Check every shown number; true when all are in range. */
  checkRanges() {
    return $$("input[type=number][data-path]", this.form)
      .filter((el) => !el.closest("[hidden]") && (!el.dataset.optional || el.dataset.explicit))
      .map((el) => this.checkRange(el))
      .every(Boolean);
  }

  _fieldFor(path) {
    const parts = path.split(".");
    for (let n = parts.length; n > 0; n--) {
      const p = parts.slice(0, n).join(".");
      const input = $(`[data-path="${cssEscape(p)}"]:is(input,select,textarea)`, this.form);
      if (input) return { field: input.closest(".field"), input };
      const group = $(`[data-path="${cssEscape(p)}"]`, this.form);
      if (group) {
        let box = $(":scope > .field-error", group);
        if (!box) {
          box = h("p", { class: "field-error group-error" });
          group.prepend(box);
        }
        return { field: group, input: null, box };
      }
    }
    return null;
  }

  /** Scroll to and focus the first field marked with an error. */
  focusFirstError() {
    const field = $(".has-error", this.form);
    if (!field) return;
    for (let d = field.closest("details"); d; d = d.parentElement?.closest("details")) d.open = true;
    field.scrollIntoView({ block: "center" });
    $("input[data-path],select,textarea", field)?.focus({ preventScroll: true });
  }

  /** Show a lesson's field: open its sections, mark it, focus it. */
  highlight(path) {
    for (const el of $$(".field.is-focus", this.form)) el.classList.remove("is-focus");
    if (!path) return;
    const input = $(`[data-path="${cssEscape(path)}"]:is(input,select)`, this.form);
    const field = input?.closest(".field");
    if (!field) return;
    for (let d = field.closest("details"); d; d = d.parentElement?.closest("details")) d.open = true;
    field.classList.add("is-focus");
    field.scrollIntoView({ block: "center" });
    input.focus({ preventScroll: true });
  }

  /**
   * How a spec field is shown here: {label, unit, scale} (scale: spec -> display),
   * from the field's input when the form has one, else from its last segment.
   */
  fieldInfo(path) {
    const input = $(`[data-path="${cssEscape(path)}"]:is(input,select)`, this.form);
    const parts = path.split(".");
    if (input) {
      const field = input.closest(".field");
      const label = $("label", field)?.childNodes[0]?.textContent?.trim() || parts.at(-1);
      const unit = $(".unit", field)?.textContent.replace(/[()]/g, "").trim() || "";
      const where = [];
      const module = input.closest(".module")?.dataset.path?.split(".").at(-1);
      const estimate = input.closest(".estimate")?.querySelector("legend")?.textContent;
      if (module) where.push(module);
      if (estimate) where.push(estimate.toLowerCase());
      return { label: [...where, label].join(" "), unit, scale: Number(input.dataset.scale || 1) };
    }
    const m = path.match(/^controller\.modules\.([^.]+)\.(?:([a-z]+)\.)?([a-z_]+)$/);
    const servo = { kp_mgh: ["Kp", "% of m·g·h"], kd_mgh: ["Kd", "% of m·g·h·s"], ki_mgh: ["Ki", "% of m·g·h/s"], passive_k_mgh: ["passive stiffness", "% of m·g·h"], passive_d_mgh: ["passive damping", "% of m·g·h·s"] };
    if (m && !m[2] && servo[m[3]]) return { label: `${m[1]} ${servo[m[3]][0]}`, unit: servo[m[3]][1], scale: 100 };
    const unit = (parts.at(-1).match(/_(deg|hz|s|ms|n|m|cm|kg)$/i) || [])[1] || "";
    return { label: parts.filter((p) => !["controller", "modules", "stimuli"].includes(p) && !/^\d+$/.test(p)).join(" ").replace(/_(deg|hz|s|ms|n|m|cm|kg)$/i, "").replace(/_/g, " "), unit: unit === "hz" ? "Hz" : unit === "n" ? "N" : unit, scale: 1 };
  }

  clearError(input) {
    const field = input.closest(".field");
    if (!field) return;
    field.classList.remove("has-error");
    input.removeAttribute("aria-invalid");
    const box = $(".field-error", field);
    if (box) box.hidden = true;
  }

  clearErrors() {
    for (const f of $$(".has-error", this.form)) f.classList.remove("has-error");
    for (const e of $$(".field-error", this.form)) e.hidden = true;
    for (const i of $$("[aria-invalid]", this.form)) i.removeAttribute("aria-invalid");
  }
}

function readValue(el) {
  if (el.type === "checkbox") return el.checked;
  if (el.tagName === "SELECT") return el.dataset.numeric ? Number(el.value) : el.value;
  if (el.type === "number") {
    if (el.value.trim() === "") return null;
    const scale = Number(el.dataset.scale || 1);
    const v = Number(el.value) / scale;
    return el.dataset.integer ? Math.round(v) : roundSpec(v);
  }
  return el.value;
}

/** The server's message, plus how to read it when the form shows another unit. */
function messageFor(err, input) {
  const scale = Number(input?.dataset?.scale || 1);
  let msg = err.msg || "invalid";
  if (input && scale !== 1) {
    const m = msg.match(/(-?\d+(?:\.\d+)?)/);
    const unit = input.closest(".field")?.querySelector(".unit")?.textContent.replace(/[()]/g, "").trim();
    if (m) msg += ` (the spec value ${input.dataset.path.split(".").at(-1)}; ${m[1]} is ${round(Number(m[1]) * scale)} ${unit || ""} here)`;
  }
  return msg;
}

/** "0 to 20 deg", "more than 0, at most 10 Hz", "at least 0" ("": no bounds). */
function rangeText(b, unit) {
  const lo = b.min === undefined ? "" : `${b.minExclusive ? "more than" : "at least"} ${b.min}`;
  const hi = b.max === undefined ? "" : `${b.maxExclusive ? "less than" : "at most"} ${b.max}`;
  const text = lo && hi && !b.minExclusive && !b.maxExclusive ? `${b.min} to ${b.max}` : [lo, hi].filter(Boolean).join(", ");
  return text && unit ? `${text} ${unit}` : text;
}

/** Why a number input's value is out of its range (its min/max attributes), or "". */
function rangeProblem(input) {
  const text = input.value.trim();
  if (text === "" || !input.dataset.range) return "";
  const v = Number(text);
  const min = input.min === "" ? undefined : Number(input.min);
  const max = input.max === "" ? undefined : Number(input.max);
  const low = min !== undefined && (input.dataset.minExclusive ? v <= min : v < min);
  const high = max !== undefined && (input.dataset.maxExclusive ? v >= max : v > max);
  if (Number.isFinite(v) && !low && !high) return "";
  return `${input.dataset.label || input.dataset.path}: ${text} is outside the allowed range, ${input.dataset.range}.`;
}

const round = (v) => Number(Number(v).toPrecision(6));
const round4 = (v) => Number(Number(v).toPrecision(4));
const roundSpec = (v) => Number(v.toPrecision(12));
const cssEscape = (s) => (window.CSS && CSS.escape ? CSS.escape(s) : s.replace(/"/g, '\\"'));
