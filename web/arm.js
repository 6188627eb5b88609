// The PM1R link of each lane as a drawing: the pivot, the link at its angle (0 hangs down, as gravity pulls it) and
// a grey ghost where the reference wants it. SVG, redrawn from the latest sample (or the one under the cursor).

import { laneColor, laneTextColor, laneTitle } from './catalog.js';
import { el, svg } from './dom.js';
import { fmt } from './plot.js';

const R = 52; // link length in the drawing [px]

// Angle q [rad] measured from hanging down, counter-clockwise on screen.
const tip = (q) => [60 + R * Math.sin(q), 60 + R * Math.cos(q)];

export class Arms {
  constructor(root) {
    this.root = root;
    this.items = new Map();
  }

  /** One drawing per lane; `toLink(q_ref)` turns the reference into a link angle (the output may be the motor). */
  setLanes(lanes, { toLink = (q) => q, controllers = {} } = {}) {
    this.toLink = toLink;
    this.root.replaceChildren();
    this.items.clear();
    for (const lane of lanes) {
      const color = laneColor(lane, controllers[lane]);
      const drawing = svg('svg', { viewBox: '0 0 120 120', role: 'img', 'aria-label': `${laneTitle(lane)} link angle` });
      drawing.append(
        svg('circle', { cx: 60, cy: 60, r: R + 6, fill: '#f6f7f9', stroke: '#e1e4e8' }),
        svg('line', { x1: 60, y1: 60 - R - 6, x2: 60, y2: 60 + R + 6, stroke: '#e1e4e8', 'stroke-dasharray': '2 3' }),
      );
      const ghost = svg('line', { x1: 60, y1: 60, x2: 60, y2: 60 + R, stroke: '#9aa3ad', 'stroke-width': 7,
        'stroke-linecap': 'round', opacity: 0.45 });
      const link = svg('line', { x1: 60, y1: 60, x2: 60, y2: 60 + R, stroke: color, 'stroke-width': 7, 'stroke-linecap': 'round' });
      const mass = svg('circle', { cx: 60, cy: 60 + R, r: 8, fill: color });
      drawing.append(ghost, link, mass, svg('circle', { cx: 60, cy: 60, r: 5, fill: '#1b2330' }));
      const angle = el('span', { className: 'angle', text: 'q = –' });
      const cap = el('figcaption', {}, [el('strong', { style: `color: ${laneTextColor(lane, controllers[lane])}`, text: laneTitle(lane) }), ' ', angle]);
      this.root.append(el('figure', { className: 'arm', 'data-lane': lane }, [drawing, cap]));
      this.items.set(lane, { ghost, link, mass, angle });
    }
  }

  /** Draw the sample `index` of `run` (default: its latest). */
  show(run, index = null) {
    if (!run) return;
    for (const [lane, item] of this.items) {
      const at = (sig) => (index === null ? run.latest(lane, sig) : run.at(lane, sig, index));
      const q = at('q_link');
      const ref = at('q_ref');
      if (q !== null) {
        const [x, y] = tip(q);
        item.link.setAttribute('x2', x.toFixed(2));
        item.link.setAttribute('y2', y.toFixed(2));
        item.mass.setAttribute('cx', x.toFixed(2));
        item.mass.setAttribute('cy', y.toFixed(2));
        item.angle.textContent = `q = ${fmt(q, 3)} rad`;
      } else {
        item.angle.textContent = run.laneStatus?.[lane]?.status === 'diverged' ? 'diverged' : 'q = –';
      }
      if (ref !== null) {
        const [x, y] = tip(this.toLink(ref));
        item.ghost.setAttribute('x2', x.toFixed(2));
        item.ghost.setAttribute('y2', y.toFixed(2));
      }
    }
  }
}
