// The arm of each lane (arm.js's drawing): at the latest sample while a run goes, under the cursor once it is over.

import { Arms } from '../arm.js';
import { EVENTS } from '../events.js';

export function mount(root, store) {
  const arms = new Arms(root);
  const lanes = () => {
    const s = store.state;
    if (s.run) arms.setLanes(s.run.lanes.filter((lane) => !s.hidden.has(lane)), s.armOptions);
    else if (s.placeholder) arms.setLanes(s.placeholder.lanes, s.armOptions);
  };
  const offs = [
    store.on([EVENTS.run, EVENTS.preview, EVENTS.hidden], lanes),
    store.on(EVENTS.paint, (_, s) => { if (s.run && (!s.run.finished || s.cursorIdx === null)) arms.show(s.run); }),
    store.on(EVENTS.cursor, (_, s) => { if (s.run?.finished) arms.show(s.run, s.cursorIdx); }),
  ];
  return { destroy: () => { offs.forEach((off) => off()); root.replaceChildren(); } };
}
