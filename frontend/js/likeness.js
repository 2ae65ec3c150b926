// The human-likeness score on a scale that says what is human-like.
//
// The yardstick is the distance between two human conditions: the score that
// the Freiburg eyes-open group mean gets against the eyes-closed reference
// (and the reverse), from /ui/human-likeness-scale. A run scored below it is
// closer to the human mean than humans with the other vision condition are.
// Zones: green up to that distance, amber up to twice it, red beyond.

import { get } from "./api.js";
import { h } from "./dom.js";

let scalePromise = null;
function loadScale() {
  scalePromise ??= get("/ui/human-likeness-scale").catch((err) => {
    scalePromise = null;
    throw err;
  });
  return scalePromise;
}

/** The verdict of a score against the human yardstick `spread`. */
export function likenessZone(score, spread) {
  if (score <= spread) return { zone: "good", text: "human-like: closer to the human mean than the other human condition" };
  if (score <= 2 * spread) return { zone: "fair", text: "less human-like: up to twice the distance between the human conditions" };
  return { zone: "poor", text: "not human-like: more than twice the distance between the human conditions" };
}

const f2 = (v) => Number(v).toFixed(2);
const VISION = { closed: "eyes closed", open: "eyes open" };

/**
 * The band for a run's human-likeness answer (`frf.human_likeness`): filled
 * once the scale has loaded. @param {{mean:number, scores:object, vision?:string}} score
 */
export function likenessBand(score) {
  const box = h("figure", { class: "likeness", id: "likeness", "aria-labelledby": "likeness-title" });
  loadScale()
    .then((data) => box.replaceChildren(...bandParts(score, data.scales[score.vision || "closed"] || data.scales.closed)))
    .catch((err) => box.replaceChildren(h("p", { class: "hint" }, `Human-likeness scale unavailable: ${err.message}`)));
  return box;
}

function bandParts(score, scale) {
  const spread = scale.mean;
  const mean = Number(score.mean);
  const top = Math.max(3 * spread, mean * 1.1);
  const pct = (v) => `${(100 * Math.min(v, top)) / top}%`;
  const verdict = likenessZone(mean, spread);
  const vision = VISION[score.vision || "closed"] || score.vision;
  const other = VISION[scale.other] || scale.other;
  const bar = h(
    "div",
    {
      class: "likeness-scale",
      role: "img",
      "aria-label": `Human-likeness scale from 0 to ${f2(top)}: green up to ${f2(spread)}, amber up to ${f2(2 * spread)}, red beyond; this run ${f2(mean)}`,
    },
    h("span", { class: "zone zone-good", style: `width: ${pct(spread)}` }),
    h("span", { class: "zone zone-fair", style: `width: calc(${pct(2 * spread)} - ${pct(spread)})` }),
    h("span", { class: "zone zone-poor" }),
    h("span", { class: "likeness-marker", style: `left: ${pct(mean)}`, "data-score": f2(mean) }),
  );
  const ticks = h(
    "div",
    { class: "likeness-ticks", "aria-hidden": "true" },
    h("span", { style: "left: 0%" }, "0"),
    h("span", { style: `left: ${pct(spread)}` }, f2(spread)),
    h("span", { style: `left: ${pct(2 * spread)}` }, f2(2 * spread)),
  );
  const segments = Object.entries(score.scores || {}).map(([seg, v]) => {
    const human = scale.segments[seg];
    return `${seg} ${f2(v)}${human === undefined ? "" : ` (humans ${f2(human)})`}`;
  });
  return [
    h("figcaption", { id: "likeness-title" }, `Human likeness ${f2(mean)} (0 = the human mean; ${vision}): `, h("strong", { class: `likeness-verdict zone-text-${verdict.zone}` }, verdict.text), "."),
    bar,
    ticks,
    h("p", { class: "hint" }, `${f2(spread)} = distance between the human ${other} and ${vision} group means (Freiburg, 1° PRTS), scored as this run is against the ${vision} reference. Per segment: ${segments.join(", ")}.`),
  ];
}
