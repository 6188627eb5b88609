// The REST API of the README's Server section, with URLs built from the page's own location (never localhost), so the
// dashboard works wherever `pm1r serve` listens, also behind a path prefix.

const TOKEN_KEY = 'pm1r-token';

/** An answer other than 2xx: `status` and the server's `detail` in words. */
export class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
    this.detail = detail;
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

export function token() {
  return sessionStorage.getItem(TOKEN_KEY) || '';
}

export function setToken(value) {
  if (value) sessionStorage.setItem(TOKEN_KEY, value);
  else sessionStorage.removeItem(TOKEN_KEY);
}

export async function request(method, path, { body, params } = {}) {
  const headers = { Accept: 'application/json' };
  if (body !== undefined) headers['Content-Type'] = 'application/json';
  if (token() && method !== 'GET') headers.Authorization = `Bearer ${token()}`;
  let response;
  try {
    response = await fetch(apiUrl(path, params), { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  } catch (err) {
    throw new NetworkError(`the server does not answer (${err.message})`);
  }
  if (response.status === 204) return null;
  const text = await response.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = null; }
  if (!response.ok) throw new ApiError(response.status, detailText(data?.detail) || text || response.statusText);
  return data;
}

// FastAPI's own 422s carry a list of {loc, msg}; pm1r's carry a sentence. Both become one sentence.
function detailText(detail) {
  if (Array.isArray(detail)) {
    return detail.map((d) => `${(d.loc ?? []).filter((p) => p !== 'body').join('.')}: ${d.msg}`).join('; ');
  }
  return typeof detail === 'string' ? detail : detail ? JSON.stringify(detail) : '';
}

export const api = {
  health: () => request('GET', 'health'),
  presets: () => request('GET', 'presets'),
  preset: (name) => request('GET', `presets/${encodeURIComponent(name)}`),
  analysis: (body) => request('POST', 'analysis', { body }),
  lessons: () => request('GET', 'lessons'),
  lesson: (id) => request('GET', `lessons/${encodeURIComponent(id)}`),
  checkLesson: (id, run) => request('POST', `lessons/${encodeURIComponent(id)}/check`, { body: { run } }),
  createRun: (body) => request('POST', 'runs', { body }),
  run: (id) => request('GET', `runs/${id}`),
  runs: (params) => request('GET', 'runs', { params }),
  patch: (id, body) => request('PATCH', `runs/${id}`, { body }),
  pause: (id) => request('POST', `runs/${id}/pause`),
  resume: (id) => request('POST', `runs/${id}/resume`),
  stop: (id) => request('POST', `runs/${id}/stop`),
  remove: (id) => request('DELETE', `runs/${id}`),
  signals: (id, params) => request('GET', `runs/${id}/signals`, { params }),
  signalsUrl: (id, format) => apiUrl(`runs/${id}/signals`, { format }).href,
  streamTicket: () => request('POST', 'stream-tickets'),
};
