// The experiment spec's JSON schema, as the server publishes it in
// /openapi.json: the one source of every form field's allowed range.
//
// A field is named by its pydantic `loc` below the spec, the path a 422 names
// it by: `duration_s`, `body.height_m`, `stimuli.0.push.amplitude_n` (a
// stimulus: its index, then its protocol tag), `controller.modules.ankle.tilt.gain`.

import { get } from "./api.js";

let loading = null;

/**
 * The ExperimentSpec schema, fetched once (a failed fetch is tried again on
 * the next call). Resolves to a `SpecSchema`; rejects with the reason.
 */
export function loadSpecSchema() {
  if (!loading) {
    loading = get("/openapi.json")
      .then((doc) => new SpecSchema(doc))
      .catch((err) => {
        loading = null;
        throw err;
      });
  }
  return loading;
}

export class SpecSchema {
  /** @param {object} doc the OpenAPI document */
  constructor(doc) {
    this.doc = doc;
    // The body the dashboard posts to run an experiment: an ExperimentSpec.
    const body = doc?.paths?.["/api/runs"]?.post?.requestBody?.content?.["application/json"]?.schema;
    this.root = this._deref(body);
    if (!this.root?.properties) throw new Error("/openapi.json has no experiment spec (POST /api/runs)");
  }

  /** The schema of the field at `loc` (a dotted path), or undefined if the spec has none. */
  fieldAt(loc) {
    let node = this.root;
    for (const part of loc.split(".")) {
      node = this._child(this._unwrap(node), part);
      if (node === undefined) return undefined;
    }
    return this._unwrap(node);
  }

  /**
   * The explanation of the field at `loc` (its schema `description`, from the
   * spec's field descriptions), or "" if it has none.
   */
  describe(loc) {
    let node = this.root;
    let text = "";
    for (const part of loc.split(".")) {
      node = this._child(this._unwrap(node), part);
      if (node === undefined) return "";
      text = node.description || "";
    }
    return text || "";
  }

  /**
   * The bounds of a numeric field in spec units: {min, max, minExclusive,
   * maxExclusive}, each absent where the schema has none. Undefined if the
   * spec has no such field.
   */
  boundsAt(loc) {
    const field = this.fieldAt(loc);
    if (field === undefined) return undefined;
    const out = {};
    if (typeof field.exclusiveMinimum === "number") Object.assign(out, { min: field.exclusiveMinimum, minExclusive: true });
    else if (typeof field.minimum === "number") out.min = field.minimum;
    if (typeof field.exclusiveMaximum === "number") Object.assign(out, { max: field.exclusiveMaximum, maxExclusive: true });
    else if (typeof field.maximum === "number") out.max = field.maximum;
    return out;
  }

  _deref(node) {
    let seen = 0;
    while (node?.$ref && seen++ < 32) {
      const parts = node.$ref.replace(/^#\//, "").split("/");
      node = parts.reduce((n, p) => n?.[p.replace(/~1/g, "/").replace(/~0/g, "~")], this.doc);
    }
    return node;
  }

  /** Follow $refs and drop the `null` of an optional field (anyOf [X, null]). */
  _unwrap(node) {
    node = this._deref(node);
    if (node?.anyOf) {
      const real = node.anyOf.filter((n) => n.type !== "null");
      if (real.length === 1) return this._unwrap(real[0]);
    }
    return node;
  }

  _child(node, part) {
    if (!node) return undefined;
    if (node.properties && Object.prototype.hasOwnProperty.call(node.properties, part)) return node.properties[part];
    if (node.type === "array" && node.items && /^\d+$/.test(part)) return node.items;
    if (node.oneOf && node.discriminator?.mapping) {
      const ref = node.discriminator.mapping[part];
      return ref ? { $ref: ref } : undefined;
    }
    // A dict keyed by name (the modules by joint): a key matching the pattern.
    for (const [pattern, value] of Object.entries(node.patternProperties || {})) {
      if (new RegExp(pattern, "u").test(part)) return value;
    }
    if (node.additionalProperties && typeof node.additionalProperties === "object") return node.additionalProperties;
    return undefined;
  }
}
