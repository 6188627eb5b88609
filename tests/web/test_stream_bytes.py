"""The bytes a dashboard with the demo's three lanes receives on its stream: under 20 kB/s, since it asks for what
its charts can show (min and max per pixel column), and the charts still draw the run."""

from __future__ import annotations

import time
from typing import Any

BOUND_B_S = 20_000
SECONDS = 4.0  # of the run at real time, measured once its first frames are in


def test_three_live_lanes_cost_the_page_under_20_kB_a_second(page: Any) -> None:
    frames: list[tuple[float, int]] = []  # (when, bytes) of every message the page's stream received

    def watched(ws: Any) -> None:
        if "/stream" in ws.url:
            ws.on("framereceived", lambda payload: frames.append(
                (time.monotonic(), len(payload) if isinstance(payload, bytes) else len(payload.encode()))))

    page.on("websocket", watched)
    assert page.input_value("#preset") == "demo"
    page.click("#btn-start")
    page.wait_for_function("() => window.pm1r.run && window.pm1r.run.tReached > 0.5")
    mark = time.monotonic()
    page.wait_for_timeout(SECONDS * 1000)  # the page is watched as it is, not polled: a span of its life
    span = time.monotonic() - mark
    got = [size for when, size in frames if when >= mark]
    rate = sum(got) / span
    assert len(got) > 10 * SECONDS, len(got)  # the frames kept coming
    assert rate < BOUND_B_S, f"{rate:.0f} B/s over {span:.1f} s ({len(got)} messages)"
    drawn = page.evaluate("""() => {
        const run = window.pm1r.run;
        const y = run.data.adrc.y.filter((v) => v !== null);
        const samples = Number(document.querySelector('#charts').dataset.samples);
        return { view: run.view, points: run.t.length, y: y.length, samples };
    }""")
    assert drawn["view"] and drawn["view"]["samples"] >= 3, drawn  # the reduced stream, not every sample
    assert drawn["y"] > 100 and drawn["samples"] > 100, drawn  # columns held, and drawn on the charts
    page.click("#btn-stop")
