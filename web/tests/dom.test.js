import assert from 'node:assert/strict';
import { readdirSync, readFileSync } from 'node:fs';
import { join } from 'node:path';
import { test } from 'node:test';
import { fileURLToPath } from 'node:url';

const WEB = fileURLToPath(new URL('..', import.meta.url));
// what parses a string as markup: assigned, called or read as a property of any node
const PARSES = /\b(innerHTML|outerHTML|insertAdjacentHTML|createContextualFragment)\b|\bdocument\.write(ln)?\s*\(|DOMParser/;

/** A line's code, without its comment (a module may speak of what it does not do). */
const code = (line) => (/^\s*(\/\/|\/?\*)/.test(line) ? '' : line.replace(/(^|\s)\/\/.*$/, ''));

/** Every page module: web/*.js and web/views/*.js (not the tests, not node_modules). */
function modules() {
  const here = (dir) => readdirSync(join(WEB, dir)).filter((f) => f.endsWith('.js')).map((f) => join(dir, f));
  return [...here('.'), ...here('views')];
}

test('no page module builds the DOM by parsing markup', () => {
  const files = modules();
  assert.ok(files.includes('lessons.js') && files.includes(join('views', 'charts.js')), `modules found: ${files}`);
  const found = [];
  for (const file of files) {
    readFileSync(join(WEB, file), 'utf8').split('\n').forEach((line, i) => {
      if (PARSES.test(code(line))) found.push(`${file}:${i + 1}: ${line.trim()}`);
    });
  }
  assert.deepEqual(found, [], `markup parsed from strings (build nodes with dom.js's el and svg):\n${found.join('\n')}`);
});

test('the check sees markup parsing however it is written', () => {
  for (const line of ['root.innerHTML = x;', 'node.insertAdjacentHTML("beforeend", s)', 'a.outerHTML=b',
    'document.write(s)', 'new DOMParser()', 'range.createContextualFragment(s)']) {
    assert.ok(PARSES.test(line), line);
  }
  assert.ok(!PARSES.test('node.textContent = html;'));
  assert.equal(code('  // never innerHTML'), '');
  assert.equal(code(' * innerHTML is not used'), '');
  assert.equal(code('a.innerHTML = s; // why'), 'a.innerHTML = s;');
});
