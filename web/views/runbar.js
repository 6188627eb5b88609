// The run controls in the header: Start, Pause/Resume, Stop, Restart, and the status line. The line shows the time
// as the run goes; its live region (for screen readers) speaks only when the status changes.

import { el, listen, setText } from '../dom.js';
import { EVENTS } from '../events.js';
import { fmt } from '../plot.js';
import { hasRig } from '../session.js';
import { live } from '../store.js';

const PAUSE = ['❚❚', ' Pause '];
const RESUME = ['▶', ' Resume '];

/** The status a run on screen is in, as the status line names it. */
export function statusOf({ phase, run }) {
  if (live(phase) && run?.status === 'queued') return 'queued';
  if (['starting', 'running', 'paused'].includes(phase)) return phase;
  return run ? run.status : 'ready';
}

/** `root`: the run controls (buttons #btn-start ... and #run-status); `session`: the Session. */
export function mount(root, store, { session }) {
  const $ = (id) => root.querySelector(`#${id}`);
  const [start, pause, stop, restart, box] = ['btn-start', 'btn-pause', 'btn-stop', 'btn-restart', 'run-status'].map($);
  const text = box.querySelector('.text');
  const spoken = box.querySelector('.spoken');
  let paused = null;

  // a button that disables itself while it has the focus would drop it on <body>: it goes to the one that now
  // does what comes next (Start -> Pause or Stop, Stop or Pause at the end -> Start)
  const NEXT = new Map([[start, [pause, stop]], [pause, [start, restart]], [stop, [start, restart]],
    [restart, [pause, stop, start]]]);

  // (while a run starts every button is disabled: the focus is owed until one is enabled, unless it went elsewhere)
  let owed = null;

  function buttons() {
    const doc = root.ownerDocument;
    const focused = [...NEXT.keys()].find((b) => b === doc.activeElement);
    buttonStates();
    const from = focused ?? (owed && [null, doc.body, ...NEXT.keys()].includes(doc.activeElement) ? owed : null);
    owed = null;
    if (!from) return;
    if (!from.disabled) { if (from !== focused) from.focus(); return; } // (a start refused: Start is back)
    const to = NEXT.get(from).find((b) => !b.disabled);
    if (to) to.focus(); else owed = from;
  }

  function buttonStates() {
    const { phase, run } = store.state;
    start.disabled = ['running', 'paused', 'starting'].includes(phase);
    stop.disabled = !live(phase);
    restart.disabled = phase === 'starting' || !run;
    if (paused !== (phase === 'paused')) {
      paused = phase === 'paused';
      const [icon, label] = paused ? RESUME : PAUSE;
      pause.replaceChildren(el('span', { 'aria-hidden': 'true', text: icon }), label, el('kbd', { text: 'Space' }));
    }
    line();
  }

  function line() {
    const s = store.state;
    const status = statusOf(s);
    box.dataset.status = status;
    setText(spoken, status);
    // a run that has not started cannot pause yet; one against a rig never (the rig's clock does not stop)
    pause.disabled = status === 'queued' || !live(s.phase) || hasRig(s.run);
    if (status === 'queued') {
      // never "running t = 0.00" for a run that waits: what it waits for, and how long so far
      // (the reason's words before its explanation in brackets, which the line's tooltip gives whole: a longer line
      // would widen the header, and on a screen where it only just fits wrap it, moving the whole page down)
      const w = s.waiting;
      const secs = w ? w.seconds + (Date.now() - w.at) / 1000 : 0;
      setText(text, w ? `${w.reason.split(' (')[0]}: ${Math.floor(secs)} s` : 'queued');
      box.title = w ? w.reason : '';
      return;
    }
    box.title = '';
    const run = s.run;
    setText(text, `${status}${run ? ` t = ${run.tReached.toFixed(2)} / ${fmt(run.duration)} s` : ''}`);
  }

  const offs = [
    listen(start, 'click', () => session.start()),
    listen(pause, 'click', () => session.pauseOrResume()),
    listen(stop, 'click', () => session.stop()),
    listen(restart, 'click', () => session.restart()),
    store.on([EVENTS.phase, EVENTS.run], buttons),
    store.on([EVENTS.waiting, EVENTS.paint], line),
  ];
  buttons();
  return { destroy: () => offs.forEach((off) => off()) };
}
