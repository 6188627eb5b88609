// The screens of a page: each a set of views mounted together and destroyed together. Showing another screen
// destroys the views of the one before, so that nothing of it (listeners, observers, intervals, plots) outlives it.
// No DOM of its own: the node tests drive it with fake views.

/**
 * Views as one: `destroy()` destroys each, the last mounted first. A view still being mounted (a promise of one,
 * as views/charts.js's mount is) is destroyed once it is there.
 */
export function group(views) {
  let destroyed = false;
  const settle = (view) => Promise.resolve(view).then((v) => { if (destroyed) v?.destroy?.(); }, () => {});
  return {
    views,
    destroy() {
      if (destroyed) return;
      destroyed = true;
      for (const view of [...Object.values(views)].reverse()) {
        if (typeof view?.then === 'function') settle(view);
        else view?.destroy?.();
      }
    },
  };
}

export class Screens {
  /** `screens`: name -> a function mounting that screen's views, returning something with `destroy()`. */
  constructor(screens) {
    for (const [name, mount] of Object.entries(screens)) {
      if (typeof mount !== 'function') throw new TypeError(`Screens: screen ${name} must be a function that mounts it`);
    }
    this.screens = screens;
    this.name = null; // the screen shown
    this.shown = null; // what its mount gave
  }

  /** Show screen `name`: the one before is destroyed first; the one shown already stays as it is. */
  show(name) {
    if (!Object.hasOwn(this.screens, name)) {
      throw new RangeError(`Screens: no screen ${JSON.stringify(name)} (one of ${Object.keys(this.screens).join(', ')})`);
    }
    if (this.name === name) return this.shown;
    this.destroy();
    this.shown = this.screens[name]();
    this.name = name;
    return this.shown;
  }

  /** Destroy the screen shown: none is shown after. */
  destroy() {
    const shown = this.shown;
    this.name = null;
    this.shown = null;
    shown?.destroy();
  }
}
