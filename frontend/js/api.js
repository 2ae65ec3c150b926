// The lab server's REST API (same origin as this page) and its error shapes.
//
// Every call goes through `request`: JSON in and out, the API key (when the
// server asks for one) as a bearer token, and errors as `ApiError` carrying
// the HTTP status and, for a 422, pydantic's error list (`errors`).

const KEY_STORAGE = "declab.apiKey";

export class ApiError extends Error {
  /** @param {number} status @param {string} message @param {Array<object>} errors */
  constructor(status, message, errors = []) {
    super(message);
    this.status = status;
    this.errors = errors;
  }
}

export function apiKey() {
  return localStorage.getItem(KEY_STORAGE) || "";
}

export function setApiKey(key) {
  if (key) localStorage.setItem(KEY_STORAGE, key);
  else localStorage.removeItem(KEY_STORAGE);
}

function headers(extra = {}) {
  const h = { ...extra };
  const key = apiKey();
  if (key) h.Authorization = `Bearer ${key}`;
  return h;
}

/** Build `path?query` from an object; arrays repeat the key, null/"" are dropped. */
export function withQuery(path, query = {}) {
  const params = new URLSearchParams();
  for (const [k, v] of Object.entries(query)) {
    if (v === null || v === undefined || v === "") continue;
    for (const item of Array.isArray(v) ? v : [v]) {
      if (item !== null && item !== undefined && item !== "") params.append(k, String(item));
    }
  }
  const q = params.toString();
  return q ? `${path}?${q}` : path;
}

export async function request(method, path, body) {
  const init = { method, headers: headers(body === undefined ? {} : { "Content-Type": "application/json" }) };
  if (body !== undefined) init.body = JSON.stringify(body);
  let response;
  try {
    response = await fetch(path, init);
  } catch (err) {
    throw new ApiError(0, `the lab server is not reachable (${err.message})`);
  }
  const text = await response.text();
  let payload = null;
  try {
    payload = text ? JSON.parse(text) : null;
  } catch {
    payload = text;
  }
  if (!response.ok) {
    const detail = payload && typeof payload === "object" ? payload.detail : payload;
    if (Array.isArray(detail)) {
      const first = detail[0] || {};
      throw new ApiError(response.status, first.msg || "invalid request", detail);
    }
    throw new ApiError(response.status, typeof detail === "string" ? detail : `HTTP ${response.status}`);
  }
  return payload;
}

export const get = (path, query) => request("GET", withQuery(path, query));

/** GET a binary answer as an ArrayBuffer (errors as `request` reports them). */
export async function getBinary(path, query) {
  let response;
  try {
    response = await fetch(withQuery(path, query), { headers: headers() });
  } catch (err) {
    throw new ApiError(0, `the lab server is not reachable (${err.message})`);
  }
  if (!response.ok) {
    let detail = `HTTP ${response.status}`;
    try {
      const payload = await response.json();
      if (typeof payload?.detail === "string") detail = payload.detail;
      else if (Array.isArray(payload?.detail)) detail = payload.detail[0]?.msg || detail;
    } catch {
      // not JSON: keep the status
    }
    throw new ApiError(response.status, detail);
  }
  return response.arrayBuffer();
}
export const post = (path, body) => request("POST", path, body);

/** Download a URL of this server as a file (sends the API key, so no plain link). */
export async function download(path, filename) {
  const response = await fetch(path, { headers: headers() });
  if (!response.ok) throw new ApiError(response.status, `download failed: HTTP ${response.status}`);
  saveBlob(await response.blob(), filename);
}

export function saveBlob(blob, filename) {
  const url = URL.createObjectURL(blob);
  const a = document.createElement("a");
  a.href = url;
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
}
