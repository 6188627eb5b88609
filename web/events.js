// Every event name of the pages, declared once: the store's named updates and notices (a view listens to the names
// it draws), and the states a run's stream reports. A name not declared here is refused by the store, so a typo
// is an error at once instead of an update nobody hears.

/** The dashboard's store: updates (fields changed) and notices (nothing changed, something to say). */
export const EVENTS = Object.freeze({
  // updates of store.js's fields
  me: 'me', // who this browser is (GET /api/me)
  presets: 'presets', // the presets, limits and viewer of the server
  preset: 'preset', // a preset loaded into the controls
  preview: 'preview', // the empty run drawn before the first run, and its options
  scenario: 'scenario', // a control changed the scenario (detail: path, sliding, rebuild)
  laneSettings: 'lane-settings', // a setting of a lane switched off (detail: path)
  hidden: 'hidden', // lanes of the run on screen switched on or off
  pace: 'pace',
  rigs: 'rigs', // the rigs this server may drive (GET /api/rigs), and the one chosen for the next run
  phase: 'phase', // idle | starting | running | paused | finished
  run: 'run', // the run on screen (and the one compared with it)
  waiting: 'waiting', // why the run on screen is queued
  links: 'links', // the run's recording and viewer links
  frame: 'frame', // new samples: something waits to be drawn
  paint: 'paint', // the animation frame that draws what waits
  cursor: 'cursor', // the sample under the charts' cursor
  joining: 'joining', // the join screen shown instead of the dashboard (class mode, not signed in), or hidden
  analysis: 'analysis', // the Analysis panel drew an answer of POST /api/analysis
  lessons: 'lessons', // the list of lessons (GET /api/lessons)
  lesson: 'lesson', // a lesson opened or left (its controls: what the editor lets move)
  lessonProgress: 'lesson-progress', // this browser's progress in the lessons (and the server's, for a student)
  lessonResult: 'lesson-result', // the last check of the run on screen against the open lesson's goal
  // notices
  problem: 'problem', // a request failed (detail: error, path, atControl)
  notice: 'notice', // a line under the run controls (detail: text, soft)
  clearErrors: 'clear-errors',
  banner: 'banner', // the banner's text, or null to hide it
  viewer: 'viewer', // the Rerun viewer's address (detail: href)
  ended: 'ended', // the run on screen ended (detail: run)
  opened: 'opened', // a finished run opened or overlaid (detail: open, overlay)
  serverLost: 'server-lost', // a request found no server: the session watches it
  serverBack: 'server-back', // it answers again
  largeFont: 'large-font', // the large-font mode switched (detail: on)
  reveal: 'reveal', // a control needs the student (turned invalid, pointed at): its panel comes forward (detail: node)
});

/** The sweep page's store (sweep/store.js). */
export const SWEEP_EVENTS = Object.freeze({
  presets: 'presets', // the presets of the server
  sweep: 'sweep', // the sweep on screen, or its progress
  grid: 'grid', // its grid for the metric chosen, fetched
  metric: 'metric', // another metric chosen
  list: 'list', // the sweeps the server keeps
  problem: 'problem', // a request failed (detail: error, where: 'form' | 'banner')
  clearErrors: 'clear-errors',
  finished: 'finished', // the sweep on screen is over (detail: sweep)
});

/** What a run's stream (socket.js's RunStream) tells its `onState`. */
export const STREAM = Object.freeze({
  open: 'open',
  reconnecting: 'reconnecting', // detail: the seconds until the next try
  closed: 'closed', // the run ended, or the page closed it
  refused: 'refused', // detail: the reason
});

/** Whether `name` is one of the values of the frozen table `names`. */
export const declared = (names, name) => Object.values(names).includes(name);
