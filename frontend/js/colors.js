// One colour per run in a comparison. The 3D viewer tints its ghosts with the
// same list in the same order (backend/declab/viewer/app.py, PALETTE).
export const PALETTE = [
  "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#e377c2", "#8c564b",
];

// Colours for the series of one run's plot (several signals, one run).
export const SERIES = [
  "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#7f7f7f",
];

export const runColor = (i) => PALETTE[i % PALETTE.length];
export const seriesColor = (i) => SERIES[i % SERIES.length];
