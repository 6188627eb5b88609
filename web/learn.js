// Learn: the block diagrams of ADRC and MFC (the paper's Fig. 2 and Fig. 3, drawn anew), their equations, and
// what to look for in each preset. The signals the charts draw are highlighted in the diagrams.

import { el, svg } from './dom.js';

export const PRESET_NOTES = {
  demo: 'At t = 4 s a 3 Nm load torque pushes the arm. ADRC and MFC estimate it (in the disturbance chart d̂ jumps '
    + 'to meet the true d) and the arm barely moves; PD has no estimate and sags. From t = 10 s the load also swings: '
    + 'raise ADRC\'s "ESO extra states" to 2 while it runs. Then add sensor noise 1e-4 rad and watch MFC\'s short '
    + 'derivative window struggle while ADRC barely notices.',
  C1: 'No disturbance: ADRC and MFC track sin(t) about equally well (similar IAE and ISE). Read literally, the link '
    + 'needs about 16 V to follow sin(t) and the supply gives 12 V, so the voltage sits at its limit most of the time '
    + '(see "saturated" in the metrics). C1-motor is the well-posed reading.',
  C2: 'A constant 10 is added to the sensor from t = 0. Both controllers drive the measured y onto the reference, so '
    + 'the true link (the dotted q) ends 10 rad away from where they believe it is: compare IAE with IAE true. '
    + 'Switch the disturbance off mid-run and watch both estimates fall back.',
  C3: 'A fast sine 0.05 sin(12 t) on the sensor. The 3-state ESO models the disturbance as constant and lags the sine; '
    + 'MFC re-estimates F at every sample and tracks better (lower IAE). Raise ADRC\'s "ESO extra states" to 3 while '
    + 'it runs: the error shrinks, as the paper suggests.',
};
const MOTOR_NOTE = 'The motor angle as the output: its input gain k_i/(J R) = 1.30 rad/(s² V), so β̂ = α̂ = 1 fit and '
  + 'the voltage stays inside its limits. ';

export function presetNote(name) {
  if (!name) return '';
  if (name.endsWith('-motor')) return MOTOR_NOTE + (PRESET_NOTES[name.replace('-motor', '')] ?? '');
  return PRESET_NOTES[name] ?? 'Pick a preset and press Start; every control says what it does.';
}

// The Analysis panel's three plots, each in a few sentences with the paper's cases as the examples (the panel's
// "How to read these plots" and the Learn card both show these). The figures are sim_core.analysis's for the
// presets named; docs/analysis.md has the same with the commands that give them.
export const ANALYSIS_NOTES = [
  {
    plot: 'e-dist',
    title: 'Error per unit of disturbance',
    text: 'How much of a sine disturbance of each frequency stays in the error once the loop has settled (1: all '
      + 'of it, 0.01: a hundredth), at the point where the scenario\'s disturbance enters. C3\'s sine is marked '
      + 'at 12 rad/s: read with the motor angle (C3-motor), ADRC leaves 0.093 of it in e and MFC 0.0093. MFC '
      + 're-estimates F from y″ at every sample, while the 3-state ESO models the disturbance as constant and lags '
      + 'a 12 rad/s sine. Raise ADRC\'s "ESO extra states": 0.0075 with 2, 0.0005 with 3, because each extra state '
      + 'models one more derivative of the disturbance.',
  },
  {
    plot: 'u-noise',
    title: 'Voltage per rad of sensor noise',
    text: 'What a noisy sensor does to the voltage. MFC needs y″ from the samples: backward differences multiply '
      + 'high-frequency noise by about 4/T_s², 1.5 million V per rad at 1000 rad/s in C3-motor, so 1e-4 rad of '
      + 'noise already swings u across its whole range. A longer algebraic window lowers that by orders of magnitude '
      + '(28 V/rad with 100 samples), but its delay is lag inside MFC\'s own loop: with C3-motor\'s gains windows '
      + 'of 5, 20 and 100 samples all make the linearised loop unstable. A short window breaks under noise, a long '
      + 'one breaks the loop, unless the gains are retuned with it.',
  },
  {
    plot: 'loop-gain',
    title: 'Loop gain and margins',
    text: 'The loop broken at the plant input. Where |L| crosses 1 (the gain crossover) the phase margin says how '
      + 'far the loop is from oscillating; where the phase crosses −180°, the gain margin says how much more gain '
      + 'it takes. Raise ADRC\'s ω with the Euler ESO in C3-motor: the closed-loop poles leave the unit circle '
      + 'between 1000 and 1100 rad/s (ω T_s ≈ 1, well before the 2 at which the Euler ESO\'s own error dynamics '
      + 'fail), while the ZOH ESO stays stable. There the margins mislead (a 63° phase margin at 1200 rad/s with an '
      + 'unstable loop), because the loop gain has unstable poles of its own (the fast Euler ESO\'s, beside the slow '
      + 'pair of the paper\'s plant with its back-EMF sign): the panel counts them, and then the poles decide. MFC with α̂ too small (C1, between 0.05 and 0.03) shows it in the margins directly.',
  },
];

export const ANALYSIS_CAVEAT = 'The loops are linearised about the rest point, without Coulomb friction and the '
  + 'voltage limit. When a run saturates, or goes so far that gravity\'s changed slope alters the plant the loop '
  + 'sees at its crossover by more than 10%, the panel says the linear view does not describe it. The paper\'s '
  + 'cases as printed (C1-C3) saturate most of the time; the -motor readings stay inside the limits.';

/** The Analysis panel's reading guide: a paragraph per plot and the caveat (new nodes at each call). */
export function analysisGuide() {
  return [...ANALYSIS_NOTES.map((n) => el('p', { 'data-plot': n.plot }, [el('strong', { text: n.title }), `: ${n.text}`])),
    el('p', { text: ANALYSIS_CAVEAT })];
}

const defs = () => svg('defs', {}, [svg('marker', { id: 'arr', viewBox: '0 0 10 10', refX: 9, refY: 5, markerWidth: 7,
  markerHeight: 7, orient: 'auto-start-reverse' }, [svg('path', { d: 'M0,0 L10,5 L0,10 z', fill: '#1b2330' })])]);

function block(x, y, w, h, lines, cls = '') {
  return [svg('rect', { className: `blk ${cls}`.trim(), x, y, width: w, height: h, rx: 8 }),
    ...lines.map((line, i) => svg('text', { x: x + w / 2, y: y + h / 2 + (i - (lines.length - 1) / 2) * 17 + 5,
      'text-anchor': 'middle' }, line))];
}
const wire = (d, cls = '') => svg('path', { className: `wire ${cls}`.trim(), d, 'marker-end': 'url(#arr)' });
const label = (x, y, text, cls = '') => svg('text', { className: `sig ${cls}`.trim(), x, y }, text);
const sum = (x, y) => [svg('circle', { className: 'sum', cx: x, cy: y, r: 10 }),
  svg('text', { x, y: y + 5, 'text-anchor': 'middle' }, 'Σ')];

// the forward path both loops share: PD with feed-forward, minus the estimate, the gain, saturation, the plant
const forward = (estimate, gain) => [
  label(14, 66, 'q_ref', 'plotted'),
  wire('M20 75 H88'),
  ...block(90, 45, 150, 60, ['PD + feed-forward', 'q̈_ref + k_p e + k_d ė']),
  wire('M240 75 H288'),
  ...sum(300, 75),
  label(306, 120, estimate, 'plotted est'),
  wire('M310 75 H358'),
  ...block(360, 50, 60, 50, [gain]),
  wire('M420 75 H458'),
  ...block(460, 50, 64, 50, ['±u_max'], 'sat'),
  wire('M524 75 H586'),
  label(540, 66, 'u', 'plotted'),
  ...block(588, 40, 110, 70, ['PM1R plant', 'motor + link'], 'plant'),
  wire('M698 75 H752'),
  label(712, 66, 'y', 'plotted'),
];

const diagram = (id, title, parts) => svg('svg', { viewBox: '0 0 760 250', role: 'img', 'aria-labelledby': id },
  [svg('title', { id }, title), defs(), ...parts]);

const adrcDiagram = () => diagram('adrc-fig', 'ADRC: PD with feed-forward, minus the observer\'s disturbance estimate, '
  + 'scaled by 1/β̂; the ESO sees u and y', [
  ...forward('− d̂', '1/β̂'),
  wire('M730 75 V200 H560'),
  wire('M548 75 V148', 'thin'),
  ...block(330, 150, 228, 72, ['ESO (eq. 8)', 'x̂₁ ≈ y, x̂₂ ≈ ẏ, x̂₃ ≈ D'], 'obs'),
  wire('M330 186 H300 V87'),
  label(322, 176, 'd̂ = x̂₃', 'plotted est end'),
]);

const mfcDiagram = () => diagram('mfc-fig', 'MFC: PD with feed-forward, minus the estimate of F, scaled by 1/α̂; F is '
  + 'estimated from y\'\' and the last u', [
  ...forward('− F̂', '1/α̂'),
  wire('M730 75 V200 H662'),
  ...block(560, 168, 100, 56, ['y″ estimator', 'ŷ″'], 'obs'),
  wire('M560 196 H482'),
  wire('M555 75 V130 H420 V166', 'thin'),
  label(428, 150, 'u(n−1)'),
  ...block(330, 168, 150, 56, ['F̂ = ŷ″ − α̂ u(n−1)', '(eq. 24)'], 'obs'),
  wire('M330 196 H300 V87'),
  label(322, 188, 'd̂ = F̂', 'plotted est end'),
]);

/** An equation line: the equation and the paper's number for it. */
const equation = (text, ref) => el('p', {}, [el('span', { className: 'eq', text }), ' ', el('span', { className: 'ref', text: `(${ref})` })]);

/** The note on `preset` (its name shown as text, whatever it holds). */
function presetLine(preset) {
  return el('p', { className: 'note', id: 'preset-note' }, [el('strong', { text: `${preset ?? 'This preset'}:` }),
    ` ${presetNote(preset)}`]);
}

/** The Learn card in `root`: built once, the preset's note replaced when the preset changes. */
export function renderLearn(root, preset = null) {
  const note = root.querySelector('#preset-note');
  if (note) { note.replaceWith(presetLine(preset)); return; }
  const nbsp = '\u00a0';
  root.replaceChildren(
    el('div', { className: 'card-head' }, [el('h2', { id: 'learn-h', text: 'Learn: how the two controllers see the disturbance' })]),
    presetLine(preset),
    el('div', { className: 'learn-grid' }, [
      el('figure', { className: 'diagram' }, [
        el('figcaption', {}, [el('strong', { text: 'ADRC' }), ' (the paper\'s Fig. 2): an extended state observer '
          + 'estimates the lumped disturbance D from u and y, and the control law subtracts it.']),
        adrcDiagram(),
        el('div', { className: 'eqs' }, [
          equation(`x̂̇₁ = x̂₂ + l₁ (y − x̂₁),${nbsp} x̂̇₂ = x̂₃ + β̂ u + l₂ (y − x̂₁),${nbsp} x̂̇₃ = l₃ (y − x̂₁)`, 8),
          equation('(s + ω)³ → l₁ = 3ω, l₂ = 3ω², l₃ = ω³', 23),
          equation('u = (q̈_ref + k_p (q_ref − y) + k_d (q̇_ref − x̂₂) − x̂₃) / β̂', 9),
          el('p', { className: 'help', text: '"ESO extra states" 2 and 3 add x̂₄ ≈ Ḋ and x̂₅ ≈ D̈: a sine disturbance is '
            + 'then followed, not lagged.' }),
        ]),
      ]),
      el('figure', { className: 'diagram' }, [
        el('figcaption', {}, [el('strong', { text: 'MFC' }), ' (the paper\'s Fig. 3): an ultra-local model lumps '
          + 'everything unknown into F, re-estimated at every sample from the measured acceleration and the last voltage.']),
        mfcDiagram(),
        el('div', { className: 'eqs' }, [
          equation('y″ = F + α u', 15),
          equation('F̂(n) = ŷ″(n) − α̂ u(n − 1)', 24),
          equation('u = (q̈_ref − F̂ + k_p e + k_d ė) / α̂', 17),
          el('p', { className: 'help', text: 'ŷ″ comes from the samples of y: backward differences (the paper\'s) or a '
            + 'sliding least-squares fit.' }),
        ]),
      ]),
    ]),
    el('section', { className: 'learn-analysis' }, [
      el('h3', { text: 'Reading the Analysis panel: why one controller wins' }),
      ...analysisGuide(),
    ]),
    el('p', { className: 'help' }, [el('span', { className: 'plotted-key', text: 'Highlighted' }), ' signals are the '
      + 'ones on the charts: y and q_ref (output), u (voltage), d̂ (disturbance chart, beside the true lumped '
      + 'disturbance d = q″ − b̂ u).']),
  );
}
