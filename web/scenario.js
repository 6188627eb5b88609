// Scenarios as plain data: dotted paths into them (the server's override syntax), the overrides that turn a
// preset into the edited scenario, and the share link that carries a preset plus those overrides.
// Pure functions: no DOM, so `node --test web/tests/` covers them.

/** Split a dotted path, "reference.extra.0.amplitude" -> ["reference", "extra", "0", "amplitude"]. */
export function splitPath(path) {
  return String(path).split('.').filter((p) => p !== '');
}

/** The value at a dotted path, or undefined. */
export function getPath(obj, path) {
  let node = obj;
  for (const key of splitPath(path)) {
    if (node === null || typeof node !== 'object' || !(key in node)) return undefined;
    node = node[key];
  }
  return node;
}

/** A deep copy of plain JSON data. */
export function clone(value) {
  return value === undefined ? undefined : JSON.parse(JSON.stringify(value));
}

/** A copy of `obj` with the value at `path` set (`null` on a lane removes it, as the server does). */
export function setPath(obj, path, value) {
  const out = clone(obj) ?? {};
  const keys = splitPath(path);
  let node = out;
  keys.slice(0, -1).forEach((key, i) => {
    if (node[key] === null || typeof node[key] !== 'object') node[key] = /^\d+$/.test(keys[i + 1]) ? [] : {};
    node = node[key];
  });
  const last = keys[keys.length - 1];
  if (value === null && keys.length === 2 && keys[0] === 'lanes') delete node[last];
  else node[last] = clone(value);
  return out;
}

const same = (a, b) => JSON.stringify(a) === JSON.stringify(b);
const isObject = (v) => v !== null && typeof v === 'object' && !Array.isArray(v);

// Labels, not physics: a changed name or description never becomes an override.
const IGNORED = new Set(['name', 'description']);

/**
 * The dotted-path overrides that turn `base` into `current`: changed leaves by path, a lane added as its whole
 * object, a lane removed as null; a list (reference.extra, ...) item by item while it keeps its length
 * (`reference.extra.0.amplitude`), else as the whole list.
 */
export function diffOverrides(base, current, prefix = '') {
  const out = {};
  for (const key of Object.keys(current ?? {})) {
    if (!prefix && IGNORED.has(key)) continue;
    const path = prefix ? `${prefix}.${key}` : key;
    const a = base?.[key];
    const b = current[key];
    const sameList = Array.isArray(a) && Array.isArray(b) && a.length === b.length
      && a.every((item, i) => isObject(item) && isObject(b[i]));
    if (sameList) {
      a.forEach((item, i) => Object.assign(out, diffOverrides(item, b[i], `${path}.${i}`)));
    } else if (isObject(a) && isObject(b) && !(prefix === 'lanes' && a.controller !== b.controller)) {
      Object.assign(out, diffOverrides(a, b, path));
    } else if (!same(a, b)) {
      out[path] = clone(b);
    }
  }
  if (prefix === 'lanes') {
    for (const key of Object.keys(base ?? {})) {
      if (!(key in (current ?? {}))) out[prefix ? `${prefix}.${key}` : key] = null;
    }
  }
  return out;
}

/** `base` with every override applied, in order. */
export function applyOverrides(base, overrides) {
  let out = clone(base);
  for (const [path, value] of Object.entries(overrides ?? {})) out = setPath(out, path, value);
  return out;
}

// A share link is the hash "preset=C2&pace=2&lanes.adrc.omega=200&disturbance.where=load": readable, and each
// override in the syntax of `pm1r run --set`. Numbers, booleans and null are written bare, strings bare unless
// they would read back as something else, objects and lists as JSON.
const RESERVED = new Set(['preset', 'pace', 'teacher']); // (teacher: the teacher link's token, never an override)

function encodeValue(value) {
  if (typeof value === 'string') {
    let readsBack;
    try { readsBack = JSON.parse(value); } catch { readsBack = value; }
    return readsBack === value ? value : JSON.stringify(value);
  }
  return JSON.stringify(value);
}

function decodeValue(text) {
  try { return JSON.parse(text); } catch { return text; }
}

/** The URL hash (without '#') for a preset, the overrides on top of it and the pace. */
export function encodeShare({ preset, overrides = {}, pace } = {}) {
  const params = new URLSearchParams();
  if (preset) params.set('preset', preset);
  if (pace !== undefined && pace !== null) params.set('pace', String(pace));
  for (const path of Object.keys(overrides).sort()) params.set(path, encodeValue(overrides[path]));
  return params.toString();
}

/** The preset, overrides and pace of a URL hash (with or without '#'); unknown parts are kept as overrides. */
export function decodeShare(hash) {
  const params = new URLSearchParams(String(hash ?? '').replace(/^#/, ''));
  const out = { preset: null, pace: null, overrides: {} };
  for (const [key, text] of params) {
    if (key === 'preset') out.preset = text;
    else if (key === 'pace') out.pace = text === 'max' ? 'max' : Number(text);
    else if (!RESERVED.has(key) && /^[A-Za-z_][\w-]*(\.[\w-]+)*$/.test(key)) out.overrides[key] = decodeValue(text);
  }
  return out;
}

/**
 * The field an API error names, e.g. "lanes.adrc.omega = 2500.0 rad/s with ts ..." -> "lanes.adrc.omega";
 * null when the message names no field.
 */
export function errorField(detail) {
  const m = /^([A-Za-z_][\w-]*(?:\.[\w-]+)*)(?: = |: )/.exec(String(detail ?? ''));
  return m ? m[1] : null;
}
