// An accessibility check of the page as it is (run with page.evaluate): the
// serious problems axe-core would report for this dashboard, without axe-core
// (it cannot come from a CDN). Returns a list of problems; [] is a pass.
//
// - every visible form control has an accessible name (label, aria-label, aria-labelledby);
// - every visible button and link has a name;
// - images have alt text; ids are unique; aria-controls/aria-labelledby/for point to elements;
// - tabs sit in a tablist, tab panels are labelled;
// - visible text has 4.5:1 contrast against its background (3:1 when large).
() => {
  const problems = [];
  const visible = (el) => {
    const s = getComputedStyle(el);
    const r = el.getBoundingClientRect();
    return s.visibility !== "hidden" && s.display !== "none" && r.width > 0 && r.height > 0 && !el.closest("[hidden],[aria-hidden=true]");
  };
  const describe = (el) => `${el.tagName.toLowerCase()}${el.id ? "#" + el.id : ""}${el.className && typeof el.className === "string" ? "." + el.className.split(" ")[0] : ""}`;
  const name = (el) => {
    if (el.getAttribute("aria-label")?.trim()) return true;
    const by = el.getAttribute("aria-labelledby");
    if (by && by.split(/\s+/).some((id) => document.getElementById(id)?.textContent.trim())) return true;
    if (el.id && document.querySelector(`label[for="${CSS.escape(el.id)}"]`)?.textContent.trim()) return true;
    if (el.closest("label")?.textContent.trim()) return true;
    if (["BUTTON", "A", "SUMMARY", "OPTION"].includes(el.tagName) && el.textContent.trim()) return true;
    if (el.getAttribute("title")?.trim()) return true;
    return false;
  };
  for (const el of document.querySelectorAll("input, select, textarea")) {
    if (el.type === "hidden" || !visible(el)) continue;
    if (!name(el)) problems.push(`form control without a name: ${describe(el)}`);
  }
  for (const el of document.querySelectorAll("button, a[href], summary")) {
    if (visible(el) && !name(el)) problems.push(`${el.tagName.toLowerCase()} without a name: ${describe(el)}`);
  }
  for (const img of document.querySelectorAll("img")) if (!img.hasAttribute("alt")) problems.push(`img without alt: ${img.src}`);
  const ids = {};
  for (const el of document.querySelectorAll("[id]")) ids[el.id] = (ids[el.id] || 0) + 1;
  for (const [id, n] of Object.entries(ids)) if (n > 1) problems.push(`duplicate id ${id} (${n}×)`);
  for (const el of document.querySelectorAll("[aria-controls],[aria-labelledby],label[for]")) {
    const refs = (el.getAttribute("aria-controls") || el.getAttribute("aria-labelledby") || el.getAttribute("for")).split(/\s+/);
    for (const r of refs) if (r && !document.getElementById(r)) problems.push(`${describe(el)} points to a missing id ${r}`);
  }
  for (const tab of document.querySelectorAll("[role=tab]")) if (!tab.closest("[role=tablist]")) problems.push(`tab outside a tablist: ${describe(tab)}`);
  for (const p of document.querySelectorAll("[role=tabpanel]")) if (!name(p)) problems.push(`unlabelled tab panel ${describe(p)}`);

  // Contrast of text: the element's colour against the first opaque background behind it.
  const rgb = (s) => {
    const m = s.match(/rgba?\(([^)]+)\)/);
    if (!m) return null;
    const [r, g, b, a = 1] = m[1].split(/[ ,/]+/).filter(Boolean).map(Number);
    return { r, g, b, a };
  };
  const lum = ({ r, g, b }) => [r, g, b].map((v) => v / 255).map((v) => (v <= 0.03928 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4)).reduce((acc, v, i) => acc + v * [0.2126, 0.7152, 0.0722][i], 0);
  const background = (el) => {
    for (let n = el; n; n = n.parentElement) {
      const c = rgb(getComputedStyle(n).backgroundColor);
      if (c && c.a > 0.9) return c;
      if (getComputedStyle(n).backgroundImage !== "none") return null; // unknown: skip
    }
    return { r: 255, g: 255, b: 255, a: 1 };
  };
  const seen = new Set();
  const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
  for (let t = walker.nextNode(); t; t = walker.nextNode()) {
    const el = t.parentElement;
    if (!t.textContent.trim() || seen.has(el) || !visible(el) || el.closest("canvas,svg,iframe,option,.u-legend .u-marker")) continue;
    seen.add(el);
    const s = getComputedStyle(el);
    const fg = rgb(s.color);
    const bg = background(el);
    if (!fg || !bg) continue;
    if (el.closest("button:disabled")) continue; // disabled controls are exempt
    const [a, b] = [lum(fg), lum(bg)].sort((x, y) => y - x);
    const ratio = (a + 0.05) / (b + 0.05);
    const size = parseFloat(s.fontSize);
    const large = size >= 24 || (size >= 18.66 && Number(s.fontWeight) >= 700);
    if (ratio < (large ? 3 : 4.5) - 0.01) problems.push(`contrast ${ratio.toFixed(2)}:1 of "${t.textContent.trim().slice(0, 40)}" in ${describe(el)}`);
  }
  return problems;
}
