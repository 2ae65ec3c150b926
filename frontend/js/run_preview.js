// A run's preview: every column decimated to about 2000 samples, in one
// binary request (`GET /api/runs/{id}/preview`, float32), which the worker
// publishes before it stores the run file. The queue looks for it as soon as
// a run launched here has been simulated (`fetchEarlyPreview`); the Results
// view then draws from it at once and waits for the catalog's record
// (`awaitRecord`) for the header, metrics and Bode plot.

import { get, getBinary } from "./api.js";

/** Whether this machine stores numbers little-endian, as the preview does (typed arrays then read it directly). */
const LITTLE_ENDIAN = new Uint8Array(new Uint16Array([1]).buffer)[0] === 1;

/**
 * Decode a binary preview (`GET /api/runs/{id}/preview`, format f32): a 4-byte
 * little-endian header length, a JSON header (`columns`, `rows`, `every`,
 * `n_samples`) and each column's `rows` little-endian float32 values in turn.
 * Answers `{columns, schema, data, every, n_samples}` like a `/traces` answer, each
 * column a Float64Array (non-finite values as NaN, which the plots leave as gaps).
 */
export function decodePreview(buffer) {
  const view = new DataView(buffer);
  if (buffer.byteLength < 4) throw new Error("the preview answer is empty");
  const headLength = view.getUint32(0, true);
  const head = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, headLength)));
  const rows = head.rows;
  const start = 4 + headLength;
  if (buffer.byteLength !== start + head.columns.length * rows * 4) {
    throw new Error(`the preview answer has ${buffer.byteLength} bytes, not the ${start + head.columns.length * rows * 4} its header announces`);
  }
  const data = {};
  head.columns.forEach((c, k) => {
    const base = start + k * rows * 4;
    let col;
    if (LITTLE_ENDIAN) {
      // float32 -> float64 in one native conversion (a Float32Array needs a 4-byte aligned offset)
      const f32 = base % 4 === 0 ? new Float32Array(buffer, base, rows) : new Float32Array(buffer.slice(base, base + rows * 4));
      col = new Float64Array(f32);
    } else {
      col = new Float64Array(rows);
      for (let i = 0; i < rows; i++) col[i] = view.getFloat32(base + 4 * i, true);
    }
    data[c] = col;
  });
  return { columns: head.columns, schema: head.schema, data, every: head.every, n_samples: head.n_samples };
}

/** Previews fetched before their run was opened (the queue's early look), used once. */
const early = new Map();

/** The queue's early preview of `runId`, if it has one (taken: answered once), else undefined. */
export function takeEarlyPreview(runId) {
  const preview = early.get(runId);
  early.delete(runId);
  return preview;
}

/** A run's preview (every column at about 2000 samples), or null where the server has none. */
export async function loadPreview(runId) {
  if (early.has(runId)) {
    const preview = early.get(runId);
    early.delete(runId);
    return preview;
  }
  try {
    return decodePreview(await getBinary(`/api/runs/${runId}/preview`, { format: "f32" }));
  } catch (err) {
    if (err.status === 0) throw err; // the server is not reachable: /traces would not be either
    return null; // an older server or run: fall back to /traces
  }
}

/**
 * The preview of a run whose simulation has ended, if its worker has published
 * it (it does before storing the run file); kept for the Results view, which
 * then draws without asking again. Resolves true when there is one.
 */
export async function fetchEarlyPreview(runId) {
  const preview = await loadPreview(runId);
  if (!preview) return false;
  early.clear(); // only the newest
  early.set(runId, preview);
  return true;
}

/**
 * Wait for a run being stored to reach the catalog: its record, or null after
 * `timeoutMs`. Asked at once, then after `pause(ms)` (50 ms, growing to 1 s;
 * the caller's pause ends early when the job ends); `failed()` answers why the
 * run will never be stored (its job failed), which is thrown; `done()` whether
 * the queue has seen its job end done. A job that ended done while a request
 * was out (its 404 answered before the catalog row) is asked again at once:
 * the pause's early end came before the pause and would be lost.
 */
export async function awaitRecord(runId, isCurrent, { pause, failed, done = () => false }, timeoutMs = 600000) {
  const until = performance.now() + timeoutMs;
  let wait = 50;
  while (isCurrent() && performance.now() < until) {
    const doneBefore = done();
    try {
      return await get(`/api/runs/${runId}`);
    } catch (err) {
      if (err.status !== 404) throw err;
    }
    const why = failed();
    if (why) throw new Error(why);
    if (!doneBefore && done()) continue; // the job's catalog row is committed before its end
    await pause(wait);
    wait = Math.min(wait * 1.5, 1000);
  }
  return null;
}
