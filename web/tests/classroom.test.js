import assert from 'node:assert/strict';
import { test } from 'node:test';

import {
  CREDENTIAL_KEY, displayName, forgetCredential, loadCredential, normalizeCode, normalizeName, ownerLabel, ownerOf,
  saveCredential, takeTeacherLink,
} from '../classroom.js';
import { parseRoute } from '../router.js';

/** localStorage as far as the page uses it. */
class Storage {
  constructor(items = {}) { this.items = new Map(Object.entries(items)); }
  getItem(key) { return this.items.has(key) ? this.items.get(key) : null; }
  setItem(key, value) { this.items.set(key, String(value)); }
  removeItem(key) { this.items.delete(key); }
}

/** An address and its history: replaceState rewrites the hash and is recorded. */
function address(hash, { pathname = '/', search = '' } = {}) {
  const calls = [];
  const location = { pathname, search, hash };
  const history = { replaceState: (_s, _t, url) => {
    calls.push(url);
    const i = url.indexOf('#');
    location.hash = i < 0 ? '' : url.slice(i);
  } };
  return { location, history, calls };
}

const STUDENT = { role: 'student', token: 'tok-ana', student: { id: 's1', name: 'Ana', class_id: 'c1' } };

test('a credential is kept, read back as it was, and forgotten', () => {
  const storage = new Storage();
  assert.equal(loadCredential(storage), null);
  saveCredential(STUDENT, storage);
  assert.deepEqual(loadCredential(storage), STUDENT);
  saveCredential({ role: 'teacher', token: 'tt' }, storage);
  assert.deepEqual(loadCredential(storage), { role: 'teacher', token: 'tt' });
  forgetCredential(storage);
  assert.equal(storage.getItem(CREDENTIAL_KEY), null);
  assert.equal(loadCredential(storage), null);
});

test('a damaged or partial credential counts as none', () => {
  for (const stored of ['{not json', 'null', '{"role":"student","token":"t"}', '{"role":"teacher","token":""}',
    '{"role":"admin","token":"t"}', '{"role":"student","student":{"id":"s1"}}']) {
    assert.equal(loadCredential(new Storage({ [CREDENTIAL_KEY]: stored })), null, stored);
  }
});

test('the teacher link is kept as the teacher credential and leaves the address at once', () => {
  const storage = new Storage();
  const { location, history, calls } = address('#teacher=Zq9-_abc%2Bx', { pathname: '/class/', search: '?x=1' });
  assert.equal(takeTeacherLink(location, history, storage), 'Zq9-_abc+x');
  assert.deepEqual(loadCredential(storage), { role: 'teacher', token: 'Zq9-_abc+x' });
  assert.deepEqual(calls, ['/class/?x=1']); // no fragment left, nothing else changed
  assert.equal(location.hash, '');
});

test('beside a share state the teacher link leaves the share state to the router, without the token', () => {
  const storage = new Storage();
  const { location, history } = address('#preset=C2&teacher=secret&lanes.adrc.omega=80');
  takeTeacherLink(location, history, storage);
  assert.equal(location.hash, '#preset=C2&lanes.adrc.omega=80');
  assert.deepEqual(parseRoute(location.hash).share, { preset: 'C2', pace: null, overrides: { 'lanes.adrc.omega': 80 } });
  // and should a teacher parameter ever reach the router, it is no override (it would be sent to the server)
  assert.deepEqual(parseRoute('#teacher=secret').share.overrides, {});
});

test('an address without a teacher link is left alone; an empty token is taken out but not kept', () => {
  const storage = new Storage();
  for (const hash of ['', '#/lessons/eso-bandwidth', '#preset=C1&pace=2', '#teachers=1']) {
    const { location, history, calls } = address(hash);
    assert.equal(takeTeacherLink(location, history, storage), null, hash);
    assert.deepEqual(calls, [], hash);
  }
  const { location, history, calls } = address('#teacher=');
  assert.equal(takeTeacherLink(location, history, storage), null);
  assert.equal(calls.length, 1);
  assert.equal(loadCredential(storage), null);
});

test('a class code is read whatever its case, spaces and dashes; a wrong one is said with what a code is', () => {
  assert.deepEqual(normalizeCode('ab3k7x'), { code: 'AB3K7X' });
  assert.deepEqual(normalizeCode(' ab3-k7x '), { code: 'AB3K7X' });
  assert.deepEqual(normalizeCode('AB3 K7X'), { code: 'AB3K7X' });
  assert.match(normalizeCode('').error, /6 characters/);
  assert.match(normalizeCode('AB3K7').error, /"AB3K7" has 5 characters; a class code has 6/);
  assert.match(normalizeCode('AB3K7XY').error, /has 7 characters/);
  assert.match(normalizeCode('AB3K7!').error, /"AB3K7!": only letters and digits/);
});

test('a name is trimmed and must not be empty', () => {
  assert.deepEqual(normalizeName('  Ana   María '), { name: 'Ana María' });
  assert.match(normalizeName('   ').error, /Your name/);
});

test("a run's owner is named only when it is not the caller's own", () => {
  const ana = { mode: 'class', role: 'student', student: { id: 's1', name: 'Ana' } };
  const teacher = { mode: 'class', role: 'teacher', student: null };
  const solo = { mode: 'solo', role: 'solo', student: null };
  assert.equal(ownerOf(ana), 'student:s1');
  assert.equal(ownerOf(teacher), 'teacher');
  assert.equal(ownerOf(solo), null);
  assert.equal(ownerLabel({ owner: 'student:s1', owner_name: 'Ana' }, ana), null);
  assert.equal(ownerLabel({ owner: 'teacher', owner_name: 'Teacher' }, ana), 'Teacher');
  assert.equal(ownerLabel({ owner: 'teacher', owner_name: null }, ana), 'Teacher');
  assert.equal(ownerLabel({ owner: 'student:s2', owner_name: 'Ben' }, teacher), 'Ben');
  assert.equal(ownerLabel({ owner: 'student:s2' }, teacher), 'another student');
  assert.equal(ownerLabel({ owner: null }, solo), null);
  assert.equal(ownerLabel({ owner: 'teacher', owner_name: 'Teacher' }, teacher), null);
});

test('the header names the student, or "Teacher", and nobody in solo mode', () => {
  assert.equal(displayName({ role: 'student', student: { id: 's1', name: 'Ana' } }), 'Ana');
  assert.equal(displayName({ role: 'teacher' }), 'Teacher');
  assert.equal(displayName({ role: 'solo' }), null);
  assert.equal(displayName({ role: 'anonymous' }), null);
  assert.equal(displayName(null), null);
});
