import assert from 'node:assert/strict';
import { readdirSync, readFileSync } from 'node:fs';
import { dirname, join, relative } from 'node:path';
import { test } from 'node:test';
import { fileURLToPath } from 'node:url';

import * as events from '../events.js';

const WEB = join(dirname(fileURLToPath(import.meta.url)), '..');
const TABLES = { EVENTS: events.EVENTS, SWEEP_EVENTS: events.SWEEP_EVENTS, STREAM: events.STREAM };
// modules whose names are still bare strings: each must be a declared one all the same
const BARE_ALLOWED = new Set(['lessons.js', 'learn.js', 'analysis.js']);

/** The page's modules: web/*.js and every .js below web/ but node_modules and the tests. */
function modules(dir = WEB) {
  return readdirSync(dir, { withFileTypes: true }).flatMap((entry) => {
    const path = join(dir, entry.name);
    if (entry.isDirectory()) return ['node_modules', 'tests'].includes(entry.name) ? [] : modules(path);
    return entry.name.endsWith('.js') ? [path] : [];
  });
}

const STRINGS = /'([^'\\]*)'/g;

/** The event names a module's source uses: `bare` as string literals, `named` as TABLE.key. */
export function namesIn(source) {
  const bare = [];
  // a store's update, emit or on (any receiver named ...store), a stream's onState, or a stream state compared
  const streamStates = Object.values(events.STREAM).join('|');
  const calls = new RegExp(String.raw`\b\w*[sS]tore\.(?:update|emit|on)\(\s*(\[[^\]]*\]|'[^']*')|\bonState\(\s*('[^']*')`
    + String.raw`|\bstate === ('(?:${streamStates})')`, 'g');
  for (const m of source.matchAll(calls)) {
    for (const s of (m[1] ?? m[2] ?? m[3]).matchAll(STRINGS)) bare.push(s[1]);
  }
  const named = [...source.matchAll(/\b(EVENTS|SWEEP_EVENTS|STREAM)\.([A-Za-z]\w*)/g)].map((m) => [m[1], m[2]]);
  return { bare, named };
}

test('the scanner finds bare names and named ones, in a call or a list of names', () => {
  const found = namesIn(`store.on(['phase', 'run'], f); this.store.emit('server-lost'); this.onState('open', 1);
    store.update(EVENTS.phase, {}); if (state === STREAM.refused) x(); if (state === 'closed') y(); sweepStore.on(SWEEP_EVENTS.grid, g);`);
  assert.deepEqual(found.bare, ['phase', 'run', 'server-lost', 'open', 'closed']);
  assert.deepEqual(found.named, [['EVENTS', 'phase'], ['STREAM', 'refused'], ['SWEEP_EVENTS', 'grid']]);
});

test('the tables are frozen, their values unique within each', () => {
  for (const [name, table] of Object.entries(TABLES)) {
    assert.equal(Object.isFrozen(table), true, name);
    const values = Object.values(table);
    assert.equal(new Set(values).size, values.length, `${name} has a value twice`);
    assert.ok(values.every((v) => typeof v === 'string' && /^[a-z]+(-[a-z]+)*$/.test(v)), name);
  }
});

test('every event name the modules dispatch or listen for is a declared one, and named, not spelt out', () => {
  const everything = new Set(Object.values(TABLES).flatMap((t) => Object.values(t)));
  let uses = 0;
  for (const path of modules()) {
    const file = relative(WEB, path);
    const { bare, named } = namesIn(readFileSync(path, 'utf8'));
    for (const [table, key] of named) {
      assert.ok(Object.hasOwn(TABLES[table], key), `${file}: ${table}.${key} is not declared in events.js`);
    }
    if (BARE_ALLOWED.has(file)) {
      for (const name of bare) assert.ok(everything.has(name), `${file}: '${name}' is not declared in events.js`);
    } else {
      assert.deepEqual(bare, [], `${file}: event names spelt out instead of events.js's constants`);
    }
    uses += named.length;
  }
  assert.ok(uses > 50, `only ${uses} uses of the constants found: is the scanner still reading the modules?`);
});
