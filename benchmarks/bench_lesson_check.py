"""Time of a lesson's check over a window on finished runs of growing length: ``POST
/api/lessons/live-retune/check`` (its goal's window is 8 <= t < 16 s) on a batch run of the demo's ADRC lane of
each ``--durations`` simulated seconds, in-process (a TestClient on a fresh data directory, recordings off).

    python benchmarks/bench_lesson_check.py [--durations 16 300 900] [--repeat 5]

Prints the median of ``--repeat`` checks after one (what the first read of a Parquet file costs pyarrow once is
not a check's), and the conditions' values: the same for every length, the window being the same. The check
reads the window's samples from the row groups that hold them, so its time should not grow with the run's
length; run it from a checkout of an earlier commit (``PYTHONPATH=<that checkout>``) for the yardstick, a check
that read every sample. The load average is printed beside. Not a test: nothing here fails on a figure.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from fastapi.testclient import TestClient

from server.config import Settings
from server.main import create_app


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[16.0, 300.0, 900.0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    for duration in args.durations:
        with tempfile.TemporaryDirectory() as d:
            app = create_app(Settings(data_dir=Path(d), workers=1, warm_workers=False, record=False))
            with TestClient(app) as c:
                r = c.post("/api/runs", json={"preset": "demo", "mode": "batch", "overrides": {
                    "duration": duration, "lanes.mfc": None, "lanes.pd": None}})
                assert r.status_code == 201, r.text
                run_id = r.json()["id"]
                while c.get(f"/api/runs/{run_id}").json()["status"] not in ("completed", "failed", "diverged"):
                    time.sleep(0.2)
                url, body = "/api/lessons/live-retune/check", {"run": run_id}
                while c.post(url, json=body).status_code != 200:  # (saved: its file is there)
                    time.sleep(0.2)
                seconds = []
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    got = c.post(url, json=body)
                    seconds.append(time.perf_counter() - t0)
                    assert got.status_code == 200, got.text
                values = [cond["value"] for cond in got.json()["conditions"]]
                ms = statistics.median(seconds) * 1e3
                print(f"run of {duration:g} s ({int(duration * 1000)} samples): check {ms:.1f} ms (median of "
                      f"{args.repeat}), values {values}", flush=True)


if __name__ == "__main__":
    main()
