import assert from 'node:assert/strict';
import { test } from 'node:test';

import { explain, explainJoin, joinField, retryAfterSeconds, whenAgain } from '../refusals.js';

const NOW = Date.UTC(2026, 11, 24, 10, 0, 0);

test('Retry-After is read as seconds or as an HTTP date', () => {
  assert.equal(retryAfterSeconds('30'), 30);
  assert.equal(retryAfterSeconds(' 7 '), 7);
  assert.equal(retryAfterSeconds(new Date(NOW + 42_000).toUTCString(), NOW), 42);
  assert.equal(retryAfterSeconds(new Date(NOW - 5_000).toUTCString(), NOW), 0);
  assert.equal(retryAfterSeconds(null), null);
  assert.equal(retryAfterSeconds(''), null);
  assert.equal(retryAfterSeconds('soon'), null);
});

test('when to try again: seconds, or minutes past 90 s, and the clock time', () => {
  const at = (s) => new Date(NOW + s * 1000).toLocaleTimeString([], { hour: '2-digit', minute: '2-digit',
    second: '2-digit', hour12: false });
  assert.equal(whenAgain(30, NOW), `in 30 s (at ${at(30)})`);
  assert.equal(whenAgain(150, NOW), `in 3 min (at ${at(150)})`);
});

test('401: a student is told the token is gone and to join again; the teacher to open the link again', () => {
  const student = explain({ status: 401, detail: 'no valid token' }, { role: 'student' });
  assert.equal(student.rejoin, true);
  assert.match(student.text, /class token is no longer valid/);
  assert.match(student.text, /teacher may have removed you or restarted the class/);
  assert.match(student.text, /join again/);
  const teacher = explain({ status: 401, detail: 'no valid token' }, { role: 'teacher' });
  assert.equal(teacher.rejoin, true);
  assert.match(teacher.text, /teacher token is no longer valid/);
  assert.match(teacher.text, /teacher link/);
  assert.match(explain({ status: 401 }, {}).text, /join it with the class code/);
  // a teacher token typed just now and refused was never valid: it is said so
  const typed = explain({ status: 401 }, { role: 'teacher', fresh: true });
  assert.equal(typed.rejoin, true);
  assert.match(typed.text, /did not accept this teacher token/);
});

test("403: the server's words (whose it is) and what to do instead", () => {
  const detail = 'run ab12cd belongs to Ben; only they or the teacher may stop it';
  const { text, rejoin } = explain({ status: 403, detail }, { role: 'student' });
  assert.equal(rejoin, false);
  assert.ok(text.startsWith(`${detail}. `), text);
  assert.match(text, /start a run of your own/i);
  assert.match(explain({ status: 403, detail: '' }, { role: 'student' }).text, /someone else/);
});

test("429: the server's words (the quota) and, with Retry-After, when to try again", () => {
  const quota = explain({ status: 429, detail: 'live_runs_per_student = 2 reached (PM1R_LIVE_RUNS_PER_STUDENT)' },
    { role: 'student', now: NOW });
  assert.equal(quota.rejoin, false);
  assert.match(quota.text, /^live_runs_per_student = 2 reached \(PM1R_LIVE_RUNS_PER_STUDENT\)\. /);
  assert.match(quota.text, /Stop one of your runs or sweeps, or wait for it to end, then try again\./);
  const backOff = explain({ status: 429, detail: 'too many failed authentications; try again in 12 s', retryAfter: 12 },
    { role: 'student', now: NOW });
  assert.match(backOff.text, /^too many failed authentications; try again in 12 s \(at \d\d:\d\d:\d\d\)\.$/);
  const told = 'max_live_runs_per_student = 2; you have 2 live runs: stop one of them, then start this one';
  assert.equal(explain({ status: 429, detail: told }, { role: 'student' }).text, `${told}.`); // nothing added
  const paced = explain({ status: 429, detail: 'too many analyses at once', retryAfter: 5 }, { role: 'student', now: NOW });
  assert.match(paced.text, /^too many analyses at once\. Try again in 5 s \(at \d\d:\d\d:\d\d\)\.$/);
});

test('other statuses are left to the notices as before', () => {
  for (const status of [400, 404, 409, 422, 500]) assert.equal(explain({ status, detail: 'x' }, { role: 'student' }), null);
});

test('joining refused: a wrong or closed code, a refused name, or the back-off', () => {
  assert.match(explainJoin({ status: 404, detail: 'no class has the code AB3K7X' }),
    /^no class has the code AB3K7X\. Check the code with your teacher/);
  const told = "code = 'AAAAAA': no class is open to join with this code; check it with your teacher";
  assert.equal(explainJoin({ status: 404, detail: told }), `${told}.`);
  assert.match(explainJoin({ status: 422, detail: 'name: at most 40 characters, got 41' }), /got 41\. Correct it/);
  assert.match(explainJoin({ status: 429, detail: 'too many attempts', retryAfter: 20 }, { now: NOW }), /Try again in 20 s/);
});

test('a name taken is said as the server says it, at the name; anything else at the code', () => {
  const taken = "name = 'Ana': a student of class 'Physics 2B' already has it; choose another";
  assert.equal(explainJoin({ status: 409, detail: taken }), `${taken}.`);
  assert.equal(joinField(taken), 'name');
  assert.equal(joinField('name: at most 40 characters'), 'name');
  assert.equal(joinField("code = 'AAAAAA': no class is open to join with this code"), 'code');
  assert.equal(joinField('too many failed authentications'), 'code');
  assert.equal(joinField(undefined), 'code');
});
