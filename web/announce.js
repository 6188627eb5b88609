// What a screen reader is told of something that changes often (a sweep's progress, a lesson's goal, the analysis
// readout): a polite live region written only when its text changed, and at most once every `everyMs`. A change
// that comes sooner waits for the end of that pause and is then said, so the last state is always the one heard;
// the changes in between are dropped. Pure apart from the region it is given (anything with a `textContent`).

/** The pause between two announcements, unless told otherwise [ms]. */
export const ANNOUNCE_EVERY_MS = 3000;

/**
 * An announcer writing to `region`. `timers`: {setTimeout, clearTimeout}; `now()`: ms (both passed in so that a
 * fake clock can drive it). Returns `say(text)`, which asks for `text` to be said, and `destroy()`, which drops
 * what waits.
 */
export function announcer(region, { everyMs = ANNOUNCE_EVERY_MS, timers = globalThis, now = () => Date.now() } = {}) {
  if (!region || typeof region !== 'object' || !('textContent' in region)) {
    throw new TypeError(`announcer: the region must be an element with a textContent, not ${String(region)}`);
  }
  if (!Number.isFinite(everyMs) || everyMs < 0) {
    throw new RangeError(`announcer: everyMs must be a number of milliseconds >= 0, not ${everyMs}`);
  }
  let spokenAt = -Infinity; // when the region was last written
  let pending = null; // the text waiting for the end of the pause
  let timer = null;

  const write = (text) => {
    pending = null;
    if (region.textContent === text) return; // the same words again: nothing new to say
    region.textContent = text;
    spokenAt = now();
  };

  const later = () => {
    timer = null;
    if (pending !== null) write(pending);
  };

  function say(text) {
    const words = String(text ?? '');
    if (timer !== null) { pending = words; return; } // a pause runs: the newest words wait for its end
    if (words === region.textContent) return;
    const wait = spokenAt + everyMs - now();
    if (wait <= 0) { write(words); return; }
    pending = words;
    timer = timers.setTimeout(later, wait);
  }

  function destroy() {
    if (timer !== null) timers.clearTimeout(timer);
    timer = null;
    pending = null;
  }

  return { say, destroy };
}
