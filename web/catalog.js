// What the dashboard's parts agree on, written once: the lanes (names, titles, colours), the statuses of runs and
// sweeps, the metrics with their units. Pure data: no DOM, so the node tests import it too.

export const LANES = ['adrc', 'mfc', 'pd'];
export const LANE_TITLES = { adrc: 'ADRC', mfc: 'MFC', pd: 'PD' };
export const LANE_SUBTITLES = {
  adrc: 'active disturbance rejection: an extended state observer estimates the disturbance',
  mfc: 'model-free control: an ultra-local model y″ = F + α u, F estimated each sample',
  pd: 'the baseline: the same PD law with no disturbance estimate',
};
/** Told apart by students with any of the three kinds of colour blindness as well: every pair differs by a CIEDE2000
 * of at least 20 under a simulated protanopia, deuteranopia and tritanopia (tests/web/test_palette.py), which PD's
 * old green (#2ca02c) did not against MFC's orange. */
export const LANE_COLORS = { adrc: '#1f77b4', mfc: '#ff7f0e', pd: '#883300' };
/** Darker shades of the lane colours for text: at least 4.5:1 (WCAG AA) on the page's white and grey; lines keep
 * the lane colours themselves. */
export const LANE_TEXT_COLORS = { adrc: '#1a6aa0', mfc: '#a64d00', pd: '#883300' };
/** The second cue besides the colour: the marker a lane's lines carry on the charts and in their legends. */
export const LANE_MARKERS = { adrc: 'circle', mfc: 'triangle', pd: 'square' };
/** The marker of a lane the catalogue does not know. */
export const FALLBACK_MARKER = 'diamond';
/** The colour of a lane the catalogue does not know (and of no controller it knows either). */
export const FALLBACK_COLOR = '#7f7f7f';

/** A run against a rig has one more lane, `<lane>_rig`: the rig's, beside its simulated twin `<lane>`. Its lines are
 * near-black with their own marker, so that the rig and its twin are told apart at once. */
export const RIG_SUFFIX = '_rig';
export const RIG_COLOR = '#222222';
export const RIG_MARKER = 'diamond';

/** The simulated twin of a rig's lane (`adrc` of `adrc_rig`), or null for a lane that is no rig's. */
export function rigTwin(lane) {
  return typeof lane === 'string' && lane.endsWith(RIG_SUFFIX) && lane.length > RIG_SUFFIX.length
    ? lane.slice(0, -RIG_SUFFIX.length) : null;
}

/** A lane's colour: its own, else its controller's, else the fallback (a rig's lane: the rig's colour). */
export function laneColor(lane, controller = null) {
  if (rigTwin(lane)) return RIG_COLOR;
  return LANE_COLORS[lane] ?? LANE_COLORS[controller] ?? FALLBACK_COLOR;
}

/** A lane's marker: its own, else its controller's, else the fallback. */
export function laneMarker(lane, controller = null) {
  if (rigTwin(lane)) return RIG_MARKER;
  return LANE_MARKERS[lane] ?? LANE_MARKERS[controller] ?? FALLBACK_MARKER;
}

/** A lane's colour for text (WCAG AA on the page's backgrounds): its own, else its controller's, else a grey. */
export function laneTextColor(lane, controller = null) {
  if (rigTwin(lane)) return RIG_COLOR;
  return LANE_TEXT_COLORS[lane] ?? LANE_TEXT_COLORS[controller] ?? '#5f6b7a';
}

/** A lane's title ("ADRC"; a rig's lane "ADRC (rig)"), or its name when the catalogue does not know it. */
export function laneTitle(lane) {
  const twin = rigTwin(lane);
  if (twin) return `${laneTitle(twin)} (rig)`;
  return LANE_TITLES[lane] ?? lane;
}

/** Statuses of a run that has ended; the ones among them that went wrong. */
export const RUN_FINISHED = new Set(['completed', 'stopped', 'failed', 'diverged', 'interrupted']);
export const RUN_BAD = new Set(['failed', 'diverged', 'interrupted']);
/** Statuses of a sweep that has ended. */
export const SWEEP_FINISHED = new Set(['completed', 'cancelled', 'failed', 'interrupted']);

/** The unit of a disturbance's amplitude, by where it enters. */
export const DIST_UNITS = { output: 'rad', input: 'V', load: 'Nm' };

/** The metrics sim_core computes per lane, in the order shown, with their units. */
export const METRICS = [
  { key: 'iae', label: 'IAE', unit: 'rad s', title: 'integral of |q_ref − y|: the paper\'s tracking index' },
  { key: 'iae_true', label: 'IAE true', unit: 'rad s', title: 'integral of |q_ref − q|: where the link really is' },
  { key: 'ise', label: 'ISE', unit: 'V² s', title: 'integral of u²: the paper\'s control effort index' },
  { key: 'energy', label: 'energy', unit: 'J', title: 'electrical energy delivered to the motor' },
  { key: 'max_e', label: 'max |e|', unit: 'rad', title: 'largest error after the settling time' },
  { key: 'sat_frac', label: 'saturated', unit: '%', title: 'share of the time the voltage sits at its limit', scale: 100 },
];
