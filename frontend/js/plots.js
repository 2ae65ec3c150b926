// Interactive plots on uPlot (vendor/uplot, MIT): zoom by dragging, double-click
// to zoom out, hover values in the legend, click a legend entry to hide or show
// a series, a shared cursor across the plots of a view, and a time marker that
// follows the 3D viewer.
//
// Long traces are down-sampled for display: every plot keeps the full arrays
// and draws, per pixel column, the first/min/max/last sample of each series
// (so peaks survive) over the whole record at screen resolution plus the
// zoomed-in range at screen resolution again. A 60 s x 1 kHz record therefore
// draws a few thousand points whatever its length.

import uPlot from "../vendor/uplot/uPlot.esm.js";

const HEIGHT = 220;

/** An axis tick: enough digits that neighbouring ticks differ (never a row of "0"). */
export function tick(v) {
  if (v === null || v === undefined) return "";
  if (v === 0) return "0";
  const a = Math.abs(v);
  if (a < 1e-3 || a >= 1e6) return v.toExponential(1);
  return Number(v.toPrecision(4)).toString();
}

/**
 * `values` as a Float64Array times `scale`, a missing value (`null` in a JSON
 * answer) as NaN. A Float64Array at scale 1 is answered as it is (not copied):
 * the plots only read their arrays.
 */
export function toFloat64(values, scale = 1) {
  if (values instanceof Float64Array && scale === 1) return values;
  const n = values.length;
  const out = new Float64Array(n);
  for (let i = 0; i < n; i++) {
    const v = values[i];
    out[i] = v === null || v === undefined ? NaN : v * scale;
  }
  return out;
}

/**
 * Mark (`marks[i] = 1`) the samples that represent [i0, i1) in `buckets`
 * columns: each bucket's first and last sample and each series' min and max.
 * Every sample is marked where the range has no more than 4 per bucket.
 *
 * @param {Float64Array[]} ys  the series
 * @param {Uint8Array} marks  one flag per sample, set here
 */
export function bucketMarks(ys, i0, i1, buckets, marks) {
  const n = i1 - i0;
  if (n <= 0) return marks;
  if (n <= buckets * 4) {
    marks.fill(1, i0, i1);
    return marks;
  }
  const size = n / buckets;
  for (let b = 0; b < buckets; b++) {
    const s = i0 + Math.floor(b * size);
    const e = Math.min(i1, i0 + Math.floor((b + 1) * size));
    if (e <= s) continue;
    marks[s] = 1;
    marks[e - 1] = 1;
    for (const y of ys) {
      let lo = s, hi = s;
      for (let i = s + 1; i < e; i++) {
        const v = y[i];
        if (v < y[lo]) lo = i;
        if (v > y[hi]) hi = i;
      }
      marks[lo] = 1;
      marks[hi] = 1;
    }
  }
  return marks;
}

/** Whether `a` holds a NaN. */
function hasNaN(a) {
  for (let i = 0; i < a.length; i++) if (a[i] !== a[i]) return true;
  return false;
}

/** `a` for uPlot: a NaN (a missing value) as null, which uPlot draws as a gap; NaN would spoil the range. */
function withGaps(a) {
  return hasNaN(a) ? Array.from(a, (v) => (v !== v ? null : v)) : a;
}

/** First index with x[i] >= v (x ascending). */
export function lowerBound(x, v) {
  let lo = 0, hi = x.length;
  while (lo < hi) {
    const mid = (lo + hi) >> 1;
    if (x[mid] < v) lo = mid + 1;
    else hi = mid;
  }
  return lo;
}

function markerPlugin(plot) {
  return {
    hooks: {
      draw: [
        (u) => {
          const t = plot.markerTime;
          if (t === null || t === undefined) return;
          const { min, max } = u.scales.x;
          if (t < min || t > max) return;
          const x = Math.round(u.valToPos(t, "x", true));
          const ctx = u.ctx;
          ctx.save();
          ctx.strokeStyle = "#c2410c";
          ctx.lineWidth = 2 * devicePixelRatio;
          ctx.beginPath();
          ctx.moveTo(x, u.bbox.top);
          ctx.lineTo(x, u.bbox.top + u.bbox.height);
          ctx.stroke();
          ctx.restore();
        },
      ],
    },
  };
}

/**
 * One time-trace plot.
 *
 * @param {HTMLElement} container
 * @param {object} o
 * @param {string} o.title
 * @param {Float64Array|number[]} o.x  time, s
 * @param {number} [o.width]  px (default: the container's width, which costs a layout)
 * @param {Array<{label:string, unit:string, color:string, values:ArrayLike<number>, scale?:string, dash?:number[]}>} o.series
 * @param {string} [o.syncKey]  plots with the same key share the cursor
 * @param {(t:number)=>void} [o.onHover]  called with the hovered time
 */
export class TracePlot {
  constructor(container, o) {
    this.container = container;
    /** The options apart from the values (for :meth:`signature`). */
    this.options = { title: o.title, height: o.height, syncKey: o.syncKey, series: o.series.map(({ values, ...look }) => look) };
    this.x = toFloat64(o.x);
    this.ys = o.series.map((s) => toFloat64(s.values));
    this.markerTime = null;
    this.onHover = o.onHover || null;
    this._resampling = false;
    const units = [...new Set(o.series.map((s) => s.scale || s.unit))];
    const scales = { x: { time: false } };
    for (const u of units) scales[u] = { auto: true };
    const axes = [{ label: "time (s)", labelSize: 18, size: 36 }];
    units.slice(0, 2).forEach((u, i) => {
      axes.push({ scale: u, label: u, labelSize: 18, size: 56, side: i === 0 ? 3 : 1, grid: { show: i === 0 }, values: (pl, splits) => splits.map(tick) });
    });
    const opts = {
      title: o.title,
      width: Math.max(MIN_WIDTH, o.width || container.clientWidth || 600),
      height: o.height || HEIGHT,
      scales,
      axes,
      series: [
        { label: "t (s)", value: (u, v) => (v === null || v === undefined ? "–" : v.toFixed(3)) },
        ...o.series.map((s) => ({
          label: s.unit ? `${s.label} (${s.unit})` : s.label,
          stroke: s.color,
          // 1 px: a software canvas (chromium without a GPU) strokes it as a
          // hairline, not as a filled outline (draw-only opens 110/94 -> 92/29 ms)
          width: 1,
          scale: s.scale || s.unit,
          dash: s.dash,
          value: (u, v) => (v === null || v === undefined ? "–" : Number(v.toPrecision(4)).toString()),
        })),
      ],
      cursor: {
        sync: o.syncKey ? { key: o.syncKey } : undefined,
        drag: { x: true, y: false },
      },
      legend: { live: true },
      plugins: [markerPlugin(this)],
      hooks: {
        setScale: [(u, key) => key === "x" && this._resample()],
        setCursor: [
          (u) => {
            const i = u.cursor.idx;
            if (this.onHover && i !== null && i !== undefined && u.data[0][i] !== undefined) {
              this.onHover(u.data[0][i]);
            }
          },
        ],
      },
    };
    this.u = new uPlot(opts, this._display(0, this.x.length, opts.width), container);
    this._observer = new ResizeObserver(() => this.resize());
    this._observer.observe(container);
  }

  /**
   * Displayed arrays for the view [i0, i1): whole record + view, each at
   * screen resolution. A record of no more than 4 samples per pixel column is
   * drawn as it is (its own arrays, not copied).
   */
  _display(i0, i1, width) {
    const n = this.x.length;
    const buckets = Math.max(100, Math.floor(width));
    if (n <= buckets * 4) return [this.x, ...this.ys.map(withGaps)];
    const marks = bucketMarks(this.ys, 0, n, buckets, new Uint8Array(n));
    if (i0 > 0 || i1 < n) bucketMarks(this.ys, i0, i1, buckets, marks);
    let count = 0;
    for (let i = 0; i < n; i++) count += marks[i];
    const order = new Int32Array(count);
    for (let i = 0, k = 0; i < n; i++) if (marks[i]) order[k++] = i;
    const pick = (arr) => {
      const out = new Float64Array(count);
      for (let k = 0; k < count; k++) out[k] = arr[order[k]];
      return out;
    };
    return [pick(this.x), ...this.ys.map((y) => withGaps(pick(y)))];
  }

  _resample() {
    if (this._resampling || !this.u) return;
    const { min, max } = this.u.scales.x;
    if (min === null || max === null || min === undefined) return;
    const i0 = Math.max(0, lowerBound(this.x, min) - 1);
    const i1 = Math.min(this.x.length, lowerBound(this.x, max) + 1);
    this._resampling = true;
    try {
      this.u.setData(this._display(i0, i1, this.u.bbox.width / devicePixelRatio), false);
    } finally {
      this._resampling = false;
    }
  }

  /**
   * What a plot of options `o` looks like apart from its values (title, height
   * and each series' label, unit, colour, dash and scale): two plots of one
   * signature differ only in their arrays, so one can show the other's data
   * (:meth:`show`) instead of being built anew.
   */
  static signature(o) {
    const series = o.series.map((s) => [s.label, s.unit, s.color, s.dash || null, s.scale || null]);
    return JSON.stringify([o.title, o.height || HEIGHT, o.syncKey || null, series]);
  }

  /**
   * Show other arrays of the same signature (a new run of the same layout) in
   * `container`, instead of building a new plot: the chart, its canvases and
   * legend are moved there and drawn once with the new data, the whole record
   * in view. `width` (px): as measured by the caller (0: keep this plot's).
   *
   * @param {HTMLElement} container
   * @param {Float64Array|number[]} x  time, s
   * @param {ArrayLike<number>[]} values  one array per series, in the signature's order
   */
  show(container, x, values, width = 0) {
    if (container !== this.container) {
      container.append(this.u.root);
      this._observer.disconnect();
      this._observer.observe(container);
      this.container = container;
    }
    this.x = toFloat64(x);
    this.ys = values.map((v) => toFloat64(v));
    const w = width > 0 ? Math.max(MIN_WIDTH, width) : this.u.width;
    if (Math.abs(w - this.u.width) > 2) this.u.setSize({ width: w, height: this.u.height });
    this._resampling = true; // setData's own setScale must not resample the arrays again
    try {
      this.u.setData(this._display(0, this.x.length, this.u.width), true);
    } finally {
      this._resampling = false;
    }
  }

  /** Draw the 3D viewer's time as a vertical line (null hides it). */
  setMarker(t) {
    this.markerTime = t;
    this.u.redraw(false, false);
  }

  /** Number of points drawn now (for tests). */
  get drawnPoints() {
    return this.u.data[0].length;
  }

  resize() {
    const w = this.container.clientWidth;
    if (w > 0 && Math.abs(w - this.u.width) > 2) this.u.setSize({ width: Math.max(MIN_WIDTH, w), height: this.u.height });
  }

  destroy() {
    this._observer.disconnect();
    this.u.destroy();
  }
}

/** The narrowest plot (px): a 390 px phone leaves about 350 px for it. */
const MIN_WIDTH = 240;

/** Keep uPlot charts as wide as their container as the window changes. */
export function followWidth(container, plots) {
  const observer = new ResizeObserver(() => {
    const w = container.clientWidth;
    for (const u of plots) if (w > 0 && Math.abs(w - u.width) > 2) u.setSize({ width: Math.max(MIN_WIDTH, w), height: u.height });
  });
  observer.observe(container);
  return observer;
}

/**
 * Points of y against x (a sweep: a metric against a swept parameter), one
 * series per group, sorted by x.
 */
export function scatterPlot(container, { title, xLabel, yLabel, groups }) {
  const xs = [...new Set(groups.flatMap((g) => g.x))].sort((a, b) => a - b);
  const data = [Float64Array.from(xs)];
  for (const g of groups) {
    const col = new Array(xs.length).fill(null);
    g.x.forEach((x, i) => {
      col[xs.indexOf(x)] = g.y[i];
    });
    data.push(col);
  }
  const u = new uPlot(
    {
      title,
      width: Math.max(MIN_WIDTH, container.clientWidth || 600),
      height: 260,
      scales: { x: { time: false } },
      axes: [{ label: xLabel }, { label: yLabel, size: 60 }],
      series: [
        { label: xLabel },
        ...groups.map((g) => ({
          label: g.label,
          stroke: g.color,
          width: 1,
          spanGaps: true,
          points: { show: true, size: 8, fill: g.color },
        })),
      ],
    },
    data,
    container,
  );
  followWidth(container, [u]);
  return u;
}

/** A Bode plot (gain on log axes, phase in deg) of reference and simulated FRFs. */
export function bodePlots(container, curves) {
  const freqs = [...new Set(curves.flatMap((c) => c.frequency_hz))].sort((a, b) => a - b);
  const col = (c, key) =>
    freqs.map((f) => {
      const i = c.frequency_hz.indexOf(f);
      return i < 0 ? null : c[key][i];
    });
  const series = (key) => [
    { label: "f (Hz)" },
    ...curves.map((c) => ({
      label: key === "gain" ? `${c.label}${c.gainUnit ? ` (${c.gainUnit})` : ""}` : `${c.label} (deg)`,
      stroke: c.color,
      width: c.reference ? 3 : 1.5,
      dash: c.reference ? [6, 4] : undefined,
      spanGaps: true,
      points: { show: true, size: 6 },
      value: (u, v) => (v === null || v === undefined ? "–" : Number(v.toPrecision(3)).toString()),
    })),
  ];
  const width = Math.max(MIN_WIDTH, container.clientWidth || 600);
  const xAxis = { label: "frequency (Hz)", values: (u, splits) => splits.map(tick) };
  // The data's own frequency range (a log axis otherwise runs on to the next decade, 10 Hz).
  const lo = freqs[0], hi = freqs.at(-1);
  const xScale = { time: false, distr: 3, range: () => [lo / 1.12, hi * 1.12] };
  const units = [...new Set(curves.map((c) => c.gainUnit).filter(Boolean))];
  const gain = new uPlot(
    {
      title: "Gain",
      width,
      height: 220,
      scales: { x: xScale, y: { distr: 3 } },
      axes: [xAxis, { label: `gain (${units.join(", ") || "deg/deg"})`, size: 60 }],
      series: series("gain"),
    },
    [freqs, ...curves.map((c) => col(c, "gain"))],
    container,
  );
  const phase = new uPlot(
    {
      title: "Phase",
      width,
      height: 220,
      scales: { x: xScale },
      axes: [xAxis, { label: "phase (deg)", size: 60 }],
      series: series("phase_deg"),
    },
    [freqs, ...curves.map((c) => col(c, "phase_deg"))],
    container,
  );
  followWidth(container, [gain, phase]);
  return [gain, phase];
}
