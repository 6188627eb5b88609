// The fields the dashboard edits, as data: each lane's parameters and the scenario's, with their bounds, units and
// a one-line explanation; the terms a reference or disturbance adds; the sliders' mapping to values (linear or
// logarithmic). Pure: the sweep page and the node tests use it too.

const DERIVATIVES = [['algebraic', 'algebraic fit'], ['difference', 'differences'], ['exact', 'exact (ideal)']];

const gains = (lane) => [
  { key: 'kp', label: 'k_p', name: 'proportional gain', unit: '1/s²', min: 0, max: 400, step: 0.5,
    help: 'Pulls the error to zero: larger is stiffer and faster, and asks for more voltage.' },
  { key: 'kd', label: 'k_d', name: 'derivative gain', unit: '1/s', min: 0, max: 60, step: 0.1,
    help: lane === 'adrc' ? 'Damps the motion, using the observer\'s velocity estimate.'
      : 'Damps the motion, using the estimated velocity of the measurement.' },
];

/** The parameters of each lane, in the order shown. */
export const LANE_PARAMS = {
  adrc: [
    { key: 'omega', label: 'ω', name: 'observer bandwidth', unit: 'rad/s', min: 5, max: 1500, step: 1, scale: 'log',
      help: 'How fast the ESO tracks the disturbance; too high with Euler and the loop goes unstable.' },
    { key: 'beta_hat', label: 'β̂', name: 'input gain estimate', unit: 'rad/s²/V', min: 0.01, max: 10, step: 0.001,
      scale: 'log', help: 'What ADRC believes one volt does to the acceleration; the link\'s true value is 0.062.' },
    { key: 'n_ext', label: 'ESO extra states', name: '', unit: '', min: 1, max: 3, step: 1, int: true,
      help: '1 estimates the disturbance D; 2 and 3 add D′ and D″, so a sine is cancelled better (C3).' },
    ...gains('adrc'),
    { key: 'discretization', label: 'ESO discretisation', kind: 'select',
      options: [['zoh', 'exact (ZOH)'], ['euler', 'forward Euler']],
      help: 'Euler is the textbook observer; the exact one stays stable at any bandwidth.' },
  ],
  mfc: [
    { key: 'alpha_hat', label: 'α̂', name: 'input gain of the ultra-local model', unit: 'rad/s²/V', min: 0.01,
      max: 10, step: 0.001, scale: 'log',
      help: 'Below the plant\'s true gain the F loop oscillates; above it, it converges more slowly.' },
    ...gains('mfc'),
    { key: 'derivative', label: 'y″ estimator', kind: 'select', options: DERIVATIVES,
      help: 'How MFC gets y″ from the samples: an algebraic (least-squares) fit, or differences, which amplify noise.' },
    { key: 'window', label: 'window', name: 'estimator samples', unit: 'samples', min: 3, max: 200, step: 1, int: true,
      help: 'Longer windows filter noise but lag behind fast signals (algebraic estimator).' },
  ],
  pd: [
    ...gains('pd'),
    { key: 'ki', label: 'k_i', name: 'integral gain', unit: '1/s³', min: 0, max: 200, step: 0.5,
      help: 'Removes a constant offset slowly; PD alone cannot reject a load.' },
    { key: 'b_hat', label: 'b̂', name: 'input gain scaling', unit: 'rad/s²/V', min: 0.01, max: 10, step: 0.001,
      scale: 'log', help: 'Turns the desired acceleration into volts, like β̂ for ADRC.' },
    { key: 'derivative', label: 'velocity estimator', kind: 'select', options: DERIVATIVES,
      help: 'How PD estimates the velocity of the measurement.' },
    { key: 'window', label: 'window', name: 'estimator samples', unit: 'samples', min: 3, max: 200, step: 1, int: true,
      help: 'Samples used by the algebraic estimator.' },
  ],
};

export const SCENARIO_FIELDS = {
  disturbance: [
    { path: 'disturbance.kind', label: 'shape', kind: 'select',
      options: [['constant', 'constant'], ['step', 'step at t₀'], ['sine', 'sine'], ['none', 'none']],
      help: 'The main disturbance term.' },
    { path: 'disturbance.where', label: 'enters at', kind: 'select',
      options: [['output', 'the sensor (added to y)'], ['input', 'the motor voltage'], ['load', 'the load torque']],
      help: 'The paper adds it to the measured output; a load torque is what a real arm feels.' },
    { path: 'disturbance.amplitude', label: 'amplitude', unit: 'rad', min: -20, max: 20, step: 0.01,
      help: 'Height of the step or constant, amplitude of the sine (units follow where it enters).' },
    { path: 'disturbance.frequency', label: 'frequency', unit: 'rad/s', min: 0, max: 50, step: 0.1,
      help: 'Of a sine disturbance: C3 uses 12 rad/s, too fast for a 3-state observer.' },
    { path: 'disturbance.phase', label: 'phase', unit: 'rad', min: -3.15, max: 3.15, step: 0.01,
      help: 'Of a sine disturbance, at its onset.' },
    { path: 'disturbance.t0', label: 'onset t₀', unit: 's', min: 0, max: 60, step: 0.1,
      help: 'When a step or sine disturbance starts.' },
  ],
  reference: [
    { path: 'reference.kind', label: 'shape', kind: 'select',
      options: [['sine', 'sine'], ['step', 'smooth step'], ['constant', 'constant']], help: 'What the link should follow.' },
    { path: 'reference.amplitude', label: 'amplitude', unit: 'rad', min: -3, max: 3, step: 0.01,
      help: 'Amplitude of the sine, or height of the step.' },
    { path: 'reference.frequency', label: 'frequency', unit: 'rad/s', min: 0, max: 10, step: 0.05,
      help: 'Of the sine: sin(t) is 1 rad/s, one swing every 6.3 s.' },
    { path: 'reference.phase', label: 'phase', unit: 'rad', min: -3.15, max: 3.15, step: 0.01,
      help: 'Of the sine at t = 0: −π/2 with a constant of the same height starts at rest (the demo).' },
    { path: 'reference.t0', label: 'step at', unit: 's', min: 0, max: 60, step: 0.1, help: 'When a step starts.' },
  ],
  sensor: [
    { path: 'measurement.noise_std', label: 'sensor noise', unit: 'rad', min: 0, max: 0.001, step: 0.00001,
      help: 'Standard deviation of white noise on the measurement; try 1e-4 and watch MFC.' },
  ],
  horizon: [
    { path: 'duration', label: 'horizon', unit: 's', min: 1, max: 120, step: 1,
      help: 'Simulated time of a run; it can be extended while the run goes.' },
  ],
};

// The terms a reference or disturbance adds to its main one (`reference.extra.0.amplitude`, ...): the same
// controls, shorter help.
export const TERM_KEYS = {
  reference: ['kind', 'amplitude', 'frequency', 'phase', 't0'],
  disturbance: ['kind', 'where', 'amplitude', 'frequency', 'phase', 't0'],
};
const TERM_HELP = {
  kind: 'The shape of this term.', where: 'Where this term enters.', amplitude: 'Its height or sine amplitude.',
  frequency: 'Of a sine term.', phase: 'Of a sine term.', t0: 'When a step (or a sine disturbance) starts.',
};
export const NEW_TERM = {
  reference: { kind: 'sine', amplitude: 0.1, frequency: 3, phase: 0, t0: 0, rise: 0.5 },
  disturbance: { kind: 'sine', amplitude: 0.5, frequency: 3, phase: 0, t0: 0, where: 'load' },
};
export const MAX_TERMS = 8; // extra terms per reference or disturbance (the scenario's limit)

export function termField(section, i, key) {
  const main = SCENARIO_FIELDS[section].find((f) => f.path === `${section}.${key}`);
  return { ...main, path: `${section}.extra.${i}.${key}`, help: TERM_HELP[key] };
}

// Slider position 0..POS <-> value, linear or logarithmic.
export const POS = 1000;

/** The slider position of `value` in field `f` (clamped to its range). */
export function toPos(f, value) {
  const v = Math.min(f.max, Math.max(f.min, value));
  if (f.scale === 'log') return Math.round((POS * Math.log(v / f.min)) / Math.log(f.max / f.min));
  return Math.round((POS * (v - f.min)) / (f.max - f.min));
}

/** The value of field `f` at slider position `pos`, to about 3 significant digits (an integer if `f.int`). */
export function fromPos(f, pos) {
  let v = f.scale === 'log' ? f.min * (f.max / f.min) ** (pos / POS) : f.min + ((f.max - f.min) * pos) / POS;
  if (f.int) return Math.round(v);
  const digits = Math.max(0, -Math.floor(Math.log10(Math.abs(v) || 1)) + 2);
  v = Number(v.toFixed(Math.min(6, digits)));
  return v;
}

/** What a slider says to a screen reader: its value and unit ("149 rad/s"), not its 0..POS position. */
export function valueText(value, unit = '') {
  if (value === undefined || value === null || !Number.isFinite(Number(value))) return 'not set';
  const n = Number(Number(value).toPrecision(6)); // no float noise such as 0.30000000000000004
  return unit ? `${n} ${unit}` : String(n);
}
