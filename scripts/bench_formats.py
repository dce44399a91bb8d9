#!/usr/bin/env python3
"""Decoding throughput: evstream (criterion, `benches/io_formats.rs`) next to faery and
expelliarmus on the same files, in one run.

Files: the bundled AEDAT4 recording (data/aedat4/davis346_emlb_demo01.aedat4) and, when
../shared/data is present, the Prophesee EVT 2.0 and EVT 3.0 recordings, plus a DAT written by
faery from the EVT 2.0 events (`dat_file`) (skipped with a message when ../shared/data is absent). evstream
decodes from memory in 256 KiB chunks; faery and expelliarmus read the file (from the page cache
after a warm-up) into numpy arrays. Figures are medians of 7 runs (criterion: its median).

Requires: pip install numpy faery expelliarmus. Not needed by the tests.
Usage: python3 scripts/bench_formats.py
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import evstream_py as ev  # noqa: E402

RUNS = 7


def median_time(f) -> tuple[tuple[float, float], int]:
    """(median, fastest) seconds of RUNS calls, and f's event count."""
    n = f()  # warm-up (and the page cache)
    times = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return (statistics.median(times), min(times)), n


def faery_aedat(path: Path) -> int:
    import faery

    return sum(len(p) for track, p in faery.aedat.Decoder(path) if track.data_type == "events")


def faery_evt(path: Path, size) -> int:
    import faery

    return sum(len(c["events"]) for c in faery.evt.Decoder(path, size, None) if "events" in c)


def faery_dat(path: Path) -> int:
    import faery

    return sum(len(p) for p in faery.dat.Decoder(path, None, None))


def expelliarmus_read(path: Path, encoding: str) -> int:
    import expelliarmus

    return len(expelliarmus.Wizard(encoding=encoding).read(str(path)))


def criterion_medians(dat: Path | None) -> dict[str, tuple[float, float]]:
    """Runs the evstream bench; returns (median, fastest sample) events/s per benchmark id."""
    import os

    env = dict(os.environ)
    if dat is not None:
        env["EVSTREAM_BENCH_DAT"] = str(dat)
    subprocess.run(["cargo", "bench", "--bench", "io_formats"], cwd=ev.ROOT, check=True, env=env)
    out = {}
    base = ev.ROOT / "target" / "criterion" / "io_decode"
    for d in base.iterdir():
        est = d / "new" / "estimates.json"
        bench = d / "new" / "benchmark.json"
        sample = d / "new" / "sample.json"
        if est.is_file() and bench.is_file() and sample.is_file():
            median_ns = json.loads(est.read_text())["median"]["point_estimate"]
            elements = json.loads(bench.read_text())["throughput"]["Elements"]
            smp = json.loads(sample.read_text())
            best_ns = min(t / i for t, i in zip(smp["times"], smp["iters"]))
            out[d.name] = (elements / (median_ns * 1e-9), elements / (best_ns * 1e-9))
    return out


def main() -> int:
    rows = []  # (file, library, (median, fastest) Mev/s)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        real = ev.ROOT / "data" / "aedat4" / "davis346_emlb_demo01.aedat4"
        s, n = median_time(lambda: faery_aedat(real))
        rows.append(("aedat4_lz4_real", "faery", (n / s[0] / 1e6, n / s[1] / 1e6)))
        raw = {}
        dat = None
        if ev.shared_available():
            raw = {
                "evt2_real": (ev.SHARED / "prophesee" / "evt2_640x480.raw", "evt2", (640, 480)),
                "evt3_real": (ev.SHARED / "prophesee" / "evt3_1280x720.raw", "evt3", (1280, 720)),
            }
        else:
            print(f"skipped the Prophesee files: {ev.SHARED} is absent")
        for key, (path, enc, size) in raw.items():
            s, n = median_time(lambda: faery_evt(path, size))
            rows.append((key, "faery", (n / s[0] / 1e6, n / s[1] / 1e6)))
            s, n = median_time(lambda: expelliarmus_read(path, enc))
            rows.append((key, "expelliarmus", (n / s[0] / 1e6, n / s[1] / 1e6)))
        if raw:
            import faery

            parts = [c["events"] for c in faery.evt.Decoder(raw["evt2_real"][0], (640, 480), None) if "events" in c]
            e = np.concatenate(parts)
            packet = np.empty(len(e), dtype=[("t", "<u8"), ("x", "<u2"), ("y", "<u2"), ("payload", "u1")])
            packet["t"], packet["x"], packet["y"], packet["payload"] = e["t"], e["x"], e["y"], e["on"]
            dat = tmp / "evt2_as.dat"
            with faery.dat.Encoder(dat, "dat2", "cd", False, (640, 480)) as enc:
                enc.write(packet)
            s, n = median_time(lambda: faery_dat(dat))
            rows.append(("dat_file", "faery", (n / s[0] / 1e6, n / s[1] / 1e6)))
            s, n = median_time(lambda: expelliarmus_read(dat, "dat"))
            rows.append(("dat_file", "expelliarmus", (n / s[0] / 1e6, n / s[1] / 1e6)))
        ours = criterion_medians(dat)
    print("\n| file | decoder | M ev/s, median | M ev/s, fastest run |")
    print("|---|---|---|---|")
    for key in sorted(ours):
        print(f"| {key} | evstream | {ours[key][0] / 1e6:.1f} | {ours[key][1] / 1e6:.1f} |")
    for key, lib, rate in rows:
        print(f"| {key} | {lib} | {rate[0]:.1f} | {rate[1]:.1f} |")
    print("\nratios (evstream / reference, same file; median, fastest):")
    for key, lib, rate in rows:
        if key in ours:
            print(f"  {key:20s} vs {lib:12s} {ours[key][0] / 1e6 / rate[0]:6.1f}x {ours[key][1] / 1e6 / rate[1]:6.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
