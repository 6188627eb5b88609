// The REST API of the README's Server section, with URLs built from the page's own location (never localhost), so the
// dashboard works wherever `pm1r serve` listens, also behind a path prefix. In class mode every request carries this
// browser's credential (classroom.js) as `Authorization: Bearer`; this is the one place requests are made.

import { loadCredential } from './classroom.js';
import { retryAfterSeconds } from './refusals.js';

/** An answer other than 2xx: `status`, the server's `detail` in words, and `retryAfter` (s) when it gave one. */
export class ApiError extends Error {
  constructor(status, detail, retryAfter = null) {
    super(detail);
    this.status = status;
    this.detail = detail;
    this.retryAfter = retryAfter;
  }
}

/** The connection failed (server down, network gone): not an answer at all. */
export class NetworkError extends Error {}

export function apiUrl(path, params = {}) {
  const url = new URL(`api/${path.replace(/^\//, '')}`, document.baseURI);
  for (const [key, value] of Object.entries(params)) {
    if (value !== undefined && value !== null && value !== '') url.searchParams.set(key, String(value));
  }
  return url;
}

let solo = false;
/** The server said it runs solo (GET /api/me): a credential kept from a class is not sent to it. */
export function setSolo(on) {
  solo = on;
}

/** The Bearer token this browser holds (a student's or the teacher's), or '' (solo mode, or not joined). */
export function token() {
  if (solo) return '';
  try { return loadCredential()?.token ?? ''; } catch { return ''; } // (storage refused: no credential)
}

let lost = () => {};
/** `fn(error)` when a request that carried a token is answered 401: the token is no longer valid. */
export function onTokenRefused(fn) {
  lost = fn;
}

async function send(method, url, { body, accept = 'application/json', signal } = {}) {
  const headers = { Accept: accept };
  if (body !== undefined) headers['Content-Type'] = 'application/json';
  const bearer = token();
  if (bearer) headers.Authorization = `Bearer ${bearer}`;
  let response;
  try {
    response = await fetch(url, { method, headers, signal,
      body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (err) {
    if (err?.name === 'AbortError') throw err; // (the caller gave the request up: nothing to say)
    throw new NetworkError(`the server does not answer (${err.message})`);
  }
  if (response.ok) return response;
  const text = await response.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = null; }
  const error = new ApiError(response.status, detailText(data?.detail) || text || response.statusText,
    retryAfterSeconds(response.headers.get('Retry-After')));
  if (response.status === 401 && bearer) lost(error);
  throw error;
}

export async function request(method, path, { body, params, signal } = {}) {
  const response = await send(method, apiUrl(path, params), { body, signal });
  if (response.status === 204) return null;
  const text = await response.text();
  try { return text ? JSON.parse(text) : null; } catch { return null; }
}

/**
 * Save a file the API serves (`href`: a run's CSV, Parquet or recording) as `filename`. A link alone cannot carry
 * the Bearer header, so with a token the file is fetched with it and handed to the browser to save.
 */
export async function download(href, filename) {
  const response = await send('GET', new URL(href, document.baseURI), { accept: '*/*' });
  const url = URL.createObjectURL(await response.blob());
  const a = Object.assign(document.createElement('a'), { href: url, download: filename });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 60_000);
}

// FastAPI's own 422s carry a list of {loc, msg}; pm1r's carry a sentence. Both become one sentence.
function detailText(detail) {
  if (Array.isArray(detail)) {
    return detail.map((d) => `${(d.loc ?? []).filter((p) => p !== 'body').join('.')}: ${d.msg}`).join('; ');
  }
  return typeof detail === 'string' ? detail : detail ? JSON.stringify(detail) : '';
}

export const api = {
  me: () => request('GET', 'me'),
  join: (code, name) => request('POST', 'join', { body: { code, name } }),
  health: () => request('GET', 'health'),
  presets: () => request('GET', 'presets'),
  preset: (name) => request('GET', `presets/${encodeURIComponent(name)}`),
  analysis: (body, signal) => request('POST', 'analysis', { body, signal }),
  identify: (body) => request('POST', 'identifications', { body }),
  tune: (body) => request('POST', 'tunes', { body }),
  tuneGet: (id) => request('GET', `tunes/${encodeURIComponent(id)}`),
  tuneCancel: (id) => request('POST', `tunes/${encodeURIComponent(id)}/cancel`),
  lessons: () => request('GET', 'lessons'),
  lesson: (id) => request('GET', `lessons/${encodeURIComponent(id)}`),
  // `step`: the lesson's step the page shows (0: the first), kept with a student's progress in class mode
  checkLesson: (id, run, step = null) => request('POST', `lessons/${encodeURIComponent(id)}/check`,
    { body: step === null ? { run } : { run, step } }),
  myProgress: () => request('GET', 'me/progress'),
  createRun: (body) => request('POST', 'runs', { body }),
  run: (id) => request('GET', `runs/${id}`),
  rigs: () => request('GET', 'rigs'),
  rigRows: (id, since) => request('GET', `runs/${id}/rig`, { params: { since } }),
  runs: (params) => request('GET', 'runs', { params }),
  patch: (id, body) => request('PATCH', `runs/${id}`, { body }),
  pause: (id) => request('POST', `runs/${id}/pause`),
  resume: (id) => request('POST', `runs/${id}/resume`),
  stop: (id) => request('POST', `runs/${id}/stop`),
  remove: (id) => request('DELETE', `runs/${id}`),
  signals: (id, params) => request('GET', `runs/${id}/signals`, { params }),
  signalsUrl: (id, format) => apiUrl(`runs/${id}/signals`, { format }).href,
  streamTicket: () => request('POST', 'stream-tickets'),
  // a link to the run's recording that needs no token (the Rerun viewer's own fetch cannot send one)
  share: (id) => request('POST', `runs/${id}/shares`),
  // the teacher's console (docs/rest-api.md, "The teacher's console")
  classes: () => request('GET', 'classes'),
  createClass: (name) => request('POST', 'classes', { body: { name } }),
  classRoster: (id) => request('GET', `classes/${id}`),
  rotateCode: (id) => request('POST', `classes/${id}/code`),
  closeCode: (id) => request('DELETE', `classes/${id}/code`),
  pauseClass: (id) => request('POST', `classes/${id}/pause`),
  resumeClass: (id) => request('POST', `classes/${id}/resume`),
  pushClass: (id, body) => request('POST', `classes/${id}/push`, { body }),
  spotlight: (id, body) => request('POST', `classes/${id}/spotlight`, { body }),
  progressCsvUrl: (id) => apiUrl(`classes/${id}/progress.csv`).href,
};
