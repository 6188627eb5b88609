"""Views leave nothing behind: on the real markup of each page (its composition root left out, so that only the
views under test are mounted), an init script counts every event listener, interval, ResizeObserver and
MutationObserver alive, and the dashboard's screen (every view of it, web/dashboard.js) or the sweep page's views,
mounted and drawn and then destroyed again and again, leave the counts where they started."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

Served = Console = Any  # the conftest's fixtures: pm1r serve in a subprocess, the page's console

# What is alive, counted from the page's first script on: listeners (a target's type, function and capture, as the
# browser keys them) on window, the document, connected elements and any other target (a store, a media query);
# one on an element no longer in the page goes with the element. Intervals not cleared; observed targets.
COUNTER = """(() => {
  const listening = new Map();
  const ids = new WeakMap();
  let next = 0;
  const key = (type, fn, options) => {
    if (!ids.has(fn)) ids.set(fn, ++next);
    const capture = typeof options === 'boolean' ? options : Boolean(options && options.capture);
    return `${type}|${ids.get(fn)}|${capture}`;
  };
  const { addEventListener: add, removeEventListener: remove } = EventTarget.prototype;
  EventTarget.prototype.addEventListener = function (type, fn, options) {
    if (fn) {
      if (!listening.has(this)) listening.set(this, new Set());
      listening.get(this).add(key(type, fn, options));
    }
    return add.call(this, type, fn, options);
  };
  EventTarget.prototype.removeEventListener = function (type, fn, options) {
    if (fn) listening.get(this)?.delete(key(type, fn, options));
    return remove.call(this, type, fn, options);
  };
  const intervals = new Set();
  const { setInterval: every, clearInterval: stop } = window;
  window.setInterval = (...args) => { const id = every(...args); intervals.add(id); return id; };
  window.clearInterval = (id) => { intervals.delete(id); return stop(id); };
  const observed = new Set(); // [kind, observer, target]
  for (const [kind, Base] of [['resize', ResizeObserver], ['mutation', MutationObserver]]) {
    window[Base.name] = class extends Base {
      observe(target, options) {
        if (![...observed].some(([, o, t]) => o === this && t === target)) observed.add([kind, this, target]);
        return super.observe(target, options);
      }
      unobserve(target) {
        for (const entry of observed) if (entry[1] === this && entry[2] === target) observed.delete(entry);
        return super.unobserve(target);
      }
      disconnect() {
        for (const entry of observed) if (entry[1] === this) observed.delete(entry);
        return super.disconnect();
      }
    };
  }
  const where = (t) => (t === window ? 'window' : t === document ? 'document'
    : t instanceof Element ? `${t.tagName.toLowerCase()}${t.id ? '#' + t.id : ''}` : t.constructor.name);
  window.__alive = () => {
    const listeners = [];
    for (const [target, keys] of listening) {
      if (target instanceof Node && !target.isConnected) continue;
      for (const k of keys) listeners.push(`${where(target)} ${k.split('|')[0]}`);
    }
    return { listeners: listeners.sort(), intervals: intervals.size,
      resize: [...observed].filter(([k]) => k === 'resize').length,
      mutation: [...observed].filter(([k]) => k === 'mutation').length,
      plots: document.querySelectorAll('.uplot').length };
  };
})()"""


def bare(browser: Any, server: Served, console: Console, path: str, root: str) -> Iterator[Any]:
    """The page at ``path`` with the counter, its markup whole and its composition root ``root`` an empty module."""
    ctx = browser.new_context(viewport={"width": 1500, "height": 1000})
    ctx.set_default_timeout(30_000)
    ctx.add_init_script(COUNTER)
    ctx.route(f"**/{root}", lambda route: route.fulfill(
        status=200, content_type="text/javascript", body="// (left out: the test mounts the views)\n"))
    pg = ctx.new_page()
    pg.on("console", lambda m: console.messages.append((m.type, m.text)))
    pg.on("pageerror", lambda e: console.page_errors.append(str(e)))
    pg.goto(server.base + path)
    pg.wait_for_load_state("load")
    yield pg
    ctx.close()


@pytest.fixture
def bare_dashboard(browser: Any, server: Served, console: Console) -> Iterator[Any]:
    yield from bare(browser, server, console, "/", "main.js")


@pytest.fixture
def bare_sweep_page(browser: Any, server: Served, console: Console) -> Iterator[Any]:
    yield from bare(browser, server, console, "/sweep.html", "sweep/main.js")


# The dashboard's screen, mounted with the real editor and API (a preset loaded, so the controls and the four charts
# are drawn) and a session that does nothing; destroyed, then the same again. Each cycle's counts, while mounted and
# after: the cycles destroy some at once (the charts still waiting for uPlot) and some once drawn.
CYCLE_DASHBOARD = """async (cycles) => {
  const [{ mountDashboard }, { Store }, { Editor }, { api }] = await Promise.all(
    ['/dashboard.js', '/store.js', '/editor.js', '/api.js'].map((m) => import(m)));
  const noop = () => {};
  const session = { start: noop, stop: noop, pauseOrResume: noop, restart: noop, pace: noop, open: noop,
    overlay: noop, stream: null };
  const router = { share: noop, href: '', constructor: { hashOf: () => '' } };
  const seen = [];
  for (let k = 0; k < cycles; k += 1) {
    const store = new Store();
    const editor = new Editor(store, session, { api });
    const screen = mountDashboard(document, store, { api, session, editor, router, failed: noop, onBack: noop,
      onSignedIn: noop, toggleBig: noop, onView: noop });
    if (k % 2 === 1) {
      await editor.loadPreset('C3');
      await screen.views.charts;
      store.emit('large-font', { on: false }); // (a rebuild that waits: destroyed before it comes)
      seen.push({ mounted: window.__alive(), fields: document.querySelectorAll('.field[data-path]').length });
    }
    screen.destroy();
    await new Promise((resolve) => setTimeout(resolve, 20));
    seen.push({ after: window.__alive() });
  }
  return seen;
}"""


# uPlot's module listens to the window once, when it is loaded (not for each plot): counted from after that
UPLOT_LOADED = "async () => { await (await import('/plot.js')).loadUPlot(); return window.__alive(); }"


def test_the_dashboard_screen_destroyed_leaves_nothing_of_its_own(bare_dashboard: Any, console: Console) -> None:
    page = bare_dashboard
    before = page.evaluate(UPLOT_LOADED)
    assert before["plots"] == 0 and before["resize"] == 0
    seen = page.evaluate(CYCLE_DASHBOARD, 4)
    mounted = [s for s in seen if "mounted" in s]
    after = [s["after"] for s in seen if "after" in s]
    assert len(mounted) == 2 and len(after) == 4
    for m in mounted:  # the counter sees what the views make: four charts, their observer, the views' listeners
        alive = m["mounted"]
        assert alive["plots"] == 4 and alive["resize"] >= 1 and alive["mutation"] >= 1 and m["fields"] > 20
        assert len(alive["listeners"]) > len(before["listeners"]) + 20
        assert "document keydown" in alive["listeners"] and "MediaQueryList change" in alive["listeners"]
    for a in after:  # and destroy takes every one of them away again
        assert a == before
    assert console.errors() == []


# The sweep page's views with a fake session, a sweep drawn as heat maps, the focus walked by an arrow key, a line
# plot of one axis; destroyed, then the same again.
CYCLE_SWEEP = """async (cycles) => {
  const [form, progress, results, list, notices, { sweepStore }] = await Promise.all(
    ['form', 'progress', 'results', 'list', 'notices'].map((v) => import(`/sweep/views/${v}.js`))
      .concat([import('/sweep/store.js')]));
  const $ = (id) => document.getElementById(id);
  const noop = () => {};
  const session = { start: noop, cancel: noop, metric: noop, open: noop, refreshList: noop };
  const axes2 = [{ path: 'lanes.adrc.omega', values: [100, 200, 300] }, { path: 'lanes.adrc.n_ext', values: [1, 2] }];
  const lane = { controller: 'adrc', z: [[1, 2], [3, 4], [5, 6]], failed: 0, cancelled: 0 };
  const sweep = { id: '0123456789abcdef', status: 'completed', done: 6, total: 6, rate: 3, eta: 0, message: '',
    backend: 'pool', preset: 'C3', overrides: {}, axes: axes2, monte_carlo: [], samples: 1, seed: 0,
    links: { results: 'x' } };
  const seen = [];
  for (let k = 0; k < cycles; k += 1) {
    const store = sweepStore();
    const views = [
      notices.mount($('banner'), store, { words: String }),
      form.mount($('define'), store, { session, words: String }),
      progress.mount($('progress-card'), store),
      results.mount($('results'), store, { session, open: noop }),
      list.mount($('past'), store, { session }),
    ];
    store.update('presets', { presets: [{ name: 'C3', description: '' }] });
    store.update('sweep', { sweep }, { fresh: true, opened: true });
    store.emit('finished', { sweep });
    store.update('list', { list: [{ ...sweep, created: '2026-01-01T00:00:00' }] });
    store.update('grid', { grid: { metric: 'iae', unit: 'rad s', samples: 1, shape: [3, 2], axes: axes2,
      lanes: { adrc: lane } } });
    document.querySelector('svg.heat rect[tabindex="0"]').focus();
    document.activeElement.dispatchEvent(new KeyboardEvent('keydown', { key: 'ArrowRight', bubbles: true }));
    const moved = document.activeElement.dataset.i;
    store.update('grid', { grid: { metric: 'iae', unit: 'rad s', samples: 1, shape: [3], axes: axes2.slice(0, 1),
      lanes: { adrc: { ...lane, z: [1, 2, 3] } } } });
    await new Promise((resolve) => setTimeout(resolve, 300)); // (uPlot loaded, the line drawn at an animation frame)
    seen.push({ mounted: window.__alive(), moved, rows: document.querySelectorAll('#sweep-list tr[data-id]').length });
    views.forEach((v) => v.destroy());
    seen.push({ after: window.__alive() });
  }
  return seen;
}"""


def test_the_sweep_page_views_destroyed_leave_nothing_of_their_own(bare_sweep_page: Any, console: Console) -> None:
    page = bare_sweep_page
    before = page.evaluate(UPLOT_LOADED)
    seen = page.evaluate(CYCLE_SWEEP, 3)
    for m in [s for s in seen if "mounted" in s]:
        assert m["moved"] == "1" and m["rows"] == 1  # drawn and steered
        assert m["mounted"]["plots"] == 1 and len(m["mounted"]["listeners"]) > len(before["listeners"]) + 5
    for a in [s["after"] for s in seen if "after" in s]:
        assert a == before
    assert console.errors() == []
